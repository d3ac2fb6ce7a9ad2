"""The PyBullet twin of the grid world (docs/bullet.md).

``world`` builds the flat, ``chair`` loads and drives the wheelchair, ``physics`` names the
physics profiles, ``primitives`` turns the three grid actions into closed-loop wheel control,
``sensors`` and ``noise`` make the discrete observations from ray casts, ``rollout`` runs the
teachers' protocols on it.
"""

import contextlib
import os
import sys


@contextlib.contextmanager
def native_output_silenced():
    """Silence file descriptors 1 and 2 for the block: PyBullet's C code prints its build time at
    import and a line per merged link when it loads a URDF with ``URDF_MERGE_FIXED_LINKS``, and a
    command's output (or a pipe into another program) should not carry either. Python's own
    streams are flushed first, so nothing of ours is lost."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no descriptors to protect
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        try:
            yield
        finally:
            _flush_c_stdio()  # the C output may sit in C's buffers when the output is a pipe
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


if "pybullet" not in sys.modules:
    with native_output_silenced():
        import pybullet  # noqa: F401
