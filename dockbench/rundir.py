"""Run directories: layout, the manifest, atomic writes, and what may be resumed.

Owns: ``DIR/manifest.json`` (resolved suite, controllers, versions, platform, git revision,
command line), reading a run directory's JSON files within limits and against their schemas
(:func:`read_manifest`, :func:`read_summary`: the one place every reader goes through), atomic
file replacement (write a temporary file beside the target, fsync,
rename), validating ``--out`` before anything is written, and checking that a ``--resume``
directory was made by the same suite. Does not own: the results (``dockbench.store``).
"""

from __future__ import annotations

import json
import os
import platform
import re
import stat
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from dockbench import __version__
from dockbench.errors import RunDirectoryError

__all__ = ["atomic_write_text", "atomic_write_bytes", "write_json", "read_manifest", "read_summary",
           "read_json_document", "check_manifest", "make_manifest",
           "check_out_dir", "default_out_dir", "RUN_FILES", "RUN_DIR_FILES", "foreign_files", "own_files",
           "suite_fingerprint"]

RUN_FILES = ("manifest.json", "results.sqlite", "summary.json", "report.html", "report.pdf")
"""The main files of a run directory: its manifest, results, summary and reports."""
RUN_DIR_FILES = (*RUN_FILES, "results.sqlite-wal", "results.sqlite-shm", "check.json", "leaderboard.md",
                 "episodes.csv", "episodes.parquet", ".lock")
"""Everything dockbench itself puts in a run directory (``--force`` removes exactly these)."""


_OWN_NAMES = "|".join(map(re.escape, RUN_DIR_FILES))
_OWN_TEMPORARY = re.compile(rf"\.(?:{_OWN_NAMES})\.(?:[a-z0-9_]{{8}}\.)?tmp")
"""dockbench's own temporary files: ``.NAME.XXXXXXXX.tmp`` (atomic writes) or ``.NAME.tmp``."""


def own_files(out: Path) -> list[Path]:
    """The files in ``out`` that dockbench wrote and ``--force`` may remove: regular files (not
    directories, links or special files) named as dockbench names them (``RUN_DIR_FILES`` and
    its temporary files), the lock excepted.

    Args:
        out: An existing run directory.

    Returns:
        The paths of those files, sorted.
    """
    return sorted(p for p in out.iterdir() if p.name != ".lock" and _is_own(p))


def _is_own(p: Path) -> bool:
    if p.name not in RUN_DIR_FILES and not _OWN_TEMPORARY.fullmatch(p.name):
        return False
    try:
        return stat.S_ISREG(p.lstat().st_mode)
    except OSError:
        return False


def foreign_files(out: Path) -> list[str]:
    """Names in ``out`` that dockbench did not write: anything but :func:`own_files` and the lock
    (a directory or link under one of dockbench's names counts as foreign).

    Args:
        out: An existing directory, typically an ``--out`` about to be replaced.

    Returns:
        The names (not paths) of those entries, sorted.
    """
    own = {p.name for p in own_files(out)}
    return sorted(p.name for p in out.iterdir() if p.name not in own and not (p.name == ".lock" and _is_own(p)))


_DEPENDENCIES = ("numpy", "scipy", "gymnasium", "control", "casadi", "osqp", "filterpy", "matplotlib",
                 "jinja2", "torch", "stable-baselines3", "ray")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically: readers see the old file or the new one.

    The data is written to a temporary file beside ``path``, fsynced, then renamed over it; on
    failure the temporary file is removed and ``path`` is left as it was.

    Args:
        path: The file to create or replace; its directory must exist.
        data: The complete new content.

    Raises:
        RunDirectoryError: The file cannot be written (an ``OSError``), naming ``path``.
    """
    path = Path(path)
    try:
        _atomic_write(path, data)
    except OSError as exc:
        raise RunDirectoryError(f"cannot write {path}: {exc.strerror or exc}") from None


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically, as :func:`atomic_write_bytes`.

    Args:
        path: The file to create or replace; its directory must exist.
        text: The complete new content.

    Raises:
        RunDirectoryError: The file cannot be written, naming ``path``.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON (and a final newline) to ``path`` atomically.

    Args:
        path: The file to create or replace; its directory must exist.
        data: A JSON-serializable value; NaN and infinities are not allowed.

    Raises:
        ValueError: ``data`` holds a NaN or an infinity (nothing is written).
        TypeError: ``data`` holds a value JSON cannot represent (nothing is written).
        RunDirectoryError: The file cannot be written, naming ``path``.
    """
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n")


DAMAGED = "; the run directory is damaged"


def read_json_document(path: str | Path, what: str) -> Any:
    """A JSON file of a run directory, parsed within limits: a regular file of at most the
    size limit of a ``what`` ("manifest", "summary", "check results file":
    ``dockbench.safeio.LIMITS_MB``), nested at most ``safeio.MAX_DEPTH`` deep, its numbers
    finite. What it must contain is the caller's (:func:`read_manifest`, :func:`read_summary`).

    Args:
        path: The JSON file to read.
        what: Which kind of file it is; selects the size limit and names it in messages.

    Returns:
        The parsed JSON value (not yet checked against any schema).

    Raises:
        FileNotFoundError: ``path`` does not exist (callers say what that means).
        RunDirectoryError: anything else, naming the file.
    """
    from dockbench.safeio import load_json

    return load_json(path, what=what, error=RunDirectoryError, hint=DAMAGED)


def read_manifest(run_dir: str | Path) -> dict[str, Any]:
    """``DIR/manifest.json``, checked against the manifest's schema (:func:`check_manifest`).

    Args:
        run_dir: The run directory.

    Returns:
        The manifest as a dict (see :func:`make_manifest` for its keys).

    Raises:
        RunDirectoryError: ``run_dir`` is no run directory, or its manifest is damaged.
    """
    run_dir = Path(run_dir)
    p = run_dir / "manifest.json"
    if not run_dir.is_dir():
        raise RunDirectoryError(f"run directory not found: {run_dir}")
    try:
        data = read_json_document(p, "manifest")
    except FileNotFoundError:
        raise RunDirectoryError(f"{run_dir} is not a dockbench run directory (no manifest.json)") from None
    check_manifest(data, p)
    return data


_OPTIONAL_FIELDS: dict[str, tuple[type, ...]] = {
    "dockbench_version": (str,), "created": (str,), "command": (str,), "git_revision": (str,),
    "workers": (int,), "backend": (str,), "versions": (dict,), "platform": (dict,), "resumed": (list,),
    "warnings": (list,), "trajectories": (int,),
}
_CONTROLLER_FIELDS: dict[str, tuple[type, ...]] = {
    "target": (str,), "privileged": (bool,), "kind": (str,), "summary": (str,), "config": (dict,),
}
"""(``options`` is --resume's to judge, with the controller it belongs to.)"""


def check_manifest(data: Any, p: Path) -> None:
    """What readers of a manifest rely on: a resolved suite (``dockbench.suites.check_suite_record``:
    every field of its type and range), controllers with an id and a target, and the optional
    fields (versions, platform, resumed, ...) of their types, null allowed.

    Args:
        data: The parsed manifest.
        p: The manifest's path, named in messages.

    Raises:
        RunDirectoryError: naming ``p`` and the key.
    """
    from dockbench.errors import ConfigError
    from dockbench.suites import check_suite_record

    if not isinstance(data, dict) or "suite" not in data or "controllers" not in data:
        raise RunDirectoryError(f"{p} is not a dockbench manifest (missing 'suite' or 'controllers')")
    suite, controllers = data["suite"], data["controllers"]
    if not (isinstance(suite, dict) and isinstance(suite.get("suite"), dict)
            and isinstance(suite["suite"].get("name"), str) and isinstance(suite.get("conditions"), list)):
        raise RunDirectoryError(f"{p}: 'suite' is not a resolved suite table{DAMAGED}")
    try:
        check_suite_record(suite, "suite")
    except ConfigError as exc:
        raise RunDirectoryError(f"{p}: {exc}{DAMAGED}") from None
    if not (isinstance(controllers, list)
            and all(isinstance(c, dict) and isinstance(c.get("id"), str) for c in controllers)):
        raise RunDirectoryError(f"{p}: 'controllers' must be a list of tables with an 'id'{DAMAGED}")
    for i, c in enumerate(controllers):
        _check_types(p, f"controllers[{i}]", c, _CONTROLLER_FIELDS, required=("target",))
    _check_types(p, "", data, _OPTIONAL_FIELDS)
    kept = data.get("trajectories")
    if kept is not None and not 0 <= kept <= 1000:
        raise RunDirectoryError(f"{p}: 'trajectories' must be in [0, 1000], got {kept}{DAMAGED}")
    if not all(isinstance(r, dict) for r in data.get("resumed") or []):
        raise RunDirectoryError(f"{p}: 'resumed' must be a list of tables{DAMAGED}")


def _check_types(p: Path, where: str, table: dict[str, Any], fields: dict[str, tuple[type, ...]],
                 required: tuple[str, ...] = ()) -> None:
    for key, types in fields.items():
        v = table.get(key)
        name = f"{where}.{key}" if where else key
        if v is None and key in required:
            raise RunDirectoryError(f"{p}: {name!r} is missing{DAMAGED}")
        if v is not None and (not isinstance(v, types) or isinstance(v, bool) and bool not in types):
            raise RunDirectoryError(f"{p}: {name!r} must be {' or '.join(t.__name__ for t in types)} or null, "
                                    f"got {type(v).__name__}{DAMAGED}")


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """``DIR/summary.json``, checked against the summary's schema (``dockbench.summary.check_summary``).

    Args:
        run_dir: The run directory.

    Returns:
        The summary as returned by ``dockbench.summary.check_summary``.

    Raises:
        RunDirectoryError: there is none (the run did not finish), or it is damaged.
    """
    p = Path(run_dir) / "summary.json"
    try:
        doc = read_json_document(p, "summary")
    except FileNotFoundError:
        raise RunDirectoryError(f"{run_dir} has no summary.json (the run did not finish; "
                                "resume it with dockbench run --out DIR --resume)") from None
    from dockbench.summary import check_summary

    return check_summary(doc, str(p))


def suite_fingerprint(suite_dict: dict[str, Any]) -> str:
    """A stable text of the resolved suite, without where it was loaded from.

    Args:
        suite_dict: The resolved suite as stored in the manifest; its ``"source"`` key is
            ignored.

    Returns:
        JSON text with sorted keys: two suites resolve alike exactly when their texts are equal.
    """
    d = {k: v for k, v in suite_dict.items() if k != "source"}
    return json.dumps(d, sort_keys=True)


def _git_revision() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"dockbench": __version__, "python": platform.python_version()}
    for name in _DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def make_manifest(*, suite_dict: dict[str, Any], controllers: list[dict[str, Any]], workers: int,
                  backend: str, argv: list[str] | None = None) -> dict[str, Any]:
    """The manifest of a new run: what was run, with which versions, where and how.

    Args:
        suite_dict: The resolved suite.
        controllers: One table per controller, each with an ``"id"`` and a ``"target"``.
        workers: Number of worker processes.
        backend: Name of the execution backend.
        argv: The command's arguments after ``dockbench``; None takes ``sys.argv[1:]``.

    Returns:
        A dict with ``dockbench_version``, ``created`` (local time, ISO 8601), ``command``,
            ``suite``, ``controllers``, ``workers``, ``backend``, ``versions`` (of dockbench,
            Python and the dependencies, None where not installed), ``platform`` and
            ``git_revision`` (None outside a git checkout).
    """
    return {
        "dockbench_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": " ".join(["dockbench", *(sys.argv[1:] if argv is None else argv)]),
        "suite": suite_dict,
        "controllers": controllers,
        "workers": workers,
        "backend": backend,
        "versions": _versions(),
        "platform": {"system": platform.system(), "release": platform.release(),
                     "machine": platform.machine(), "processor": platform.processor() or None,
                     "cpu_count": os.cpu_count(), "python": sys.version.split()[0]},
        "git_revision": _git_revision(),
    }


def default_out_dir(suite_name: str) -> Path:
    """``runs/<suite>-<timestamp>``, with a -2, -3, ... suffix if a run of that second exists.

    Args:
        suite_name: The suite's name, the first part of the directory's name.

    Returns:
        A path, relative to the working directory, that does not exist yet.
    """
    base = Path("runs") / f"{suite_name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def check_out_dir(out: Path, *, resume: bool, force: bool) -> None:
    """Refuse an --out that would mix runs or cannot be written (before writing anything).

    Args:
        out: The ``--out`` directory; it need not exist.
        resume: ``--resume`` was given: ``out`` must hold a run.
        force: ``--force`` was given: a non-empty ``out`` may be replaced if it is a dockbench
            run holding only dockbench's files.

    Raises:
        RunDirectoryError: ``out`` is not a directory; ``--resume`` and it holds no run; it is
            not empty and neither ``--resume`` nor ``--force`` was given; ``--force`` and it is
            no dockbench run or holds other files; or it (or its nearest existing parent) is
            not writable.
    """
    if out.exists() and not out.is_dir():
        raise RunDirectoryError(f"--out {out} exists and is not a directory")
    non_empty = out.is_dir() and any(p.name != ".lock" for p in out.iterdir())  # a lock alone is no run
    if resume:
        if not non_empty:
            raise RunDirectoryError(f"--resume: {out} holds no run to resume")
        return
    if non_empty and not force:
        raise RunDirectoryError(f"--out {out} exists and is not empty; use --resume to continue "
                                "that run or --force to replace it")
    if non_empty:  # --force: only a dockbench run, and only what dockbench wrote, is replaced
        read_manifest(out)
        others = foreign_files(out)
        if others:
            raise RunDirectoryError(f"--force replaces a dockbench run, but {out} also holds "
                                    f"{', '.join(others[:5])}; choose another --out")
    parent = out if out.is_dir() else next((p for p in out.parents if p.exists()), Path("."))
    if not os.access(parent, os.W_OK):
        raise RunDirectoryError(f"--out {out}: {parent} is not writable")
