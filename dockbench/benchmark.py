"""``dockbench run``: validate, plan, run, store, summarize -- one direction, no back-edges.

Owns: the order of a run (every input validated before anything is written; then manifest,
store, episodes, summary.json, reports) and resuming one. Does not own any of the steps
themselves (suites, registry, harness, store, summary, reports).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dockbench.errors import ConfigError, DockbenchError, RunDirectoryError
from dockbench.escape import terminal
from dockbench.registry import (
    BUILTIN,
    ControllerSpec,
    available_controllers,
    build_controller,
    controller_items,
    parse_controller_list,
)
from dockbench.rundir import (
    check_out_dir,
    default_out_dir,
    foreign_files,
    make_manifest,
    own_files,
    read_manifest,
    suite_fingerprint,
    write_json,
)
from dockbench.scenarios import make_scenario, make_scenarios, scenario_facts, scenario_keys
from dockbench.store import ResultStore
from dockbench.suites import (
    MAX_EPISODES_ALL_CONTROLLERS,
    Suite,
    load_suite,
    parse_suite,
    suite_to_dict,
)

__all__ = ["RunOptions", "run_benchmark", "write_summary"]


@dataclass
class RunOptions:
    """What ``dockbench run`` (or :func:`dockbench.run`) was asked to do: the user's input
    only, validated by :func:`run_benchmark`, which never changes it (what validation works
    out is a private plan)."""

    suite: str | None
    controllers: str | Sequence[str | ControllerSpec] | None = None
    """``--controllers``' text (ids, ``module:attr``, ``ID=PATH``, comma-separated; None or
    "all": every registered id), or a list of such items and specs of controller objects
    (:func:`dockbench.registry.object_spec`), which run in this process (``workers=0``)."""
    episodes: int | None = None
    """``--episodes``: episodes per sea state (None: the suite's)."""
    workers: int | None = None
    """``--workers``: worker processes, in [0, 256], 0 = in this process (None: the default)."""
    out: str | None = None
    """``--out``: the run directory (None: a new ``runs/<suite>-<time>``)."""
    resume: bool = False
    """``--resume``: continue the run in ``out``."""
    force: bool = False
    """``--force``: replace the run in ``out``."""
    seed: int | None = None
    """``--seed``: the suite's seed (None: the suite's)."""
    trust_model: bool = False
    """``--trust-model``."""
    backend: str = "local"
    """``--backend``: ``"local"`` or ``"ray"``."""
    ray_address: str | None = None
    """``--ray-address``: a Ray cluster to join (``backend="ray"`` only)."""
    progress: bool = True
    """Show the progress bar and live leaderboard on stderr."""
    trajectories: int | None = None
    """Scenarios per sea state whose trajectories are stored (None: 3, or the resumed run's)."""
    argv: list[str] | None = None
    """The command line's arguments, recorded in the manifest (None: this process's)."""
    command: str | None = None
    """What the manifest records as the command instead of ``dockbench`` + ``argv`` (the
    Python API records its call)."""
    thresholds: str | None = None
    """``--check FILE``: validated against the run's controllers and sea states before any
    episode runs (the gate itself is judged after the summary, by ``dockbench.check``)."""


@dataclass
class _Plan:
    """What validation worked out from a :class:`RunOptions`: the run as it will be made."""

    suite: Suite
    specs: list[ControllerSpec]
    out: Path
    manifest: dict[str, Any] | None
    workers: int
    trajectories: int = 3
    configs: dict[str, Any] = field(default_factory=dict)
    batchable: set[int] = field(default_factory=set)
    scenario_rows: list[dict[str, Any]] | None = None
    """The store's facts of every scenario, made by validation (where building a scenario can
    refuse the suite); None: each comes with its scenario's first episode."""
    warnings: list[str] = field(default_factory=list)
    """Things worth saying that are not errors (printed before the run, kept in the manifest)."""


def _spec_dict(spec: ControllerSpec) -> dict[str, Any]:
    entry = available_controllers().get(spec.id.split("@")[0])
    if entry is not None and entry.target != spec.target:  # a user class that calls itself "pid"
        entry = None
    return {"id": spec.id, "target": spec.target, "options": dict(spec.options),
            "privileged": spec.privileged, "kind": entry.kind if entry else "user",
            "summary": entry.summary if entry else "", "trust_model": spec.trust_model}


def _specs_from_manifest(manifest: dict[str, Any], out: Path, *, trust_model: bool) -> list[ControllerSpec]:
    """The controllers of a run to resume, resolved as if named on this command line.

    A run directory is data: its manifest may name registered ids (``lqr``, a plugin's id) and
    a policy file for an agent id (``ppo@stem`` with its ``policy_path``), which resolve through
    the registry exactly as ``--controllers`` would; it never says what code to run. A
    ``module:attr`` the manifest records is refused: the user names it again with
    ``--controllers``. ``trust_model`` is this command line's ``--trust-model``, never the file's.

    Raises:
        RunDirectoryError: a controller is not a registered id, its recorded target is not the
            registry's, or its options are other than a policy file's path.
    """
    from dockbench.registry import resolve_controller

    registry = available_controllers()
    where = f"--resume: {out / 'manifest.json'}"
    specs = []
    for c in manifest["controllers"]:
        cid, target, options = c["id"], c.get("target"), c.get("options") or {}
        base, at, _ = cid.partition("@")
        entry = registry.get(base)
        if entry is None or target != entry.target:
            raise RunDirectoryError(
                f"{where} names controller {cid!r} by the code reference {target!r}, which is not a "
                "registered controller; a run directory never says what code to run: to resume, name "
                "every controller again with --controllers (the same ids, in the same order)")
        path = options.get("policy_path") if isinstance(options, dict) else None
        if not isinstance(options, dict) or set(options) - {"policy_path", "trust_model"} \
                or bool(at) != isinstance(path, str):  # (trust_model: recorded by older runs, never read)
            shown = sorted(map(str, options))[:5] if isinstance(options, dict) else type(options).__name__
            raise RunDirectoryError(f"{where}: controller {cid!r} has options {shown}; a resumed run "
                                    "takes only a policy file's path (policy_path, for an ID@FILE "
                                    "controller) from its manifest")
        spec = resolve_controller(f"{base}={path}" if at else base, trust_model=trust_model)
        if spec.id != cid:
            raise RunDirectoryError(f"{where}: controller {cid!r} resolves to {spec.id!r} now; start a new --out")
        specs.append(spec)
    return specs


def _resolve_suite(opts: RunOptions, manifest: dict[str, Any] | None) -> Suite:
    if opts.suite is None:
        if manifest is None:
            raise ConfigError("--suite is required (a shipped name or a .toml path)")
        data = {k: v for k, v in manifest["suite"].items() if k != "source"}
        try:  # the whole suite schema (names, relations): more than reading the manifest checked
            suite = parse_suite(data, manifest["suite"].get("source", "manifest"))
        except ConfigError as exc:
            raise RunDirectoryError(f"{opts.out}/manifest.json: {exc}; the run directory is damaged") from None
    else:
        suite = load_suite(opts.suite)
    suite = suite.with_overrides(seed=opts.seed, episodes=opts.episodes)
    now = suite_to_dict(suite)
    if manifest is not None and suite_fingerprint(now) != suite_fingerprint(manifest["suite"]):
        was = {k: v for k, v in manifest["suite"].items() if k != "source"}
        diff = _differences(was, {k: v for k, v in now.items() if k != "source"})
        shown = "; ".join(f"{path} {a!r} in the run, {b!r} now" for path, a, b in diff[:3])
        more = f" (and {len(diff) - 3} more)" if len(diff) > 3 else ""
        raise RunDirectoryError(
            f"--resume: {opts.out} was made by suite {manifest['suite']['suite']['name']!r} with other "
            f"settings ({shown}{more}); resume it with the same suite and options, or start a new --out")
    return suite


def _table_names(v: Any) -> list[Any] | None:
    """The names of a list of tables (a suite's conditions) when each has its own; else None."""
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        return None
    names = [x.get("name") for x in v]
    return names if len(set(names)) == len(names) else None


def _differences(a: Any, b: Any, path: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted path, value in a, value in b) where two JSON-like documents differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += _differences(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
        return out
    na, nb = _table_names(a), _table_names(b)
    if na is not None and nb is not None:  # tables with unique names (conditions): match by name
        if na != nb and sorted(map(str, na)) == sorted(map(str, nb)):
            return [(f"{path} order", na, nb)]
        ta, tb = dict(zip(na, a)), dict(zip(nb, b))
        out = []
        for n in [*na, *(x for x in nb if x not in ta)]:
            if n in ta and n in tb:
                out += _differences(ta[n], tb[n], f"{path}[{n}]")
            else:
                out.append((f"{path}[{n}]", "present" if n in ta else "absent", "present" if n in tb else "absent"))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += _differences(x, y, f"{path}[{i}]")
        return out
    return [] if json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str) \
        else [(path, a, b)]


def _validate(opts: RunOptions) -> _Plan:
    if opts.workers is not None and not 0 <= opts.workers <= 256:
        raise ConfigError(f"--workers must be in [0, 256] (0 = in this process), got {opts.workers}")
    if opts.trajectories is not None and not 0 <= opts.trajectories <= 1000:
        raise ConfigError(f"--trajectories must be in [0, 1000], got {opts.trajectories}")
    if opts.backend not in ("local", "ray"):
        raise ConfigError(f"--backend must be 'local' or 'ray', got {opts.backend!r}")
    if opts.ray_address is not None and opts.backend != "ray":
        raise ConfigError("--ray-address needs --backend ray")
    if opts.backend == "ray":
        from dockbench.raybackend import probe_address

        probe_address(opts.ray_address)
    if opts.resume and opts.force:
        raise ConfigError("--resume continues a run and --force replaces it: give one of them")
    if opts.out is not None and not str(opts.out).strip():
        raise ConfigError("--out must name a directory, got an empty string")
    if opts.resume and opts.out is None:
        raise ConfigError("--resume needs --out DIR (the run directory to continue)")
    out = Path(opts.out) if opts.out else None
    manifest = None
    if opts.resume:
        check_out_dir(out, resume=True, force=False)
        manifest = read_manifest(out)
        db = out / "results.sqlite"
        for path in (out, out / "manifest.json", db):  # a resume writes all three
            if path.exists() and not os.access(path, os.W_OK):
                raise RunDirectoryError(f"--resume: {path} is not writable; fix its permissions to continue the run")
        if db.exists():  # readable, and of this run, before anything is written
            with ResultStore(db, readonly=True) as store:
                stored = store.get_meta("suite")
            if stored is not None and stored != suite_fingerprint(manifest["suite"]):
                raise RunDirectoryError(f"{db} belongs to another suite than {out}/manifest.json")
    suite = _resolve_suite(opts, manifest)
    if out is None:
        out = default_out_dir(suite.name)
    if not opts.resume:
        check_out_dir(out, resume=False, force=opts.force)
    from dockbench.harness import default_workers

    workers = default_workers() if opts.workers is None else opts.workers
    if manifest is not None and opts.controllers is None:
        specs, facts = _controllers(suite, opts, workers, manifest=manifest, out=out)
    else:
        specs, facts = _controllers(suite, opts, workers)
        if manifest is not None and [s.id for s in specs] != [c["id"] for c in manifest["controllers"]]:
            raise RunDirectoryError(
                f"--resume: {out} was run with controllers {', '.join(c['id'] for c in manifest['controllers'])}; "
                "leave out --controllers to resume it, or start a new --out")
    total = len(specs) * len(suite.conditions) * suite.episodes
    if total > MAX_EPISODES_ALL_CONTROLLERS:
        raise ConfigError(f"{len(specs)} controllers x {len(suite.conditions)} conditions x {suite.episodes} "
                          f"episodes is {total} episodes, above the {MAX_EPISODES_ALL_CONTROLLERS} limit of a "
                          "run (reading a run holds ~1.5 kB per episode); split it into runs of fewer "
                          "controllers, sea states or episodes")
    plan = _Plan(suite, specs, out, manifest, workers)
    for i, spec in enumerate(specs):
        plan.configs[spec.id] = facts[i]["config"]
        if facts[i]["act_batch"] and not spec.privileged:
            plan.batchable.add(i)
        plan.warnings += _trained_elsewhere(spec.id, facts[i]["trained"], suite)
    if manifest is not None:
        _same_controllers(out, manifest, specs, plan.configs)
        kept = manifest.get("trajectories")  # absent in runs made before it was recorded
        if kept is not None and (isinstance(kept, bool) or not isinstance(kept, int) or not 0 <= kept <= 1000):
            raise RunDirectoryError(f"--resume: {out / 'manifest.json'}: trajectories must be an integer in "
                                    f"[0, 1000], got {str(kept)[:40]!r}; the run directory is damaged")
        if opts.trajectories is not None and kept is not None and opts.trajectories != kept:
            raise RunDirectoryError(f"--resume: {out} stores trajectories of {kept} scenarios per sea state; "
                                    "leave out --trajectories to resume it")
    else:
        kept = None
    plan.trajectories = next(v for v in (opts.trajectories, kept, 3) if v is not None)  # given, the run's, 3
    if suite.initial.reference != "deck":  # a start below a wave crest is bad input: before writing
        plan.scenario_rows = _scenario_rows(suite)  # (kept: the store needs these facts anyway)
    if opts.thresholds is not None:  # a bad gate file is bad input: say so before the run, not after
        from dockbench.check import load_thresholds

        try:
            load_thresholds(opts.thresholds, {"controllers": {s.id: {} for s in specs},
                                              "conditions": {c.name: {} for c in suite.conditions}})
        except ConfigError as exc:
            raise ConfigError(f"--check: {exc}") from None
    return plan


def _builtin_item(item: str) -> bool:
    """Whether a ``--controllers`` item can only name dockbench's own code: a built-in id,
    or ``ID=PATH`` of one (a built-in id cannot be shadowed by a plugin). Anything else --
    ``module:attr``, a plugin's id -- is a user's code."""
    return (item.partition("=")[0].strip() if "=" in item else item) in BUILTIN


def _controllers(suite: Suite, opts: RunOptions, workers: int, *, manifest: dict[str, Any] | None = None,
                 out: Path | None = None) -> tuple[list[ControllerSpec], dict[int, dict[str, Any]]]:
    """The run's controllers -- resolved from ``opts.controllers``, or from the ``manifest``
    of the run in ``out`` being resumed (:func:`_specs_from_manifest`) -- and what validation
    needs of each (``dockbench.probe.describe``), failing now, not in a worker, if one cannot
    be built.

    Users' controllers are imported and built only in a probe process
    (``dockbench.probe.probe_controllers``): what they print, a process they end, a hang or a
    thread they leave cannot reach this process or its exit status. dockbench's own are
    built here (no process start per built-in), their output sent to stderr too.

    Raises:
        ConfigError: a controller cannot be resolved or built, its probe died or overran,
            or (with ``--workers 0``, which runs controllers in this process) it leaves a
            non-daemon thread running, which would keep dockbench from exiting.
    """
    from dockbench.harness import _stdout_to_stderr
    from dockbench.probe import describe, probe_controllers

    facts: dict[int, dict[str, Any]] = {}
    threads: list[str] = []
    tm = {"trust_model": opts.trust_model}
    if manifest is None:
        items = controller_items(opts.controllers)
        resolve = (parse_controller_list, (opts.controllers,), tm)
        objects = [t.id for t in items if isinstance(t, ControllerSpec)]
        if objects and (workers != 0 or opts.backend != "local"):
            raise ConfigError(f"controller objects ({', '.join(map(repr, objects))}) run in the process that "
                              "made them: run with workers=0 and the local backend, or name their class as "
                              "'module:attr' to run them in worker processes")
        # objects come with workers=0, which runs every controller in this process (trusted code)
        builtin = bool(objects) or all(_builtin_item(t) for t in items)
    else:  # a resumed run's ids (its manifest's code references are checked in the resolving)
        items = None
        resolve = (_specs_from_manifest, (manifest, out), tm)
        builtin = all(isinstance(c, dict) and _builtin_item(str(c.get("id", "")).partition("@")[0])
                      for c in manifest["controllers"])
    if builtin:  # only dockbench's own code is imported here
        fn, args, kwargs = resolve
        specs = fn(*args, **kwargs)
    else:
        specs, facts, threads = probe_controllers(suite, resolve, items=items, trust_model=opts.trust_model)
    if threads and workers == 0:
        users = [repr(s.id) for i, s in enumerate(specs) if i in facts]
        raise ConfigError(f"--workers 0 runs controllers in this process, and {', '.join(users)} "
                          f"{'leaves' if len(users) == 1 else 'leave'} a non-daemon thread running once imported "
                          f"and built ({', '.join(map(repr, threads))}), which would keep dockbench from exiting; "
                          "run it in worker processes (--workers 1 or more) or make the thread a daemon")
    with _stdout_to_stderr():  # stdout is the leaderboard's
        for i, spec in enumerate(specs):
            if i in facts:
                continue
            try:
                facts[i] = describe(build_controller(spec))
            except DockbenchError:  # already one clear line (bad option, unsafe policy file, ...)
                raise
            except Exception as exc:  # noqa: BLE001
                raise ConfigError(f"controller {spec.id!r} ({spec.target}) cannot be built: "
                                  f"{type(exc).__name__}: {exc}") from None
    return specs, facts


def _same_controllers(out: Path, manifest: dict[str, Any], specs: list[ControllerSpec],
                      configs: dict[str, Any]) -> None:
    """--resume: every controller must be the one the run started with -- same target, options
    and configuration (a policy file's weight digest included), not just the same id."""
    def norm(v: Any) -> Any:  # where a policy file lies may change (another machine); its digest may not
        v = json.loads(json.dumps(v, default=str))  # (trust_model: this command line's, never compared)
        return {k: x for k, x in v.items() if k not in ("policy_file", "policy_path", "trust_model")} \
            if isinstance(v, dict) else v

    recorded = {c.get("id"): c for c in manifest["controllers"] if isinstance(c, dict)}
    for spec in specs:
        was, now = recorded.get(spec.id, {}), {**_spec_dict(spec), "config": configs.get(spec.id, {})}
        for field_ in ("target", "options", "config"):
            a, b = norm(was.get(field_)), norm(now[field_])
            if a != b:
                if isinstance(a, dict) and isinstance(b, dict):
                    keys = sorted(k for k in {*a, *b} if a.get(k) != b.get(k))
                    what = f"{field_} {', '.join(keys[:4])}"
                else:
                    what = f"{field_} {a!r} -> {b!r}"
                raise RunDirectoryError(f"--resume: controller {spec.id!r} is not the one {out} was run with "
                                        f"({what} differ); start a new --out")


def _trained_elsewhere(cid: str, trained: dict[str, Any], suite: Suite) -> list[str]:
    """A learned policy run on dynamics other than those it was trained on (control period,
    thrust step or range): allowed -- transfer is a question one may ask -- but said.
    ``trained``: the suite facts its policy records (``dockbench.probe.describe``)."""
    d = suite.dynamics
    diff = [f"{key} {trained[key]:g} vs {getattr(d, key):g}"
            for key in ("dt_s", "delta_u_mps2", "u_min_mps2", "u_max_mps2")
            if isinstance(trained.get(key), (int, float)) and trained[key] != getattr(d, key)]
    if not diff:
        return []
    return [f"{cid}'s policy was trained on suite {trained.get('name', '?')!r}, with other dynamics than "
            f"suite {suite.name!r} (trained vs here: {', '.join(diff)}); its results measure transfer"]


def _claim(out: Path, opts: RunOptions, suite_name: str):
    """(directory, lock) of this run. A default ``runs/<suite>-<time>`` that another run took
    meanwhile (two runs started in one second) gives way to the next free name
    (``default_out_dir`` skips the taken one, which now exists)."""
    default = opts.out is None and not opts.resume
    for _ in range(100):
        try:
            return out, _prepare_dir(out, opts.force and not opts.resume, fresh=not opts.resume)
        except _Taken:
            if not default:
                raise RunDirectoryError(f"--out {out} is in use by another dockbench run; wait for it or "
                                        "choose another --out") from None
            out = default_out_dir(suite_name)
    raise RunDirectoryError(f"no free run directory next to {out}; choose an --out")


class _Taken(Exception):
    """The directory is locked or was written by another run after it was checked."""


def _prepare_dir(out: Path, force: bool, *, fresh: bool = True):
    """Create ``out``, take its lock (held until the returned handle is closed), then clear it
    for --force -- in that order, so no two runs write or delete one directory at once. A
    fresh run finds nothing but the lock, or another run got there first (``_Taken``)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirectoryError(f"cannot create --out {out}: {exc.strerror or exc}") from None
    lock = _lock(out)
    if fresh and not force and any(p.name != ".lock" for p in out.iterdir()):
        if lock is not None:
            lock.close()
        raise _Taken(str(out))
    if force:  # check_out_dir has made sure that dockbench wrote everything here
        if foreign_files(out):
            raise RunDirectoryError(f"--force: {out} changed since it was checked; choose another --out")
        for p in own_files(out):  # regular files only: never a directory, never through a link
            p.unlink()
    return lock


def _lock(out: Path):
    """An exclusive advisory lock on ``out/.lock`` (POSIX flock; elsewhere none)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    handle = open(out / ".lock", "a")  # noqa: SIM115 - held for the whole run
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise _Taken(str(out)) from None
    return handle


def write_summary(out: Path, store: ResultStore, manifest: dict[str, Any]) -> dict[str, Any]:
    """Build the run's summary from its store and write it as ``out/summary.json``.

    Args:
        out: The run directory.
        store: The run's result store.
        manifest: The run's manifest.

    Returns:
        The summary, as written.

    Raises:
        RunDirectoryError: the store cannot be read or holds damaged latencies, or
            summary.json cannot be written.
    """
    from dockbench.summary import build_summary

    summary = build_summary(store, manifest)
    write_json(out / "summary.json", summary)
    return summary


def run_benchmark(opts: RunOptions, after: Callable[[Path, dict[str, Any]], Any] | None = None
                  ) -> tuple[Path, dict[str, Any]]:
    """Run (or resume) a benchmark; return (run directory, summary).

    ``after(directory, summary)`` runs while the directory is still locked: what it writes
    there (the CLI's reports and check.json) cannot meet another run's ``--force`` or
    ``--resume``.

    Args:
        opts: What to run; never changed.
        after: Called as ``after(directory, summary)`` after summary.json is written, while
            the directory is locked; None: nothing.

    Returns:
        (run directory, summary): the directory the run was written to and its summary.json
        content.

    Raises:
        DockbenchError: bad input (before anything is written) or a run directory that
            cannot be written.
        KeyboardInterrupt: Ctrl-C (or SIGTERM, as the CLI raises it). Once the run directory
            is claimed, the exception carries it as ``run_dir`` (else None): every episode
            stored so far is kept there, and ``--resume`` continues the run."""
    plan = _validate(opts)
    for text in plan.warnings:
        print(f"dockbench: warning: {terminal(text)}", file=sys.stderr)
    # -- from here on, files are written -------------------------------------------------
    out, lock = None, None
    try:
        out, lock = _claim(plan.out, opts, plan.suite.name)
        plan.out = out
        summary = _run_in(plan, opts)
        if after is not None:
            after(out, summary)
        return out, summary
    except KeyboardInterrupt as exc:
        exc.run_dir = out  # where the episodes stored so far are (None: nothing claimed yet)
        raise
    finally:
        if lock is not None:
            lock.close()


def _run_in(plan: _Plan, opts: RunOptions) -> dict[str, Any]:
    out, manifest, workers = plan.out, plan.manifest, plan.workers
    if manifest is None:
        controllers = [{**_spec_dict(s), "config": plan.configs.get(s.id, {})} for s in plan.specs]
        manifest = make_manifest(suite_dict=suite_to_dict(plan.suite), controllers=controllers,
                                 workers=workers, backend=opts.backend, argv=opts.argv)
        if opts.command is not None:
            manifest["command"] = opts.command
        manifest["trajectories"] = plan.trajectories
        if plan.warnings:
            manifest["warnings"] = list(plan.warnings)
    else:
        manifest.setdefault("resumed", []).append(
            {"at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "workers": workers, "backend": opts.backend})
    with ResultStore(out / "results.sqlite", create=True) as store:  # writable? before the manifest changes
        stored_fp = store.get_meta("suite")
        fp = suite_fingerprint(manifest["suite"])
        if stored_fp is None:
            store.set_meta("suite", fp)
        elif stored_fp != fp:
            raise RunDirectoryError(f"{out}/results.sqlite belongs to another suite than its manifest")
        write_json(out / "manifest.json", manifest)
        if plan.scenario_rows is not None:  # made by validation; else each comes with its first episode
            _store_scenarios(store, plan.scenario_rows)
        _run(store, plan, opts)
        return write_summary(out, store, manifest)


def _scenario_rows(suite: Suite) -> list[dict[str, Any]]:
    """The store's scenario facts of every evaluation scenario, building each one (building
    refuses a start below the deck). Built ``_FACTS_CHUNK`` at a time (make_scenarios), so a
    suite of many episodes never holds all its deck records."""
    keys = scenario_keys(suite)
    return [f for i in range(0, len(keys), _FACTS_CHUNK)
            for f in scenario_facts(make_scenarios(suite, keys[i:i + _FACTS_CHUNK]))]


_FACTS_CHUNK = 256


def _store_scenarios(store: ResultStore, rows: list[dict[str, Any]]) -> None:
    """Add the facts of the scenarios the store lacks."""
    have = {(r["condition"], r["scenario"]) for r in store.scenarios()}
    rows = [r for r in rows if (r["condition"], r["scenario"]) not in have]
    if rows:
        store.add_scenarios(rows)


def _run(store: ResultStore, plan: _Plan, opts: RunOptions) -> None:
    from dockbench.harness import plan_work, run_items
    from dockbench.progress import RunProgress

    suite, specs, workers = plan.suite, plan.specs, plan.workers
    done = store.done_keys()
    items = plan_work(suite, specs, done, trajectories_per_condition=plan.trajectories)
    total = len(items) + sum(1 for d in done if d[0] in {s.id for s in specs})
    progress = RunProgress(total, total - len(items), enabled=opts.progress)

    have_facts = {(r["condition"], r["scenario"]) for r in store.scenarios()}

    def sink(res) -> None:
        # every stored episode has its scenario's facts, in the same transaction: they come with
        # the scenario's first episode from the process that built it; a row the driver made
        # (a crashed or overdue worker's episode) or the first after a resume may bring none
        key = (res.condition, res.scenario)
        facts = res.scenario_facts
        if facts is None and key not in have_facts and res.split == "eval":
            facts = make_scenario(suite, *key).facts()
        store.add_episode(res.row(), res.trajectory, res.decision_us, facts)
        if facts is not None:
            have_facts.add(key)
        progress.update(res)

    with progress:
        if opts.backend == "ray":
            from dockbench.raybackend import run_items_ray

            run_items_ray(suite, specs, items, sink, workers=workers, address=opts.ray_address,
                          batchable=plan.batchable, scenario_facts=plan.scenario_rows is None)
        else:
            run_items(suite, specs, items, sink, workers=workers, batchable=plan.batchable,
                      scenario_facts=plan.scenario_rows is None)
