"""Checking controllers before a run: built-ins here, users' code in a process of its own.

Owns: what validation learns of each controller before anything is written -- its
``config()`` (for the manifest), whether it has ``act_batch``, the suite its policy was
trained on -- and containing a user's controller (``module:attr``, an entry-point plugin)
while that is learned: it is imported, built, asked for its ``config()`` and given one
``reset`` and ``act`` on a first observation in a probe process forked from the harness's
fork server, each step under the suite's deadline for one episode
(:func:`dockbench.harness.episode_deadline`). Whatever that code does -- print, end its
process, hang, start threads -- the driver only receives plain data (JSON) and turns a
probe that died, overran or ended early into one :class:`~dockbench.errors.ConfigError`
naming the controller and what happened. dockbench's own controllers (:func:`trusted`) are
built in the calling process, as before: no process start per built-in.

Does not own: resolving ids (``dockbench.registry``), the run's workers
(``dockbench.harness``) or the episode (``dockbench.episode``).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from dockbench import errors
from dockbench.episode import CONTROLLER_FAULTS
from dockbench.errors import ConfigError, DockbenchError
from dockbench.registry import (
    BUILTIN,
    ControllerSpec,
    build_controller,
    resolve_controller,
)
from dockbench.suites import Suite

__all__ = ["trusted", "controller_config", "describe", "probe_controllers"]

_MAX_MESSAGE = 64 << 20
"""Bytes of one message from a probe at most (a config() with long training curves fits)."""
_TRAINED_KEYS = ("name", "dt_s", "delta_u_mps2", "u_min_mps2", "u_max_mps2")


def trusted(spec: ControllerSpec) -> bool:
    """Whether ``spec`` is dockbench's own code: a built-in id (``ID`` or ``ID@policy``) with
    the built-in's own target -- not a user class that calls itself by a built-in's name.

    Args:
        spec: A resolved controller spec.

    Returns:
        True for a built-in with its own target, else False.
    """
    entry = BUILTIN.get(spec.id.split("@")[0])
    return entry is not None and entry.target == spec.target


def controller_config(controller: Any) -> dict[str, Any]:
    """A controller's own description for the manifest: its optional ``config()`` dict.

    Args:
        controller: A built controller.

    Returns:
        ``config()``'s dict; ``{}`` without a callable ``config``; ``{"value": ...}`` for a
        JSON value that is not a dict; ``{"error": ...}`` if ``config()`` raised a controller
        fault or its result is not JSON-serializable.

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM during ``config()``.
    """
    fn = getattr(controller, "config", None)
    if not callable(fn):
        return {}
    try:
        cfg = fn()
        json.dumps(cfg, allow_nan=False)
    except KeyboardInterrupt:
        raise
    except CONTROLLER_FAULTS:  # a description must not break a run
        return {"error": "config() failed or is not JSON-serializable"}
    return cfg if isinstance(cfg, dict) else {"value": cfg}


def describe(controller: Any) -> dict[str, Any]:
    """What validation needs of a built controller, as plain (JSON) data: ``config`` (see
    :func:`controller_config`), ``act_batch`` (whether it has a callable one) and
    ``trained`` (the suite facts its policy's metadata records, else {}).

    Args:
        controller: A built controller.

    Returns:
        ``{"config": dict, "act_batch": bool, "trained": dict}``; ``trained`` holds only
        ``name``, ``dt_s``, ``delta_u_mps2``, ``u_min_mps2`` and ``u_max_mps2`` where the
        metadata gives them as numbers or text.

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM while the controller is asked.
    """
    try:
        policy = getattr(controller, "policy", None)
        trained = (getattr(policy, "metadata", None) or {}).get("suite") or {}
        trained = {k: trained[k] for k in _TRAINED_KEYS
                   if isinstance(trained, dict) and isinstance(trained.get(k), (int, float, str))}
    except KeyboardInterrupt:
        raise
    except CONTROLLER_FAULTS:  # advisory, as the warning it feeds
        trained = {}
    return {"config": controller_config(controller), "act_batch": callable(getattr(controller, "act_batch", None)),
            "trained": trained}


Resolver = tuple[Callable[..., list[ControllerSpec]], tuple, dict[str, Any]]
"""(function, args, kwargs) that resolves the run's controllers, run in the probe: a
module-level function (picklable) such as ``registry.parse_controller_list``."""


def probe_controllers(suite: Suite, resolve: Resolver, *, items: list[str] | None = None,
                      trust_model: bool = False) -> tuple[list[ControllerSpec], dict[int, dict[str, Any]], list[str]]:
    """Resolve and describe controllers in a probe process (see the module's docstring).

    Args:
        suite: the run's suite (its first scenario is the probe's observation; its
            ``success.wall_time_limit_s`` sets the deadline of each step).
        resolve: what gives the controllers, called in the probe (resolving a user's id or
            ``module:attr`` imports its code).
        items: ``--controllers`` items to resolve one at a time first (each imported on its
            own, so that a failure names it); None: ``resolve`` alone.
        trust_model: as ``--trust-model``.

    Returns:
        (specs, facts, threads): every spec; :func:`describe`'s dict of each spec that is
        not :func:`trusted`, by position (built-ins are neither built nor described here);
        the names of the non-daemon threads that importing and building them left running.

    Raises:
        DockbenchError: what resolving or building raised there (the same class and message),
            and ConfigError if the probe process died, ended early or overran its deadline.
    """
    from dockbench.harness import _context, episode_deadline

    limit = episode_deadline(suite)
    ctx = _context()
    reader, writer = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_probe_main, args=(writer, suite, resolve, items, trust_model), daemon=True)
    proc.start()  # a first fork server starts here, before the clock
    writer.close()
    what, stage = "--controllers", "starting"
    deadline = time.monotonic() + limit
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ConfigError(f"controller {what}: {stage} took longer than {limit:g} s (the suite's limit for "
                                  "one episode, success.wall_time_limit_s x 1.5 + 5 s); raise "
                                  "success.wall_time_limit_s if it needs longer")
            if not reader.poll(min(left, 0.25)):
                continue
            try:
                msg = json.loads(reader.recv_bytes(_MAX_MESSAGE))
            except (EOFError, OSError):  # it ended without its answer
                proc.join(timeout=5)
                raise ConfigError(f"controller {what}: the process that loads it ended ({_how(proc.exitcode)}) "
                                  f"while {stage}; a controller must not end its process -- nothing was run "
                                  "or written") from None
            kind = msg[0]
            if kind == "stage":
                what, stage = msg[1], msg[2]
                deadline = time.monotonic() + limit
            elif kind == "error":
                cls = getattr(errors, msg[1], None)
                if not (isinstance(cls, type) and issubclass(cls, DockbenchError)):
                    cls = ConfigError
                raise cls(msg[2])
            else:  # ("done", specs, facts, threads)
                out = [ControllerSpec(i, t, tuple((k, v) for k, v in o), bool(p), trust_model=bool(tm))
                       for i, t, o, p, tm in msg[1]]
                return out, {int(k): v for k, v in msg[2].items()}, list(msg[3])
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=5)
        reader.close()


def _how(code: int | None) -> str:
    if code is None:
        return "status unknown"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def _label(spec: ControllerSpec) -> str:
    return f"{spec.id!r} ({spec.target})"


def _probe_main(conn, suite: Suite, resolve: Resolver, items: list[str] | None, trust_model: bool) -> None:
    """The probe process: answer, then end at once (threads a controller left do not keep it)."""
    from dockbench.harness import _stdout_to_stderr, ignore_sigint

    ignore_sigint()  # Ctrl-C is the driver's, which ends this process

    try:
        with _stdout_to_stderr():
            _probe(conn, suite, resolve, items, trust_model)
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(0)


def _send(conn, *msg: Any) -> None:
    conn.send_bytes(json.dumps(msg).encode())


def _probe(conn, suite: Suite, resolve: Resolver, items: list[str] | None, trust_model: bool) -> None:
    def fail(exc: BaseException, message: str) -> None:
        if isinstance(exc, DockbenchError):  # already one clear line (bad option, unsafe policy file, ...)
            _send(conn, "error", type(exc).__name__, str(exc))
        else:
            _send(conn, "error", "ConfigError", f"{message}: {type(exc).__name__}: {exc}")

    before = set(threading.enumerate())
    for item in items or []:
        _send(conn, "stage", item, "importing it")
        try:
            resolve_controller(item, trust_model=trust_model)
        except BaseException as exc:  # noqa: BLE001 - whatever it raised is the answer
            return fail(exc, f"controller {item} cannot be imported")
    _send(conn, "stage", "--controllers", "resolving the controllers")
    fn, args, kwargs = resolve
    try:
        specs = fn(*args, **kwargs)
    except BaseException as exc:  # noqa: BLE001
        return fail(exc, "the controllers cannot be resolved")
    first = _first_observation(suite)
    facts: dict[str, dict[str, Any]] = {}
    for i, spec in enumerate(specs):
        if trusted(spec):
            continue
        _send(conn, "stage", _label(spec), "building it")
        try:
            controller = build_controller(spec)
        except BaseException as exc:  # noqa: BLE001
            return fail(exc, f"controller {_label(spec)} cannot be built")
        _send(conn, "stage", _label(spec), "calling its config()")
        try:
            facts[str(i)] = describe(controller)
        except BaseException as exc:  # noqa: BLE001
            return fail(exc, f"controller {_label(spec)}: config() raised")
        if first is not None:
            _send(conn, "stage", _label(spec), "calling reset() and act() on a first observation")
            scenario, obs = first
            try:
                controller.reset(scenario.episode_spec(privileged=spec.privileged))
                controller.act(obs)
            except BaseException:  # noqa: BLE001, S110 - a raise fails episodes, not the run
                pass
    threads = sorted(t.name for t in threading.enumerate() if t not in before and t.is_alive() and not t.daemon)
    _send(conn, "done", [[s.id, s.target, [list(o) for o in s.options], s.privileged, s.trust_model]
                         for s in specs], facts, threads)


def _first_observation(suite: Suite):
    """(scenario, first observation) of the suite's first scenario; None if it cannot be built
    (validation reports that itself)."""
    from dockbench.scenarios import make_scenario, scenario_keys
    from dockbench.simulation import LandingSim

    try:
        key = scenario_keys(suite)[0]
        scenario = make_scenario(suite, key.condition, key.index, key.split)
        return scenario, LandingSim(scenario).reset()
    except DockbenchError:
        return None
