"""The benchmark harness: every (controller, scenario) pair, once, in parallel, resumably.

Owns: planning the work left to do (everything not already in the store), running it in
worker processes (or in this process with ``workers=0``), fault isolation between episodes
and processes, and handing each finished episode to the driver, which alone writes the
store. Does not own: the episode itself (``dockbench.episode``), the store's schema
(``dockbench.store``) or statistics.

Workers receive (controller spec, batch of scenario keys) and return records; a scenario is
rebuilt from the suite in the worker, so results never depend on the worker count, the
order, or the backend. Each worker talks to the driver over its own pipe: a worker killed
mid-message (SIGKILL, OOM) corrupts only its own channel. A worker that dies is replaced; the
episode it was running is retried once, then recorded as ``worker_crash``. A controller that
hangs inside C code (where the in-episode alarm cannot reach) is killed at the hard deadline
(wall-time limit x 1.5 + 5 s) and recorded as ``wall_timeout``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import multiprocessing as mp
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any

from dockbench.episode import CONTROLLER_FAULTS, EpisodeResult, run_episode
from dockbench.registry import ControllerSpec, build_controller
from dockbench.scenarios import (
    ScenarioKey,
    make_scenarios,
    scenario_facts,
    scenario_keys,
)
from dockbench.suites import Suite

__all__ = ["WorkItem", "plan_work", "run_items", "default_workers"]


@dataclass(frozen=True)
class WorkItem:
    """One episode to run: controller (index into the spec list) x scenario."""

    controller: int
    """Index of the controller in the run's spec list."""
    key: ScenarioKey
    """The scenario."""
    record_trajectory: bool = False
    """Record the episode's trajectory (``EpisodeResult.trajectory``)."""
    batch: bool = True
    """May run inside a batch of its controller (False after a batch it was in failed)."""


def default_workers() -> int:
    """The default number of worker processes: the CPUs this process may run on.

    Returns:
        The size of the CPU affinity set (the CPU count where there is none), at least 1.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def plan_work(suite: Suite, specs: list[ControllerSpec], done: set[tuple[str, str, int, str]],
              *, episodes: int | None = None, trajectories_per_condition: int = 3,
              split: str = "eval") -> list[WorkItem]:
    """Every (controller, scenario) pair not yet in ``done``, controller by controller (so
    consecutive items can share a batch when the controller has ``act_batch``).

    Args:
        suite: The suite.
        specs: The controllers, in run order; items refer to them by index.
        done: The ``(controller id, condition, index, split)`` of episodes already stored.
        episodes: Scenarios per condition; None takes the suite's.
        trajectories_per_condition: Scenarios 0 .. N - 1 of each condition record their
            trajectory.
        split: ``"eval"`` or ``"train"``.

    Returns:
        The items left to run.

    Raises:
        ConfigError: ``episodes`` is below 1 (``scenario_keys``).
    """
    items = []
    keys = scenario_keys(suite, split, episodes)
    for ci, spec in enumerate(specs):
        for key in keys:
            if (spec.id, key.condition, key.index, key.split) in done:
                continue
            items.append(WorkItem(ci, key, key.index < trajectories_per_condition))
    return items


ResultSink = Callable[[EpisodeResult], None]
WORKER_CRASH_ERROR = "worker process died twice running this episode"


def _failure(spec: ControllerSpec, key: ScenarioKey, reason: str, error: str) -> EpisodeResult:
    return EpisodeResult(controller=spec.id, condition=key.condition, scenario=key.index,
                         split=key.split, failure_reason=reason, error=error)


class _Runner:
    """Builds controllers lazily (one instance per process) and runs work items."""

    _SCENARIO_CACHE = 1024  # ~25 kB each: scenarios are shared by every controller of a run

    def __init__(self, suite: Suite, specs: list[ControllerSpec], *, facts: bool = False):
        from dockbench.kernels import warm

        warm()  # compiled before the first episode's wall-clock alarm is armed
        self.suite, self.specs = suite, specs
        self._controllers: dict[int, Any] = {}
        self._scenarios: dict[ScenarioKey, Any] = {}
        self._shadows: dict[int, Any] = {}
        self._facts: dict[ScenarioKey, dict[str, Any]] | None = {} if facts else None

    def scenario(self, key: ScenarioKey):
        """The scenario of ``key`` (pure, so a process keeps the recent ones for the next controller)."""
        return self.scenarios([key])[0]

    def scenarios(self, keys: list[ScenarioKey]) -> list:
        """The scenarios of ``keys``, the missing ones built together (:func:`make_scenarios`,
        bit for bit ``make_scenario``'s)."""
        # the cached ones are taken first: keeping the new ones can evict them from the cache
        have = {k: self._scenarios[k] for k in keys if k in self._scenarios}
        missing = list(dict.fromkeys(k for k in keys if k not in have))
        if missing:
            made = make_scenarios(self.suite, missing)
            facts = scenario_facts(made) if self._facts is not None else [None] * len(made)
            for key, sc, f in zip(missing, made, facts):
                if len(self._scenarios) >= self._SCENARIO_CACHE:
                    self._scenarios.pop(next(iter(self._scenarios)))
                self._scenarios[key] = have[key] = sc
                if self._facts is not None:  # the store's facts, made where the scenario is built anyway
                    self._facts[key] = f
        return [have[k] for k in keys]

    def _with_facts(self, res: EpisodeResult, key: ScenarioKey) -> EpisodeResult:
        """Attach the facts of ``key``'s scenario to its first result from this process."""
        if self._facts:
            res.scenario_facts = self._facts.pop(key, None)
        return res

    def _controller(self, ci: int) -> Any:
        controller = self._controllers.get(ci)
        if controller is None:
            controller = self._controllers[ci] = build_controller(self.specs[ci])
        return controller

    def run(self, item: WorkItem) -> EpisodeResult:
        spec = self.specs[item.controller]
        try:
            controller = self._controller(item.controller)
        except KeyboardInterrupt:
            raise
        except CONTROLLER_FAULTS as exc:  # a broken controller fails its episodes
            return _failure(spec, item.key, "controller_error", f"building the controller failed: "
                                                                f"{type(exc).__name__}: {exc}")
        scenario = self.scenario(item.key)
        return self._with_facts(run_episode(scenario, controller, controller_id=spec.id, privileged=spec.privileged,
                                            record_trajectory=item.record_trajectory), item.key)

    def try_batch(self, items: list[WorkItem], on_start=None) -> list[EpisodeResult] | None:
        """Run items of one controller through ``act_batch`` if it has one; else None.

        Items flagged ``batch=False`` (they were in a batch that killed its worker) run as
        batches of one: still ``act_batch``, so their rows match any other grouping.
        ``on_start(positions)`` is called before each batch runs (a worker announces it)."""
        from dockbench.batch import run_batch, supports_batch

        spec = self.specs[items[0].controller]
        if spec.privileged:
            return None
        try:
            controller = self._controller(items[0].controller)
        except KeyboardInterrupt:
            raise
        except CONTROLLER_FAULTS:  # reported per episode by run()
            return None
        scenarios = self.scenarios([it.key for it in items])
        if not supports_batch(controller, scenarios):
            return None

        def factory():
            return build_controller(spec)

        ci = items[0].controller
        if ci not in self._shadows:  # one per process and controller, so it is warm
            try:
                self._shadows[ci] = factory()
            except KeyboardInterrupt:
                raise
            except CONTROLLER_FAULTS:  # built once already: run() reports what it raises now
                return None
        groups = [list(range(len(items)))] if all(it.batch for it in items) else [[i] for i in range(len(items))]
        out: list[EpisodeResult] = []
        for g in groups:
            if on_start is not None:
                on_start(g)
            out += run_batch([scenarios[i] for i in g], controller, controller_id=spec.id,
                             controller_factory=factory, shadow=self._shadows[ci],
                             record_trajectory=[items[i].record_trajectory for i in g])
        return [self._with_facts(res, it.key) for res, it in zip(out, items)]


def _groups(batch: list[tuple[int, WorkItem]]) -> list[list[tuple[int, WorkItem]]]:
    """Consecutive items of the same controller."""
    out: list[list[tuple[int, WorkItem]]] = []
    for pair in batch:
        if out and out[-1][0][1].controller == pair[1].controller:
            out[-1].append(pair)
        else:
            out.append([pair])
    return out


def _flush_c_stdout() -> None:
    """Flush the C library's stdout buffer (a C library's printf sits there until then; a
    worker process ends with os._exit, which does not flush it)."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush
        pass


@contextlib.contextmanager
def _stdout_to_stderr():
    """What controllers print goes to stderr, Python's and C libraries' (a verbose solver
    writes to file descriptor 1): stdout is the leaderboard's (``dockbench run > board.txt``)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_stdout()
    saved = None
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no file descriptor 1 (or 2) at all: Python's prints are still redirected
        pass
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        _flush_c_stdout()
        with contextlib.suppress(Exception):  # e.g. a closed pipe: fd 1 must come back regardless
            sys.stderr.flush()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)


@contextlib.contextmanager
def _collector_spared():
    """While the block runs, the cyclic garbage collector leaves alone what exists at its start.

    A full collection walks every tracked object, ~200 000 once numpy, scipy and numba are
    imported, and costs ~130 ms on the 2-core VM; a 1600-episode LQR run (~0.6 s) triggered
    one, whichever side of the benchmark's two sizes it fell on (``gc.callbacks`` timing,
    ``benchmarks/bench_gc.py``). ``gc.freeze()`` moves those objects to a generation no
    collection visits; they are still freed by reference counting, only cycles among them
    wait for ``gc.unfreeze()`` at the end. Objects made during the block are collected as
    usual. Does nothing if the caller froze objects itself: that freeze is its to manage.
    """
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _spare_from_collector() -> None:
    """In a worker process, between tasks: collect the cycles the task left, then freeze what
    survives (modules, controllers, the scenario cache) so later collections skip it (see
    :func:`_collector_spared`; the worker owns its process and never unfreezes)."""
    gc.collect()
    gc.freeze()


def ignore_sigint() -> None:
    """Make this process deaf to SIGINT (Ctrl-C is the driver's, which then ends its workers):
    ignored, and blocked too -- a C library may install a handler of its own for a while
    (OSQP does, around every solve, and stops the solve on SIGINT), and a blocked signal
    reaches no handler. Threads started afterwards inherit the block."""
    import signal

    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_main(conn, suite: Suite, specs: list[ControllerSpec], facts: bool = False) -> None:
    """Worker process: receive batches, send ("start", [i...]) / ("results", [(i, record), ...]) / ("idle",).

    Deaf to SIGINT (:func:`ignore_sigint`). Ends quietly when the driver has gone (its pipe
    closed or broken: the driver was interrupted or killed), and ends at once when told to
    (``None``) or on any of those: a non-daemon thread a controller left running does not
    keep the process alive."""
    ignore_sigint()
    code = 0
    try:
        with _stdout_to_stderr():
            _serve(conn, suite, specs, facts)
    except (BrokenPipeError, ConnectionResetError, EOFError):  # the driver is gone: nothing to tell it
        pass
    except KeyboardInterrupt:  # raised by a controller or solver itself: the driver sees a crash and retries
        code = 1
    except BaseException:  # noqa: BLE001 - a bug: say where, then end as the driver expects
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)


def _serve(conn, suite: Suite, specs: list[ControllerSpec], facts: bool) -> None:
    """The worker's loop (see :func:`_worker_main`)."""
    # one thread per worker: the workers already use every core, and torch/OpenMP threads
    # on top of them oversubscribe it (several times slower on a loaded 2-core machine)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from dockbench import pin_blas_threads

    pin_blas_threads()
    runner = _Runner(suite, specs, facts=facts)
    _spare_from_collector()  # the imports and the kernels
    while True:
        try:
            batch = conn.recv()
        except EOFError:
            return
        if batch is None:
            return
        for group in _groups(batch):
            ids = [i for i, _ in group]
            conn.send(("start", ids))  # building the controller and scenarios is under a deadline too
            results = runner.try_batch([item for _, item in group],
                                       on_start=lambda g, ids=ids: conn.send(("start", [ids[j] for j in g])))
            if results is not None:  # a batch's rows are ready together: one message (~5 us a row less)
                conn.send(("results", list(zip(ids, results))))
                continue
            for i, item in group:  # one at a time: the driver's deadline is one episode's
                conn.send(("start", [i]))
                conn.send(("results", [(i, runner.run(item))]))
        _flush_c_stdout()  # a controller's C-level output, now rather than at the worker's end
        conn.send(("idle",))
        _spare_from_collector()  # while the driver sends the next task


def _context():
    """Workers fork from a fork server that has loaded the harness and the compiled kernels
    (:mod:`dockbench.workerinit`), so a worker does not import numba and load the kernels
    itself, which costs each new process more than a short task's episodes. Where there is
    no fork server, workers are spawned."""
    methods = mp.get_all_start_methods()
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["dockbench.workerinit"])
        return ctx
    return mp.get_context("spawn")


@dataclass
class _Worker:
    proc: Any
    conn: Any
    batch: deque | None = None
    current: set[int] | None = None
    started: float = 0.0


class _Pool:
    """A fixed number of worker processes, each with its own pipe; replaced when they die."""

    def __init__(self, n: int, suite: Suite, specs: list[ControllerSpec], facts: bool = False):
        self.ctx = _context()
        self.suite, self.specs, self.facts = suite, specs, facts
        self.workers = [self._spawn() for _ in range(n)]

    def _spawn(self) -> _Worker:
        parent, child = self.ctx.Pipe(duplex=True)
        proc = self.ctx.Process(target=_worker_main, args=(child, self.suite, self.specs, self.facts), daemon=True)
        proc.start()
        child.close()
        return _Worker(proc, parent)

    def replace(self, w: _Worker) -> _Worker:
        if w.proc.is_alive():
            w.proc.kill()
        w.proc.join(timeout=5)
        w.conn.close()
        new = self._spawn()
        self.workers[self.workers.index(w)] = new
        return new

    def kill(self) -> None:
        """End every worker now (SIGKILL: no cleanup of theirs to wait for, no traceback)."""
        for w in self.workers:
            if w.proc.is_alive():
                w.proc.kill()
        for w in self.workers:
            w.proc.join(timeout=5)
            w.conn.close()

    def close(self) -> None:
        for w in self.workers:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + 5
        for w in self.workers:
            w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()


MAX_BATCH = 512
"""Episodes per batched task at most: numpy's per-call cost is shared by more rows (an LQR
batch: 4.4 us per episode-step at 256 rows, 4.0 at 512, 4.1 at 1024 --
``benchmarks/bench_batch_controllers.py --episodes N --controllers lqr``), against more work
redone when a batch faults."""


def make_tasks(items: list[WorkItem], *, workers: int, batchable: set[int] | frozenset[int] = frozenset(),
               batch_size: int | None = None) -> list[list[tuple[int, WorkItem]]]:
    """Cut the items into tasks of one controller each: (index, item) lists.

    A controller with ``act_batch`` (its index in ``batchable``) gets big tasks -- its
    per-step cost is shared by every episode of a batch -- up to ``MAX_BATCH`` and at most
    an even share per worker; the others get small tasks (<= 16), which balance the load.
    """
    tasks: list[list[tuple[int, WorkItem]]] = []
    for group in _groups(list(enumerate(items))):
        n = len(group)
        if batch_size is not None:
            size = batch_size
        elif group[0][1].controller in batchable:
            size = min(MAX_BATCH, -(-n // max(workers, 1)))
        else:
            size = max(1, min(16, n // (max(workers, 1) * 4) or 1))
        tasks += [group[i:i + size] for i in range(0, n, size)]
    return tasks


def run_items(suite: Suite, specs: list[ControllerSpec], items: list[WorkItem], sink: ResultSink,
              *, workers: int = 1, batch_size: int | None = None,
              batchable: set[int] | frozenset[int] = frozenset(), scenario_facts: bool = False) -> None:
    """Run ``items`` and pass every :class:`EpisodeResult` to ``sink`` (in the calling process).

    ``scenario_facts``: the first result of each scenario from a process carries the store's
    facts of that scenario (``EpisodeResult.scenario_facts``), made where it was built.

    ``workers = 0`` runs in this process, for trusted code and debugging: a controller's
    exception, ``sys.exit()`` or NaN still fails only its episode and the in-episode alarm
    still guards hangs, but a controller that ends the process (``os._exit``, a crash) or
    hangs it in C code ends or stalls the run with it, and the process's exit status is then
    the controller's. Run code you do not trust with ``workers >= 1``: there a dead or hung
    worker is replaced and its episode recorded (``worker_crash``, ``wall_timeout``), and
    the driver runs no controller code. Otherwise ``workers`` processes share the items in tasks
    (:func:`make_tasks`; ``batchable`` names the controllers with ``act_batch``). The
    objects that exist when it is called are spared the cyclic collector while it runs
    (:func:`_collector_spared`), in the workers those of their imports and earlier tasks.

    Args:
        suite: The suite the scenarios are built from (in each process that runs them).
        specs: The controllers; ``WorkItem.controller`` indexes this list.
        items: The episodes to run (:func:`plan_work`).
        sink: Called with each finished result, in the calling process, in completion order.
        workers: Number of worker processes; 0 runs in this process.
        batch_size: Episodes per task, overriding the automatic size of ``make_tasks``.
        batchable: Indices of the controllers that have ``act_batch``.
        scenario_facts: Attach the scenario's facts to the first result of each scenario a
            process builds.

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM; the workers are killed and unfinished episodes
            are not passed to ``sink``.
    """
    tasks = make_tasks(items, workers=workers, batchable=batchable, batch_size=batch_size)
    with _collector_spared():
        _run_tasks(suite, specs, items, tasks, sink, workers, scenario_facts)


def _run_tasks(suite: Suite, specs: list[ControllerSpec], items: list[WorkItem],
               tasks: list[list[tuple[int, WorkItem]]], sink: ResultSink, workers: int,
               scenario_facts: bool) -> None:
    """:func:`run_items`' work: in this process (``workers <= 0``) or in a pool."""
    if workers <= 0:
        with _stdout_to_stderr():  # as in the workers
            runner = _Runner(suite, specs, facts=scenario_facts)
            for task in tasks:
                chunk = [item for _, item in task]
                results = runner.try_batch(chunk)
                for res in results if results is not None else map(runner.run, chunk):
                    sink(res)
        return
    if not items:
        return
    queue: deque[deque[tuple[int, WorkItem]]] = deque(deque(t) for t in tasks)
    retries: dict[int, int] = {}
    hard_limit = episode_deadline(suite)
    pool = _Pool(min(workers, len(queue)), suite, specs, facts=scenario_facts)
    remaining = len(items)
    finished = False
    try:
        while remaining:
            for w in list(pool.workers):
                if w.batch is None and queue:
                    w.batch = queue.popleft()
                    try:
                        w.conn.send(list(w.batch))
                    except OSError:  # it died while idle (BrokenPipeError): the task waits for its successor
                        queue.appendleft(w.batch)
                        w.batch = None
                        pool.replace(w)
            ready = wait([w.conn for w in pool.workers], timeout=0.25)
            for w in list(pool.workers):
                if w.conn in ready:
                    remaining -= _drain(w, items, sink)
            now = time.monotonic()
            for w in list(pool.workers):
                if w.batch is None:
                    continue
                crashed = not w.proc.is_alive()
                overdue = bool(w.current) and now - w.started > hard_limit * len(w.current)
                if crashed or overdue:
                    remaining -= _recover(pool, w, items, queue, retries, sink, overdue, hard_limit)
        finished = True
    finally:
        if finished:
            pool.close()
        else:  # interrupted (Ctrl-C, SIGTERM) or failed: what the workers do now is lost anyway
            pool.kill()


def _drain(w: _Worker, items: list[WorkItem], sink: ResultSink) -> int:
    """Read every message a worker has sent; return how many episodes finished."""
    finished = 0
    while True:
        try:
            if not w.conn.poll():
                return finished
            msg = w.conn.recv()
        except (EOFError, OSError, ValueError, TypeError):
            return finished  # a dead or corrupt channel: liveness check recovers it
        kind = msg[0]
        if kind == "start":
            w.current, w.started = set(msg[1]), time.monotonic()
        elif kind == "results":
            for i, res in msg[1]:
                if w.batch and w.batch[0][0] == i:
                    w.batch.popleft()
                if w.current:
                    w.current.discard(i)
                sink(res)
                finished += 1
        elif kind == "idle":
            w.batch, w.current = None, None


def episode_deadline(suite: Suite) -> float:
    """How long the driver lets one episode run before it kills the worker: the suite's
    per-episode wall-time limit (which the in-episode alarm enforces) with slack, for an
    episode that does not let the alarm stop it."""
    return suite.success.wall_time_limit_s * 1.5 + 5.0


def _recover(pool: _Pool, w: _Worker, items: list[WorkItem], queue: deque, retries: dict[int, int],
             sink: ResultSink, overdue: bool, hard_limit: float) -> int:
    """Replace a dead or hung worker; retry or fail its in-flight work; requeue the rest.

    A single in-flight episode is retried once after a crash (then ``worker_crash``) and
    fails ``wall_timeout`` when overdue. Episodes that were in flight together in a batch are
    requeued to run one by one, so the next attempt isolates the culprit.
    """
    finished = _drain(w, items, sink)  # results it sent before dying still count
    batch = w.batch or deque()
    inflight = [p for p in batch if w.current and p[0] in w.current]
    rest = deque(p for p in batch if not (w.current and p[0] in w.current))
    if len(inflight) > 1:
        singles = deque((i, dataclasses.replace(item, batch=False)) for i, item in inflight)
        for pair in reversed(singles):
            queue.appendleft(deque([pair]))
    elif inflight:
        i, item = inflight[0]
        spec = pool.specs[item.controller]
        if overdue:
            sink(_failure(spec, item.key, "wall_timeout",
                          f"worker killed after {hard_limit:g} s without finishing the episode"))
            finished += 1
        elif retries.get(i, 0) < 1:
            retries[i] = retries.get(i, 0) + 1
            rest.appendleft((i, item))
        else:
            sink(_failure(spec, item.key, "worker_crash", WORKER_CRASH_ERROR))
            finished += 1
    if rest:
        queue.appendleft(rest)
    pool.replace(w)
    return finished


def run_keys_in_process(suite: Suite, spec: ControllerSpec, keys: Iterable[ScenarioKey]) -> list[EpisodeResult]:
    """Convenience for tests and notebooks: one controller over keys, in this process."""
    out: list[EpisodeResult] = []
    run_items(suite, [spec], [WorkItem(0, k) for k in keys], out.append, workers=0)
    return out
