"""The PyBullet twin of the grid world (docs/bullet.md).

``world`` builds the flat, ``chair`` loads and drives the wheelchair, ``physics`` names the
physics profiles, ``primitives`` turns the three grid actions into closed-loop wheel control,
``sensors`` and ``noise`` make the discrete observations from ray casts, ``rollout`` runs the
teachers' protocols on it.
"""

import contextlib
import fcntl
import os
import sys


@contextlib.contextmanager
def native_output_silenced():
    """Silence file descriptors 1 and 2 for the block: PyBullet's C code prints its build time at
    import and a line per merged link when it loads a URDF with ``URDF_MERGE_FIXED_LINKS``, and a
    command's output (or a pipe into another program) should not carry either. Python's own
    streams are flushed first, so nothing of ours is lost."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:  # None: the process was started with that descriptor closed (>&-)
            stream.flush()
    # the copies live above 2: with 1 or 2 closed (>&-) a plain dup or open would take its place
    saved = {}
    for fd in (1, 2):
        try:
            saved[fd] = fcntl.fcntl(fd, fcntl.F_DUPFD, 3)
        except OSError:  # started closed: silenced all the same, and closed again after
            saved[fd] = None
    opened = os.open(os.devnull, os.O_WRONLY)
    devnull = fcntl.fcntl(opened, fcntl.F_DUPFD, 3)
    os.close(opened)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        try:
            yield
        finally:
            _flush_c_stdio()  # the C output may sit in C's buffers when the output is a pipe
    finally:
        for fd, copy in saved.items():
            if copy is None:
                os.close(fd)
            else:
                os.dup2(copy, fd)
                os.close(copy)
        os.close(devnull)


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


if "pybullet" not in sys.modules:
    with native_output_silenced():
        import pybullet  # noqa: F401
