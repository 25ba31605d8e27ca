"""The Ray backend: the same work items as the local pool, run as Ray tasks.

Owns: starting (or joining) a Ray cluster, shipping (controller specs, batch of scenario
keys) tasks, streaming their records back to the driver -- which alone writes the store --
and Ray-level fault handling. Does not own the episodes (``dockbench.harness._Runner`` runs
them, exactly as locally, so the episode table is identical whatever the backend).

Faults: a task lost with its worker is retried by Ray (``max_retries``); a batch's records
reach the driver only when the whole task finishes, and the store ignores a key it already
holds, so no episode is counted twice. A controller fault stays an episode failure.

Clusters: without ``address`` a local Ray instance with ``workers`` CPUs is started (and shut
down afterwards). With one (``ray start --head`` on one node, ``ray start --address=HEAD:6379``
on the others, then ``--ray-address HEAD:6379``) the run joins it; every node needs the same
dockbench (and any user controller module) installed.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import uuid
from collections import deque
from collections.abc import Callable
from typing import Any

from dockbench.errors import ConfigError
from dockbench.harness import (
    WORKER_CRASH_ERROR,
    WorkItem,
    _collector_spared,
    _failure,
    _groups,
    _Runner,
    episode_deadline,
    make_tasks,
)
from dockbench.registry import ControllerSpec
from dockbench.suites import Suite

__all__ = ["run_items_ray", "probe_address"]
_RUNNERS: dict[int, _Runner] = {}  # per Ray worker process: controllers built once per run


def _run_batch(run_token: int, suite: Suite, specs: list[ControllerSpec], batch: list[WorkItem],
               facts: bool = False):
    runner = _RUNNERS.get(run_token)
    if runner is None:
        from dockbench import pin_blas_threads

        pin_blas_threads()
        _RUNNERS.clear()
        runner = _RUNNERS[run_token] = _Runner(suite, specs, facts=facts)
    out = []
    with _collector_spared():  # as in the local workers; the process is Ray's, so unfrozen after
        for group in _groups(list(enumerate(batch))):
            chunk = [item for _, item in group]
            results = runner.try_batch(chunk)
            out += results if results is not None else [runner.run(item) for item in chunk]
    return out


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install -c constraints.txt -e \".[ray]\"") from None
    return ray


def probe_address(address: str | None, timeout_s: float = 5.0) -> None:
    """Fail now, before a run writes anything, if ``--ray-address HOST:PORT`` does not answer
    (``ray.init`` would retry for minutes). "auto" and ``ray://`` client addresses are left
    to Ray.

    Args:
        address: The ``--ray-address`` value, or None (no cluster to join).
        timeout_s: How long to wait for a TCP connection, s.

    Raises:
        ConfigError: ``address`` is not HOST:PORT, or nothing accepts a connection there.
    """
    if not address or address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"--ray-address must be HOST:PORT (e.g. 127.0.0.1:6379), got {address!r}")
    import socket

    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ConfigError(f"--ray-address {address!r}: nothing answers there ({exc.strerror or exc}); "
                          "start the head with ray start --head, or check the address") from None


TASK_STARTUP_S = 60.0
"""What a Ray task may take before its first episode: a fresh worker process (Ray starts one
for each that a crashing controller kills) imports dockbench, numpy and scipy first, and on a
loaded machine that took more than the episodes' own allowance -- healthy episodes were
cancelled before they began. The in-episode alarm stops a slow episode on time; this clock
is only the backstop for a controller that swallows the alarm."""


class _TaskClock:
    """Which pending Ray tasks have overrun: a task gets ``startup_s`` plus ``limit_s`` per
    episode (twice the local pool's per-episode deadline, as Ray's order is not guaranteed),
    counted from when it is among the oldest ``cpus`` pending tasks -- Ray runs them about in
    submission order, so a task waiting behind others (a crashed batch's episodes, retried one
    by one, wait behind the big batches already submitted) is not charged for the wait."""

    def __init__(self, cpus: int, limit_s: float, startup_s: float = TASK_STARTUP_S):
        self.cpus, self.limit_s, self.startup_s = max(1, int(cpus)), float(limit_s), float(startup_s)
        self._since: dict[Any, float] = {}
        self._overdue: set[Any] = set()

    def tick(self, pending: list[Any], episodes: dict[Any, int], now: float) -> list[Any]:
        """Start the clocks of the oldest ``cpus`` pending tasks; return the tasks that have
        just overrun (to cancel; each is returned once)."""
        for ref in pending[:self.cpus]:
            self._since.setdefault(ref, now)
        late = [ref for ref in pending if ref not in self._overdue and ref in self._since
                and now - self._since[ref] > self.allowed_s(episodes.get(ref, 1))]
        self._overdue.update(late)
        return late

    def allowed_s(self, episodes: int) -> float:
        """How long a task of ``episodes`` episodes may run."""
        return self.startup_s + self.limit_s * episodes

    def finished(self, ref: Any) -> bool:
        """Forget a task that left the pending list; whether it had overrun (was cancelled)."""
        self._since.pop(ref, None)
        if ref in self._overdue:
            self._overdue.discard(ref)
            return True
        return False


def run_items_ray(suite: Suite, specs: list[ControllerSpec], items: list[WorkItem],
                  sink: Callable[[Any], None], *, workers: int = 2, address: str | None = None,
                  batch_size: int | None = None, max_retries: int = 2,
                  batchable: set[int] | frozenset[int] = frozenset(), scenario_facts: bool = False) -> None:
    """Run ``items`` on Ray and pass every record to ``sink`` as its task completes
    (``scenario_facts`` as in :func:`dockbench.harness.run_items`).

    Args:
        suite: The run's suite.
        specs: The run's controllers; a work item names one by position.
        items: The episodes to run.
        sink: Called in the driver with every record (an episode result), in completion
            order.
        workers: CPUs of the local Ray instance started without ``address``.
        address: A Ray cluster to join; None: start a local instance (shut down at the end).
        batch_size: Episodes per task; None: chosen per controller from the cluster's
            CPUs, as for the local pool (:func:`dockbench.harness.make_tasks`).
        max_retries: Ray's retries of a task lost with its worker.
        batchable: Positions in ``specs`` of controllers that may run batched.
        scenario_facts: Attach the store's scenario facts to results, as in
            :func:`dockbench.harness.run_items`.

    Raises:
        ConfigError: Ray is not installed, or the cluster at ``address`` cannot be joined.
    """
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        env = {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p), "OMP_NUM_THREADS": "1"}
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                                  "include_dashboard": False}
        try:
            if address:
                ray.init(address=address, **kwargs)
            else:
                ray.init(num_cpus=max(1, workers), **kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise ConfigError(f"--ray-address {address!r}: cannot join the Ray cluster ({exc})") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=max_retries)(_run_batch)
        token = uuid.uuid4().int  # a run's runners: never another run's on a long-lived cluster
        suite_ref, specs_ref = ray.put(suite), ray.put(specs)
        cpus = int(ray.cluster_resources().get("CPU", workers))
        batches = [[item for _, item in task] for task in
                   make_tasks(items, workers=cpus, batchable=batchable, batch_size=batch_size)]
        window = max(2, 2 * cpus)
        clock = _TaskClock(cpus, 2 * episode_deadline(suite))
        todo: deque[list[WorkItem]] = deque(batches)
        pending: list[Any] = []
        submitted: dict[Any, list[WorkItem]] = {}
        while todo or pending:
            while todo and len(pending) < window:
                batch = todo.popleft()
                ref = remote.remote(token, suite_ref, specs_ref, batch, scenario_facts)
                submitted[ref] = batch
                pending.append(ref)
            for ref in clock.tick(pending, {r: len(b) for r, b in submitted.items()}, time.monotonic()):
                ray.cancel(ref, force=True)
            ready, _ = ray.wait(pending, num_returns=1, timeout=1.0)
            if not ready:
                continue
            ref = ready[0]
            pending.remove(ref)
            overdue = clock.finished(ref)
            try:
                results = ray.get(ref)
            except ray.exceptions.RayError:
                batch = submitted.pop(ref)
                if len(batch) > 1:  # find the episode that kills workers: rerun one by one, next
                    todo.extendleft(reversed([[dataclasses.replace(it, batch=False)] for it in batch]))
                    continue
                item = batch[0]
                spec = specs[item.controller]
                results = [_failure(spec, item.key, "wall_timeout",
                                    f"Ray task cancelled after {clock.allowed_s(1):g} s without finishing the episode")
                           if overdue else _failure(spec, item.key, "worker_crash", WORKER_CRASH_ERROR)]
            else:
                submitted.pop(ref, None)
            for res in results:
                sink(res)
    finally:
        if started:
            ray.shutdown()
