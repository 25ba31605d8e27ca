"""The Python API: run a benchmark and read its results from a notebook or a script.

Owns: :func:`run`, :func:`load_run` and :class:`Run`, a thin layer over what the command
line uses (:func:`dockbench.benchmark.run_benchmark`, :func:`dockbench.check.check_run`,
:func:`dockbench.reports.build_reports`, :class:`dockbench.store.ResultStore`). Does not own
any of the work; ``dockbench run`` and :func:`run` give the same run directory for the same
input.

    >>> import dockbench
    >>> r = dockbench.run("smoke", controllers=["pid", "lqr"], out="runs/nb")  # doctest: +SKIP
    >>> r.episodes().groupby("controller").impact_velocity_mps.median()      # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dockbench.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    import pandas

    from dockbench.check import CheckResult
    from dockbench.registry import ControllerSpec

__all__ = ["run", "load_run", "Run", "CheckOutcome"]


@dataclass(frozen=True)
class CheckOutcome:
    """What :meth:`Run.check` judged: ``passed`` (also the outcome's truth value), one
    :class:`~dockbench.check.CheckResult` per bound, and the ``check.json`` document."""

    passed: bool
    results: list[CheckResult]
    document: dict[str, Any]

    def __bool__(self) -> bool:
        """``passed``."""
        return self.passed

    def __str__(self) -> str:
        """The results as ``dockbench check --format text`` prints them."""
        from dockbench.check import format_text

        return format_text(self.results)


@dataclass(frozen=True)
class Run:
    """A run directory, opened for reading (:func:`run` makes one, :func:`load_run` opens one).

    Every read validates the file it reads (a run directory is data): a damaged one raises
    :class:`~dockbench.errors.RunDirectoryError` naming the file and field.
    """

    path: Path

    @property
    def manifest(self) -> dict[str, Any]:
        """``manifest.json``: the resolved suite, the controllers and their configuration,
        versions, platform, the command.

        Raises:
            RunDirectoryError: the manifest is missing or damaged.
        """
        from dockbench.rundir import read_manifest

        return read_manifest(self.path)

    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json``: every statistic of the leaderboard and the reports.

        Raises:
            RunDirectoryError: the summary is missing or damaged.
        """
        from dockbench.rundir import read_summary

        return read_summary(self.path)

    def episodes(self, split: str = "eval") -> pandas.DataFrame:
        """The episode table, one row per (controller, sea state, scenario).

        Args:
            split: ``"eval"`` (the benchmark's episodes) or ``"train"``.

        Returns:
            A DataFrame with the columns of :data:`dockbench.store.EPISODE_COLUMNS` (SI units
            in the names: ``impact_velocity_mps``, ``time_to_land_s``, ...).

        Raises:
            ConfigError: ``split`` is neither ``"eval"`` nor ``"train"``.
            RunDirectoryError: ``results.sqlite`` cannot be read or is damaged.
        """
        import pandas as pd

        from dockbench.store import EPISODE_COLUMNS, ResultStore

        if split not in ("eval", "train"):
            raise ConfigError(f"split must be 'eval' or 'train', got {split!r}")
        with ResultStore(self.path / "results.sqlite", readonly=True) as store:
            rows = store.episodes(split=split)
        return pd.DataFrame(rows, columns=list(EPISODE_COLUMNS))

    def report(self, formats: Sequence[str] = ("html", "pdf")) -> list[Path]:
        """Build ``report.html`` and/or ``report.pdf`` in the run directory (as ``dockbench
        report``); return the paths written.

        Args:
            formats: Any of ``"html"`` and ``"pdf"``.

        Returns:
            The paths of the files written.

        Raises:
            RunDirectoryError: the run directory is not readable.
            ConfigError: an unknown format.
        """
        from dockbench.reports import build_reports

        return build_reports(self.path, formats=tuple(formats))

    def check(self, thresholds: str | os.PathLike | None = None, *, baseline: str | os.PathLike | Run | None = None,
              tolerance: str = "10%", use_ci: bool = False) -> CheckOutcome:
        """Judge the run against a threshold file and/or a baseline run (as ``dockbench
        check``; writes ``check.json``).

        Args:
            thresholds: A threshold file (``--thresholds``), or None.
            baseline: A baseline run directory or :class:`Run` (``--baseline``), or None.
            tolerance: How much worse than the baseline a metric may be (``--tolerance``,
                e.g. ``"10%"``).
            use_ci: Judge the pessimistic end of the 95 % CI (``--use-ci``).

        Returns:
            The outcome; true when the check passed.

        Raises:
            ConfigError: neither ``thresholds`` nor ``baseline``, or a bad threshold file.
            RunDirectoryError: this run or the baseline is not a readable run directory.
        """
        from dockbench.check import check_run

        base = baseline.path if isinstance(baseline, Run) else baseline
        results, doc = check_run(self.path, thresholds=None if thresholds is None else str(thresholds),
                                 baseline=None if base is None else str(base), tolerance=tolerance, use_ci=use_ci)
        return CheckOutcome(bool(doc["passed"]), results, doc)


def load_run(path: str | os.PathLike) -> Run:
    """Open an existing run directory (its manifest is read and validated now).

    Args:
        path: The run directory.

    Returns:
        The run, for reading.

    Raises:
        RunDirectoryError: ``path`` is not a readable dockbench run directory.
    """
    from dockbench.rundir import read_manifest

    read_manifest(path)
    return Run(Path(path))


def _controller_items(controllers: Any) -> str | list[str | ControllerSpec] | None:
    """``controllers`` of :func:`run` as ``RunOptions.controllers``: text as on the command
    line; in a list, ids and ``module:attr`` as text, a path as the policy file of the agent
    its metadata names, and any other object as a controller object."""
    from dockbench.registry import object_spec

    if controllers is None or isinstance(controllers, str):
        return controllers
    if not isinstance(controllers, Sequence):
        controllers = [controllers]
    items: list[str | ControllerSpec] = []
    for c in controllers:
        if isinstance(c, str):
            items.append(c)
        elif isinstance(c, os.PathLike):
            from dockbench.agents.policyfile import read_policy

            items.append(f"{read_policy(c).agent}={os.fspath(c)}")
        else:
            items.append(object_spec(c))
    return items


def _call(suite: Any, items: Any, **kwargs: Any) -> str:
    """The call as the manifest records it: ``dockbench.run('smoke', ['pid', <object X>], ...)``."""
    from dockbench.registry import ControllerSpec

    shown = repr(items) if not isinstance(items, list) else "[" + ", ".join(
        f"<{c.target.removeprefix('object:')} object>" if isinstance(c, ControllerSpec) else repr(c)
        for c in items) + "]"
    args = [repr(os.fspath(suite)) if suite is not None else "None", shown]
    args += [f"{k}={os.fspath(v) if isinstance(v, os.PathLike) else v!r}" for k, v in kwargs.items()
             if v not in (None, False) and not (k == "backend" and v == "local")]
    return f"dockbench.run({', '.join(args)})"


def run(suite: str | os.PathLike | None, controllers: Any = None, *, episodes: int | None = None,
        workers: int | None = None, out: str | os.PathLike | None = None, seed: int | None = None,
        resume: bool = False, force: bool = False, progress: bool = False, report: bool = False,
        trust_model: bool = False, backend: str = "local", ray_address: str | None = None,
        trajectories: int | None = None) -> Run:
    """Run (or resume) a benchmark, as ``dockbench run`` does; return the run.

    Args:
        suite: a shipped suite's name (``"offshore"``, ``"smoke"``) or a suite file's path.
        controllers: None (every registered controller), the text of ``--controllers``, or a
            list whose items are registry ids and ``module:attr`` (text), policy files
            (:class:`os.PathLike`, evaluated as the agent their metadata names) and controller
            objects (anything with ``reset`` and ``act``, e.g. a class defined in a notebook
            cell), which run in this process: with objects, ``workers`` defaults to 0.
        episodes: evaluation episodes per sea state (default: the suite's).
        workers: worker processes (default: one per core; 0 with controller objects).
        out: the run directory (default ``runs/<suite>-<timestamp>``).
        seed: the suite seed (default: the suite's).
        resume: continue the run in ``out`` (controller objects and ``module:attr`` must be
            given again; a run directory never names code).
        force: replace the run in ``out``.
        progress: show the progress bar.
        report: also build ``report.html`` and ``report.pdf``.
        trust_model: allow pickled (stable-baselines3) policy files.
        backend: ``"local"`` or ``"ray"``; ``ray_address`` joins a cluster.
        ray_address: a Ray cluster's ``HOST:PORT`` (``backend="ray"`` only; default: a local
            Ray instance).
        trajectories: scenarios per sea state whose trajectories are stored (default 3).

    Returns:
        The :class:`Run`; ``run.summary`` has every statistic.

    Raises:
        DockbenchError: bad input, before anything is written (the same errors, with the
            same messages, as ``dockbench run``'s exit status 2).
    """
    from dockbench.benchmark import RunOptions, run_benchmark
    from dockbench.registry import ControllerSpec

    items = _controller_items(controllers)
    if workers is None and isinstance(items, list) and any(isinstance(c, ControllerSpec) for c in items):
        workers = 0
    opts = RunOptions(suite=None if suite is None else os.fspath(suite), controllers=items, episodes=episodes,
                      workers=workers, out=None if out is None else os.fspath(out), resume=resume, force=force,
                      seed=seed, trust_model=trust_model, backend=backend, ray_address=ray_address,
                      progress=progress, trajectories=trajectories, command=_call(
                          suite, items, episodes=episodes, workers=workers, out=out, seed=seed, resume=resume,
                          force=force, trust_model=trust_model, backend=backend, trajectories=trajectories))

    def after(path: Path, summary: dict[str, Any]) -> None:
        if report:
            Run(path).report()

    path, _ = run_benchmark(opts, after=after)
    return Run(Path(path))
