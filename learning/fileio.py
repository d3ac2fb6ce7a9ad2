"""Atomic writes and JSON reading with errors that name the file."""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import re
import stat
import sys
import tempfile
import unicodedata
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from learning.errors import UserInputError

#: The largest project file read (bytes), checked before reading: the JSON of a 10**7-step
#: rollout is about 70 MB; parsing takes about 20 bytes of memory per byte of file.
MAX_FILE_BYTES = 128 * 2**20
#: The deepest nesting of lists and objects read (the formats need 6), checked before parsing.
MAX_DEPTH = 64
#: The one encoding of a packed array (:func:`pack_array`, docs/spec.md section 4).
PACKED_ENCODING = "float64-shuffle-zlib-base64"
#: The most numbers a packed array may unpack to: as many as a text file of ``MAX_FILE_BYTES``
#: could hold ("0," each), so that a small file cannot claim a huge array (a zlib bomb).
MAX_PACKED_NUMBERS = MAX_FILE_BYTES // 2


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder, then rename.

    An interrupted run leaves either the old file or the new one, never half of one.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, rename).

    Inside :func:`deferred_writes` the rename waits for the end of the block, so that a run
    writes all of its outputs or none. A failure names ``path``, never the temporary file.
    """
    path = Path(path)
    if written_in_place(path):
        _write_device(path, data)
        return
    given, path = path, write_target(path)
    if path != given and path.is_dir():
        raise UserInputError(f"{given}: links to the folder {path}, not a file")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserInputError(f"{path}: folder {folder} does not exist")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{_short(path.name)}.", suffix=".tmp", dir=folder)
        # mkstemp makes 0600: a new file gets the usual mode, a replaced one keeps its own (a
        # private 0600 file must not come back readable by all)
        os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode) if path.is_file() else 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if _STAGED:
            _STAGED[-1].append((tmp, path))
        else:
            _replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise UserInputError(f"{path}: cannot write the file ({exc.strerror or exc})") from None
        raise


#: Bytes of the output's name kept in its temporary file's name: with the dot, the random part
#: and ".tmp" it stays within the 255 bytes a file name may have, whatever the output is called.
TEMPORARY_NAME_BYTES = 200


def _short(name: str) -> str:
    return name.encode("utf-8", "surrogateescape")[:TEMPORARY_NAME_BYTES].decode("utf-8", "ignore")


def is_standard_output(path: str | os.PathLike) -> bool:
    """Whether ``path`` is the file the process's standard output goes to (``/dev/stdout``,
    ``/dev/fd/1``, or the file that stdout is redirected to), a pipe or a file: then that output
    is the stream, written through it (``>>`` appends), and the command's own lines must go
    elsewhere or they would end up inside it. A terminal or /dev/null carries no stream that a
    line could spoil (``--out /dev/null > /dev/null`` stays quiet)."""
    try:  # descriptor 1 itself: a command may have pointed sys.stdout elsewhere for its own lines
        here, out = os.stat(path), os.fstat(1)
    except (OSError, ValueError):  # no such file; descriptor 1 closed
        return False
    return (here.st_dev, here.st_ino) == (out.st_dev, out.st_ino) and not stat.S_ISCHR(out.st_mode)


def written_in_place(path: Path) -> bool:
    """Whether an output at ``path`` is written through in place: the process's standard output,
    a device or a FIFO (/dev/null, a link that realpath cannot name), never replaced by a file."""
    return is_standard_output(path) or (path.exists() and not path.is_file() and not path.is_dir())


def write_target(path: Path) -> Path:
    """The file a write to ``path`` makes or replaces: a link's target, as the shell's ">" writes
    where the link points and keeps the link; ``path`` itself otherwise."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _write_device(path: Path, data: bytes) -> None:
    """Write to a device or a FIFO in place: it is no file that a rename could replace (and
    replacing /dev/null with a file would break the system)."""
    try:
        if is_standard_output(path):  # through the stream itself: opening the path anew would truncate a >> file
            if sys.__stdout__ is not None:
                sys.__stdout__.flush()
            view = memoryview(data)
            while view:
                view = view[os.write(1, view):]
            return
        with open(path, "wb") as handle:
            handle.write(data)
    except BrokenPipeError:  # the reader of a pipe went away (| head): not the user's mistake
        raise
    except OSError as exc:
        raise UserInputError(f"{path}: cannot write ({exc.strerror or exc})") from None


def _replace(tmp: str, path: Path) -> None:
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise UserInputError(f"{path}: cannot write the file ({exc.strerror or exc})") from None


#: The open :func:`deferred_writes` blocks, innermost last: (temporary file, destination) pairs.
_STAGED: list[list[tuple[str, Path]]] = []


#: The lines :func:`announce` holds back for each open block, innermost last.
_ANNOUNCED: list[list[str]] = []


@contextmanager
def deferred_writes() -> Iterator[None]:
    """Every :func:`atomic_write_bytes` inside the block is written to its temporary file at
    once but renamed into place only when the block ends without an exception; on any exception
    (an interrupt included) the temporary files are removed and no output appears. The lines
    given to :func:`announce` inside the block are printed once the outputs are in place."""
    staged: list[tuple[str, Path]] = []
    lines: list[str] = []
    _STAGED.append(staged)
    _ANNOUNCED.append(lines)
    try:
        yield
    except BaseException:
        _STAGED.pop()
        _ANNOUNCED.pop()
        _discard(staged)
        raise
    _STAGED.pop()
    _ANNOUNCED.pop()
    try:
        for i, (tmp, path) in enumerate(staged):
            _replace(tmp, path)
            staged[i] = ("", path)
    finally:
        _discard(staged)
    for line in lines:  # this block's outputs are in place now, whatever an enclosing block does
        print(line, flush=True)


def announce(line: str) -> None:
    """Print a line about the outputs written ("wrote FILE"): at once outside
    :func:`deferred_writes`, and inside it only when its outputs are in place, so that a run that
    fails after writing one output never reports it."""
    if _ANNOUNCED:
        _ANNOUNCED[-1].append(line)
    else:
        print(line, flush=True)


def _discard(staged: list[tuple[str, Path]]) -> None:
    for tmp, _ in staged:
        if tmp and os.path.exists(tmp):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def report_json(obj: Any, indent: int | None = None) -> str:
    """``obj`` as JSON that every parser reads: a number that is not finite (a median delay over
    runs without an alarm is infinite) is written as null, never as ``Infinity`` or ``NaN``, which
    JSON does not have."""
    return json.dumps(_finite(obj), indent=indent, allow_nan=False)


def _finite(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Atomically write ``obj`` as compact UTF-8 JSON."""
    atomic_write_text(path, json.dumps(obj, separators=(",", ":")) + "\n")


def read_json(path: str | os.PathLike, formats: tuple[str, ...] = ()) -> Any:
    """Read a JSON file; a missing, empty, malformed, too large or too deeply nested file is a
    :class:`UserInputError`.

    The size (:data:`MAX_FILE_BYTES`) is checked before reading, the nesting depth
    (:data:`MAX_DEPTH`) before parsing; with ``formats``, a file whose first key names another
    format is refused from its first bytes, before the rest is read or parsed.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise UserInputError(f"{path}: the file has {size:,} bytes, more than the limit of "
                                     f"{MAX_FILE_BYTES:,} ({MAX_FILE_BYTES // 2**20} MiB)")
            head = handle.read(4096)
            if formats:
                _check_format_from_head(path, head, formats)
            data = head + handle.read(MAX_FILE_BYTES + 1 - len(head))
    except FileNotFoundError:
        raise UserInputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserInputError(f"{path}: is a folder, not a file") from None
    except OSError as exc:
        raise UserInputError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    if len(data) > MAX_FILE_BYTES:  # grew while being read
        raise UserInputError(f"{path}: the file has more than the limit of {MAX_FILE_BYTES:,} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserInputError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not text.strip():
        raise UserInputError(f"{path}: the file is empty")
    depth, where = nesting_depth(data, MAX_DEPTH)
    if depth > MAX_DEPTH:
        raise UserInputError(f"{path}: lists and objects nested more than {MAX_DEPTH} deep "
                             f"(at byte {where}); no project file is")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserInputError(f"{path}:{exc.lineno}:{exc.colno}: not JSON ({exc.msg})") from None
    except ValueError as exc:  # an integer of more digits than Python converts (4300), which no project file holds
        raise UserInputError(f"{path}: a number too long to convert ({str(exc).split(':')[0].lower()}); "
                             "no project file holds one") from None
    except RecursionError:  # unreachable below MAX_DEPTH; kept so that no traceback escapes
        raise UserInputError(f"{path}: nested too deeply") from None


_FORMAT_KEY = re.compile(rb'\A\s*\{\s*"format"\s*:\s*"((?:[^"\\]|\\.){0,200})"')


def _check_format_from_head(path: Path, head: bytes, formats: tuple[str, ...]) -> None:
    """Refuse, from the first bytes, a file that is not a JSON object or whose leading
    ``"format"`` key (the writers put it first) names another format. A file whose first key
    is another one is left to the full check after parsing."""
    stripped = head.lstrip()
    if stripped and not stripped.startswith(b"{"):
        if stripped[:1] in b'["0123456789-tfn':
            raise UserInputError(f"{path}: expected a JSON object with \"format\": \"{formats[0]}\"")
        return  # not JSON at all: the parser names the place
    match = _FORMAT_KEY.match(head)
    if match:
        try:
            fmt = json.loads(b'"' + match.group(1) + b'"')
        except (json.JSONDecodeError, UnicodeDecodeError):
            return
        if fmt not in formats:
            expected = " or ".join(repr(f) for f in formats)
            raise UserInputError(f"{path}: format is {fmt!r}, expected {expected}")


def nesting_depth(data: bytes, limit: int, chunk: int = 1 << 20) -> tuple[int, int]:
    """The deepest nesting of ``[`` and ``{`` outside strings in JSON ``data`` (vectorised,
    ``chunk`` bytes at a time), stopping once it exceeds ``limit``: (depth, byte offset)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    depth = 0  # carried from chunk to chunk: the depth, the string parity, the trailing backslashes
    in_string = 0
    backslashes = 0
    deepest = 0
    for start in range(0, len(buf), chunk):
        a = buf[start:start + chunk]
        n = len(a)
        idx = np.arange(n)
        is_bs = a == 92
        last = np.maximum.accumulate(np.where(is_bs, -1 - backslashes, idx))
        before = np.concatenate(([-1 - backslashes], last[:-1]))
        run = idx - 1 - before  # backslashes right before each byte
        real_quote = (a == 34) & (run % 2 == 0)
        parity = (np.cumsum(real_quote) + in_string) % 2
        outside = parity == 0
        delta = np.where(outside, (a == 91).astype(np.int64) + (a == 123) - (a == 93) - (a == 125), 0)
        levels = depth + np.cumsum(delta)
        top = int(levels.max(initial=depth))
        if top > limit:
            return top, start + int(np.argmax(levels > limit))
        deepest = max(deepest, top)
        depth = int(levels[-1]) if n else depth
        in_string = int(parity[-1]) if n else in_string
        backslashes = int(n - 1 - last[-1]) if n and is_bs[-1] else 0
    return deepest, len(buf)


def header(fmt: str, version: int, observations, actions) -> dict[str, Any]:
    """The keys every project file starts with."""
    return {"format": fmt, "version": version, "observations": list(observations), "actions": list(actions)}


def check_header(path: str | os.PathLike, obj: Any, fmt: str, version: int | tuple[int, ...]) -> int:
    """Check the ``format`` and ``version`` keys every project file carries; ``version`` is the
    one supported or a tuple of them. Returns the file's version."""
    if not isinstance(obj, dict):
        raise UserInputError(f"{path}: expected a JSON object with \"format\": \"{fmt}\"")
    if "format" not in obj:
        raise UserInputError(f"{path}: no \"format\" key; expected \"format\": \"{fmt}\"")
    if obj.get("format") != fmt:
        raise UserInputError(f"{path}: format is {obj.get('format')!r}, expected {fmt!r}")
    supported = version if isinstance(version, tuple) else (version,)
    got = obj.get("version")
    if type(got) is not int or got not in supported:  # not True, not 1.0
        expected = " or ".join(map(str, supported))
        raise UserInputError(
            f"{path}: {fmt} version {got!r} is not supported (expected {expected})"
        )
    return got


def check_names(path: str | os.PathLike, obj: dict, key: str) -> list[str]:
    """A non-empty list of distinct strings, such as ``observations`` or ``actions``."""
    names = obj.get(key)
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise UserInputError(f"{path}: \"{key}\" must be a non-empty list of names")
    if len(set(names)) != len(names):
        raise UserInputError(f"{path}: \"{key}\" has repeated names")
    for i, name in enumerate(names):
        if not name.strip() or any(unicodedata.category(c) in ("Cc", "Cs") for c in name):
            # names are printed (inspect, tables): a control character (an escape sequence, a
            # newline) or a lone surrogate would break the terminal's output or its encoding, an
            # empty name says nothing; other Unicode (a no-break space) is text like any
            raise UserInputError(f"{path}: \"{key}\"[{i}] must be printable text, got {name!r}"[:200])
    return names


def nested_array(path: Any, raw: Any, key: str, shape: tuple[int, ...], dims: str) -> np.ndarray:
    """``raw`` (a nested JSON list) as a float array of exactly ``shape``, or a
    :class:`UserInputError` naming the file, the key and the first bad place (``m_oa[0][2]``).
    ``dims`` names the axes for the message, e.g. ``"|O| x |A| x N"``."""

    def walk(node: Any, level: int, where: str) -> None:
        if level == len(shape):
            if isinstance(node, bool) or not isinstance(node, (int, float)):
                raise UserInputError(f"{path}: {key}{where} must be a number, got {node!r}")
            if not math.isfinite(node):
                raise UserInputError(f"{path}: {key}{where} is not a finite number ({node!r})")
            return
        if not isinstance(node, list) or len(node) != shape[level]:
            got = f"a list of {len(node)}" if isinstance(node, list) else repr(type(node).__name__)
            raise UserInputError(
                f"{path}: \"{key}\" must be a {dims} = {' x '.join(map(str, shape))} nested list; "
                f"at {key}{where} expected a list of {shape[level]}, got {got}"
            )
        for i, child in enumerate(node):
            walk(child, level + 1, f"{where}[{i}]")

    walk(raw, 0, "")
    return np.asarray(raw, dtype=np.float64).reshape(shape)


def pack_array(a: np.ndarray) -> dict[str, Any]:
    """``a`` as a packed array, exact: its float64 values little-endian, byte-shuffled (the first
    byte of every number, then every second byte, ..., as HDF5's shuffle filter does, so that the
    zeros and the shared exponents fall into long runs), compressed by zlib and written as base64
    text. :func:`unpack_array` reads it back bit for bit."""
    values = np.ascontiguousarray(a, dtype="<f8")
    shuffled = values.reshape(-1).view(np.uint8).reshape(-1, 8).T.tobytes()
    return {"encoding": PACKED_ENCODING, "shape": list(values.shape),
            "data": base64.b64encode(zlib.compress(shuffled, 6)).decode("ascii")}


def unpack_array(path: Any, raw: Any, key: str, shape: tuple[int, ...], dims: str) -> np.ndarray:
    """A packed array (:func:`pack_array`) of exactly ``shape`` and finite values, or a
    :class:`UserInputError` naming the file, the key and what is wrong."""
    where = f"{path}: \"{key}\""
    if not isinstance(raw, dict) or set(raw) != {"encoding", "shape", "data"}:
        got = sorted(raw) if isinstance(raw, dict) else type(raw).__name__
        raise UserInputError(f"{where} must be a {dims} nested list or a packed array with the keys "
                             f"\"encoding\", \"shape\" and \"data\", got {got!r}"[:300])
    if raw["encoding"] != PACKED_ENCODING:
        raise UserInputError(f"{where}: encoding {raw['encoding']!r} is not known (expected {PACKED_ENCODING!r})"[:300])
    if raw["shape"] != list(shape) or not all(type(n) is int for n in raw["shape"]):
        raise UserInputError(f"{where} must be {dims} = {' x '.join(map(str, shape))}, "
                             f"got the shape {raw['shape']!r}"[:300])
    count = math.prod(shape)
    if count > MAX_PACKED_NUMBERS:
        raise UserInputError(f"{where} claims {count:,} numbers, more than a project file may hold "
                             f"({MAX_PACKED_NUMBERS:,})")
    if not isinstance(raw["data"], str):
        raise UserInputError(f"{where}: \"data\" must be base64 text, got {type(raw['data']).__name__}")
    try:
        packed = base64.b64decode(raw["data"], validate=True)
        unpacker = zlib.decompressobj()
        shuffled = unpacker.decompress(packed, 8 * count + 1)  # never more than the shape holds
    except (binascii.Error, ValueError):
        raise UserInputError(f"{where}: \"data\" is not base64 text") from None
    except zlib.error as exc:
        raise UserInputError(f"{where}: \"data\" is not zlib-compressed ({exc})") from None
    numbers = f"the {count:,} numbers of its shape"
    if len(shuffled) > 8 * count:
        raise UserInputError(f"{where}: \"data\" holds more than {numbers}")
    if not unpacker.eof:
        raise UserInputError(f"{where}: \"data\" is cut off (its zlib stream ends early)")
    if unpacker.unused_data:
        raise UserInputError(f"{where}: \"data\" has bytes after its zlib stream")
    if len(shuffled) != 8 * count:
        raise UserInputError(f"{where}: \"data\" holds {len(shuffled):,} bytes, not the {8 * count:,} of {numbers}")
    values = np.frombuffer(shuffled, dtype=np.uint8).reshape(8, count).T.copy().view("<f8").reshape(shape)
    bad = np.argwhere(~np.isfinite(values))
    if len(bad):
        at = "".join(f"[{int(i)}]" for i in bad[0])
        raise UserInputError(f"{path}: {key}{at} is not a finite number ({float(values[tuple(bad[0])])!r})")
    return values.astype(np.float64)


def check_step(path: Any, where: str, step: Any, n_obs: int, n_act: int) -> tuple[int, int]:
    """One ``[observation id, action id]`` pair of an episode or a test; ``where`` says which
    ("episode 3, step 7") in the error."""
    if (
        not isinstance(step, list)
        or len(step) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in step)
    ):
        raise UserInputError(f"{path}: {where}: expected [observation id, action id], got {step!r}")
    for value, size, kind in ((step[0], n_obs, "observation"), (step[1], n_act, "action")):
        if not 0 <= value < size:
            raise UserInputError(
                f"{path}: {where}: unknown {kind} id {value} (out of range: the file names {size})"
            )
    return step[0], step[1]
