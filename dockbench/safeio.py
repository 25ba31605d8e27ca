"""Reading the files dockbench is given, within limits: no special files, nothing unbounded.

Owns: the size limit of every kind of data file (suite and threshold TOML, manifest.json,
summary.json, check.json, policy metadata and weights), refusing anything that is not a
regular file (a FIFO, ``/dev/zero``, a directory) before it is opened for reading, and parsing
TOML and JSON so that what they cannot represent safely -- nesting deeper than
:data:`MAX_DEPTH`, integers of thousands of digits, NaN or infinite numbers in JSON -- is one
clear error instead of a ``RecursionError`` or ``ValueError`` traceback. Does not own what a
document must contain (the suite schema, ``dockbench.rundir``, ``dockbench.summary``).

Limits (megabytes, 1 MB = 2**20 bytes), all generous for real files:

==================  =====  ==========================================================
kind                limit  what a real one weighs
==================  =====  ==========================================================
suite file              8  a few kB (256 sea states with long descriptions: ~0.3 MB)
thresholds file         8  a few kB
manifest               64  ~5 kB, plus the controllers' ``config()`` (training curves)
summary                64  ~7 kB per controller and sea state (~20 MB at the extremes)
check results file     64  ~0.3 kB per bound
policy metadata file   64  ~50 kB (training curves)
policy weights file   256  ~10-100 kB; also the limit on the arrays' total size unpacked
==================  =====  ==========================================================

The environment variable ``DOCKBENCH_MAX_FILE_MB`` (a number of megabytes) replaces every
limit, for the rare legitimate file above one.
"""

from __future__ import annotations

import json
import math
import os
import stat
import sys
from pathlib import Path
from typing import Any

from dockbench.errors import ConfigError, DockbenchError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["LIMITS_MB", "ENV_LIMIT", "MAX_DEPTH", "limit_bytes", "read_limited", "load_toml", "load_json",
           "parse_json", "check_depth", "too_large"]

MB = 1 << 20
LIMITS_MB: dict[str, float] = {
    "suite file": 8, "thresholds file": 8, "manifest": 64, "summary": 64, "check results file": 64,
    "policy metadata file": 64, "policy weights file": 256,
}
"""The size limit of each kind of file, in MB (see the module docstring)."""
ENV_LIMIT = "DOCKBENCH_MAX_FILE_MB"
"""The environment variable that, set to a number of MB, replaces every size limit."""
MAX_DEPTH = 64
"""Deepest nesting of lists and tables accepted in a TOML or JSON file (dockbench's own files
nest at most 6 levels)."""

_KINDS = {stat.S_IFDIR: "a directory", stat.S_IFIFO: "a FIFO (named pipe)", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}


def limit_bytes(what: str) -> int:
    """The size limit of a kind of file (a key of :data:`LIMITS_MB`), in bytes.

    Args:
        what: The kind of file, a key of :data:`LIMITS_MB`.

    Returns:
        The limit in bytes: ``DOCKBENCH_MAX_FILE_MB`` MB when that is set (for every kind),
            else the kind's entry of :data:`LIMITS_MB`.

    Raises:
        ConfigError: ``DOCKBENCH_MAX_FILE_MB`` is set but is not a number > 0.
    """
    env = os.environ.get(ENV_LIMIT)
    if env is not None and env.strip():
        try:
            mb = float(env)
        except ValueError:
            mb = math.nan
        if not (math.isfinite(mb) and mb > 0):
            raise ConfigError(f"{ENV_LIMIT} must be a number of megabytes > 0, got {env!r}")
        return int(mb * MB)
    return int(LIMITS_MB[what] * MB)


def _mb(n: int) -> str:
    return f"{n / MB:.3g} MB" if n < 1000 * MB else f"{n / (1024 * MB):.3g} GB"


def too_large(path: str | Path, what: str, size: int, limit: int, *, unpacked: bool = False) -> str:
    """The message for a ``what`` of ``size`` bytes above its ``limit``: names the file, both sizes
    and how to raise the limit.

    Args:
        path: The file, named in the message.
        what: Its kind (a key of :data:`LIMITS_MB`), the noun of the message.
        size: Its size, in bytes.
        limit: The limit it exceeds, in bytes.
        unpacked: ``size`` is what the file unpacks to, not its size on disk.

    Returns:
        The one-line message (without the ``dockbench: error:`` prefix).
    """
    noun = "unpacks to" if unpacked else "is"
    return (f"{what} {path} {noun} {_mb(size)}, above the {_mb(limit)} limit for a {what}; "
            f"set {ENV_LIMIT} to raise it if the file is genuine")


def read_limited(path: str | Path, *, what: str, error: type[DockbenchError] = ConfigError) -> bytes:
    """The bytes of the regular file ``path``, at most the limit of a ``what`` (:func:`limit_bytes`).

    The file is stat'ed before it is opened, so a FIFO, a device or a directory is refused
    without reading (a FIFO would block, ``/dev/zero`` never ends); it is opened non-blocking
    and checked again on the open descriptor (the path may have been swapped in between), and
    at most limit + 1 bytes are read (a file that grows while it is read, or a special file
    that reports no size, still stops at the limit).

    Args:
        path: the file.
        what: its kind, a key of :data:`LIMITS_MB` (also the noun of the messages).
        error: the DockbenchError subclass to raise.

    Returns:
        The file's contents.

    Raises:
        FileNotFoundError: ``path`` does not exist (callers word this themselves).
        error: ``path`` is not a regular file, is above the limit, or cannot be read.
        ConfigError: ``DOCKBENCH_MAX_FILE_MB`` is set but is not a number > 0.
    """
    p = Path(path)
    limit = limit_bytes(what)
    try:
        st = os.stat(p)
        _regular(p, what, st.st_mode, error)
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        _regular(p, what, st.st_mode, error)
        if st.st_size > limit:
            raise error(too_large(p, what, st.st_size, limit))
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(limit + 1 - total, 1 << 24))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if total > limit:
        raise error(too_large(p, what, total, limit).replace(" is ", " is more than ", 1))
    return b"".join(chunks)


def _regular(p: Path, what: str, mode: int, error: type[DockbenchError]) -> None:
    if not stat.S_ISREG(mode):
        kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
        raise error(f"{what} {p} is {kind}, not a regular file")


def check_depth(doc: Any, where: str, error: type[DockbenchError] = ConfigError) -> None:
    """Raise ``error`` if lists and tables in ``doc`` nest deeper than :data:`MAX_DEPTH` (walked
    without recursion, so any depth is safe to check).

    Args:
        doc: A parsed TOML or JSON document.
        where: What the message calls the document (e.g. ``"suite file PATH"``).
        error: The DockbenchError subclass to raise.

    Raises:
        error: ``doc`` nests lists or tables more than :data:`MAX_DEPTH` levels deep.
    """
    stack = [(doc, 1)]
    while stack:
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else None
        if children is None:
            continue
        if depth > MAX_DEPTH:
            raise error(_deep(where))
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))


def _deep(where: str) -> str:
    return f"{where} nests lists or tables more than {MAX_DEPTH} levels deep"


def load_toml(path: str | Path, *, what: str) -> dict[str, Any]:
    """Read and parse the TOML file ``path`` (a ``what``: "suite file" or "thresholds file").

    Args:
        path: The TOML file.
        what: Its kind, a key of :data:`LIMITS_MB` (also the noun of the messages).

    Returns:
        The parsed document, its top-level table as a dict.

    Raises:
        ConfigError: the file is missing, not a regular file, above its size limit, not UTF-8,
            not valid TOML, nested deeper than :data:`MAX_DEPTH`, or holds an integer with more
            digits than Python converts (4300); or ``DOCKBENCH_MAX_FILE_MB`` is invalid.
    """
    p = Path(path)
    try:
        raw = read_limited(p, what=what)
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {p}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {p} is not UTF-8 text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {p} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(_deep(f"{what} {p}")) from None
    except ValueError as exc:  # an integer beyond int()'s digit limit
        raise ConfigError(f"{what} {p} is not valid TOML: {' '.join(str(exc).split(';')[0].split())}") from None
    check_depth(data, f"{what} {p}")
    return data


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows (dockbench writes null)")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"number {text[:40]} is out of the range of a float")
    return v


def parse_json(data: bytes, where: str, *, error: type[DockbenchError] = ConfigError, hint: str = "",
               finite: bool = True) -> Any:
    """Parse JSON bytes: UTF-8, nested at most :data:`MAX_DEPTH` deep, numbers finite.

    Args:
        data: the document.
        where: what the messages call it (``"manifest /run/manifest.json"``).
        error: the DockbenchError subclass to raise.
        hint: appended to a message about a malformed document (e.g. "; the run directory is
            damaged").
        finite: refuse NaN, Infinity and numbers beyond float range (dockbench writes its run
            files with ``allow_nan=False``); False lets them through as floats.

    Returns:
        The parsed JSON value (dict, list, str, int, float, bool or None).

    Raises:
        error: the document is not UTF-8, not JSON, nests too deeply, has NaN or Infinity or a
            number out of float range, or an integer of more than 4300 digits.
    """
    try:
        text = data.decode("utf-8")
        doc = (json.loads(text, parse_constant=_no_constant, parse_float=_finite_float) if finite
               else json.loads(text))
    except RecursionError:
        raise error(_deep(where) + hint) from None
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        detail = " ".join(str(exc).split(";")[0].split())
        raise error(f"{where} is not valid JSON: {detail}{hint}") from None
    check_depth(doc, where, error)
    return doc


def load_json(path: str | Path, *, what: str, error: type[DockbenchError] = ConfigError, hint: str = "",
              finite: bool = True) -> Any:
    """:func:`read_limited` then :func:`parse_json` (``where`` is "WHAT PATH").

    Args:
        path: The JSON file.
        what: Its kind, a key of :data:`LIMITS_MB` (also the noun of the messages).
        error: The DockbenchError subclass to raise.
        hint: Appended to a message about a malformed document, as in :func:`parse_json`.
        finite: Refuse NaN, Infinity and out-of-range numbers, as in :func:`parse_json`.

    Returns:
        The parsed JSON value.

    Raises:
        FileNotFoundError: ``path`` does not exist (callers word this themselves).
        error: as :func:`read_limited` and :func:`parse_json`.
        ConfigError: ``DOCKBENCH_MAX_FILE_MB`` is set but is not a number > 0.
    """
    return parse_json(read_limited(path, what=what, error=error), f"{what} {path}", error=error, hint=hint,
                      finite=finite)
