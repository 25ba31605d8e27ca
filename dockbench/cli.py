"""The ``dockbench`` command line.

Owns: argument parsing, composing the library (suites -> harness -> store -> stats ->
reports/check), exit statuses (0 done, 1 a check failed, 2 bad input, 130 / 143 interrupted
by SIGINT / SIGTERM, the run resumable) and one-line error messages. Does not own: any of the
work itself. Heavy modules are imported inside the subcommand that needs them, so
``dockbench --help`` and ``dockbench suites`` stay fast.
"""

from __future__ import annotations

import argparse
import re
import shlex
import signal
import sys
from collections.abc import Callable, Sequence

from dockbench import __version__
from dockbench.errors import ConfigError, DockbenchError
from dockbench.escape import terminal

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_FAILED_CHECK, EXIT_BAD_INPUT = 0, 1, 2


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt, so both stop a run the same
    orderly way: workers ended, every episode stored so far kept, the way to resume said."""


def _raise_terminated(signum, frame):
    raise _Terminated


def _interrupted(opts, args: argparse.Namespace, exc: KeyboardInterrupt) -> str:
    """The line an interrupted command ends with: for a run, how to continue it (``exc``
    carries the run directory once :func:`~dockbench.benchmark.run_benchmark` claimed one)."""
    if opts is None:
        return "dockbench: interrupted"
    out = getattr(exc, "run_dir", None)
    if out is None:
        return "dockbench: interrupted before the run started; nothing was written"
    if not (out / "manifest.json").is_file():
        return f"dockbench: interrupted before the run started; remove {out} and start it again"
    cmd = ["dockbench", "run", "--out", str(out), "--resume"]
    if opts.controllers is not None:  # a module:attr is named again: a run directory never names code
        cmd += ["--controllers", opts.controllers]
    if opts.trust_model:  # nor does it carry --trust-model
        cmd += ["--trust-model"]
    if args.check is not None:
        cmd += ["--check", args.check]
    return f"dockbench: interrupted; continue with: {shlex.join(cmd)}"


def _cmd_suites(args: argparse.Namespace) -> int:
    from dockbench.suites import load_suite, shipped_suites

    for name in shipped_suites():
        s = load_suite(name)
        d = s.dynamics
        print(f"{name}: {s.suite.description}")
        print(f"  {s.episodes} episodes per condition, seed {s.seed}, dt {d.dt_s:g} s, "
              f"time limit {s.success.time_limit_s:g} s, noise h/z/v "
              f"{s.sensors.height_noise_m:g}/{s.sensors.altitude_noise_m:g}/{s.sensors.velocity_noise_mps:g}, "
              f"lag {d.actuator_tau_s:g} s")
        for c in s.conditions:
            print(f"    {c.name:<10} Hs {c.hs_m:5.2f} m  Tp {c.tp_s:5.2f} s  gamma {c.gamma:g}  {c.description}")
    return EXIT_OK


def _cmd_controllers(args: argparse.Namespace) -> int:
    from dockbench.registry import available_controllers

    for e in available_controllers().values():
        flag = " [privileged]" if e.privileged else ""
        print(terminal(f"{e.id:<12} {e.kind:<8} {e.summary}{flag}"))
    return EXIT_OK


def _cmd_waves(args: argparse.Namespace) -> int:
    from dockbench.errors import ConfigError
    from dockbench.seastate import describe_sea_state

    if args.plot is not None:
        if not args.plot.lower().endswith((".png", ".svg", ".pdf")):
            raise ConfigError(f"--plot must name a .png, .svg or .pdf file, got {args.plot!r}")
        _writable("--plot", args.plot)  # before the record is synthesized, not after
    rec = describe_sea_state(hs_m=args.hs_m, tp_s=args.tp_s, gamma=args.gamma, seed=args.seed,
                             duration_s=args.duration_s)
    if args.plot:
        from dockbench.reports.plots import save_wave_figure

        try:
            save_wave_figure(rec, args.plot)
        except OSError as exc:
            raise ConfigError(f"--plot {args.plot}: cannot write: {exc.strerror or exc}") from None
        print(f"wrote {args.plot}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from dockbench.benchmark import RunOptions, run_benchmark
    from dockbench.progress import print_leaderboard

    opts = args.run_options = RunOptions(
        suite=args.suite, controllers=args.controllers, episodes=args.episodes,
        workers=args.workers, out=args.out, resume=args.resume, force=args.force,
        seed=args.seed, trust_model=args.trust_model, backend=args.backend,
        ray_address=args.ray_address, progress=not args.no_progress,
        trajectories=args.trajectories, argv=sys.argv[1:] if argv_is_cli() else None,
        thresholds=args.check)
    status = EXIT_OK

    def finish(out, summary) -> None:  # the run directory is still locked here
        nonlocal status
        print_leaderboard(summary)
        if args.check is not None:
            from dockbench.check import check_run, format_text

            results, doc = check_run(out, thresholds=args.check)
            print(format_text(results))
            status = EXIT_OK if doc["passed"] else EXIT_FAILED_CHECK
        if not args.no_report:
            _build_reports(out)

    out, _ = run_benchmark(opts, after=finish)
    print(f"run directory: {out}")
    return status


def _build_reports(out) -> None:
    from dockbench.reports import build_reports

    for path in build_reports(out, formats=("html", "pdf")):
        print(f"wrote {path}")


def argv_is_cli() -> bool:
    return bool(sys.argv) and sys.argv[0].endswith(("dockbench", "cli.py"))


def _cmd_export(args: argparse.Namespace) -> int:
    from dockbench.export import export_episodes

    path = export_episodes(args.run_dir, fmt=args.format, out=args.output)
    if args.format == "markdown" and args.output is None:
        print(path.read_text(), end="")  # stdout is the table (``> table.md``); the note goes to stderr
        print(f"wrote {path}", file=sys.stderr)
    else:
        print(f"wrote {path}")
    return EXIT_OK


def _cmd_check(args: argparse.Namespace) -> int:
    from dockbench.check import (
        check_run,
        dumps,
        format_github,
        format_text,
        suggest_thresholds,
        write_junit,
    )

    if args.write_thresholds:
        from dockbench.rundir import atomic_write_text

        unused = [name for name, given in (("--thresholds", args.thresholds), ("--baseline", args.baseline),
                                           ("--junit", args.junit), ("--use-ci", args.use_ci),
                                           ("--format", args.format), ("--tolerance", args.tolerance),
                                           ("--compare-latency", args.compare_latency))
                  if given is not None and given is not False]
        if unused:
            raise ConfigError("--write-thresholds writes a threshold file instead of checking: leave out "
                              f"{', '.join(unused)} (check against the file in a second call)")
        _writable("--write-thresholds", args.write_thresholds)
        atomic_write_text(args.write_thresholds, suggest_thresholds(args.run_dir, margin="5%" if args.margin is None else args.margin))
        print(f"wrote {args.write_thresholds}")
        return EXIT_OK

    if args.margin is not None:
        raise ConfigError("--margin is the slack of --write-thresholds; without it nothing uses it")
    if args.tolerance is not None and args.baseline is None:
        raise ConfigError("--tolerance is the allowed regression against --baseline DIR_B; give a baseline "
                          "or leave it out")
    if args.junit:  # before check.json is rewritten: a bad path must leave the run as it was
        _writable("--junit", args.junit)
    results, doc = check_run(args.run_dir, thresholds=args.thresholds, baseline=args.baseline,
                             tolerance="10%" if args.tolerance is None else args.tolerance, use_ci=args.use_ci,
                             compare_latency=args.compare_latency)
    if args.junit:
        write_junit(results, args.junit)
    if args.format == "json":
        print(dumps(doc))
    elif args.format == "github":
        print(format_github(results))
    else:
        print(format_text(results))
    return EXIT_OK if doc["passed"] else EXIT_FAILED_CHECK


def _add_check_parser(sub) -> None:
    p = sub.add_parser("check", help="gate a run on regression thresholds (exit 1 when a bound fails)",
                       description="Judge a run's summary against a threshold file and/or a baseline "
                                   "run. Exit 0 when every bound holds, 1 when any fails, 2 on bad input.")
    p.add_argument("run_dir", help="run directory")
    p.add_argument("--thresholds", metavar="FILE", help="threshold file (TOML)")
    p.add_argument("--baseline", metavar="DIR_B", help="an earlier run of the same suite")
    p.add_argument("--tolerance", default=None, help="allowed relative regression vs --baseline (default 10%%)")
    p.add_argument("--compare-latency", action="store_true",
                   help="with --baseline: also compare each controller's median decision time (inference_us.p50) "
                        "by --tolerance; timings move with the machine and its load")
    p.add_argument("--use-ci", action="store_true",
                   help="judge the pessimistic end of the 95%% CI for every bound whose interval has it in this run")
    p.add_argument("--junit", metavar="FILE", help="write JUnit XML (one testcase per check)")
    p.add_argument("--format", default=None, choices=["text", "json", "github"], help="output (default text)")
    p.add_argument("--write-thresholds", metavar="FILE",
                   help="instead of checking, write a threshold file this run passes (review, then commit)")
    p.add_argument("--margin", default=None, help="slack of --write-thresholds on landing quality (default 5%%)")
    p.set_defaults(func=_cmd_check)


def _add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run controllers on every scenario of a suite",
                       description="Run every controller on every scenario of a suite; writes a run "
                                   "directory (manifest.json, results.sqlite, summary.json, reports).")
    p.add_argument("--suite", help="shipped suite name (see `dockbench suites`) or a .toml path; "
                                   "optional with --resume")
    p.add_argument("--controllers", metavar="ID,ID,...",
                   help="registry ids, module:attr of your own controller, or ID=PATH of a trained "
                        "policy (default: every registered controller)")
    p.add_argument("--episodes", type=int, help="episodes per condition (default: the suite's)")
    p.add_argument("--workers", type=int,
                   help="worker processes (default: number of cores; 0 = in this process, for trusted code: a "
                        "controller that ends or hangs the process ends the run with it)")
    p.add_argument("--out", help="run directory (default runs/<suite>-<timestamp>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out: no episode lost or repeated")
    p.add_argument("--force", action="store_true", help="replace an existing run in --out")
    p.add_argument("--seed", type=int, help="override the suite's seed")
    p.add_argument("--trust-model", action="store_true",
                   help="allow loading pickled policy files (they can execute code)")
    p.add_argument("--backend", default="local", choices=["local", "ray"], help="where episodes run")
    p.add_argument("--ray-address", help="join this Ray cluster (with --backend ray)")
    p.add_argument("--trajectories", type=int, default=None,
                   help="scenarios per condition whose trajectories are stored (default 3; "
                        "a resumed run keeps its own)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true", help="do not build report.html / report.pdf")
    p.add_argument("--check", metavar="FILE", help="gate the run on this threshold file (exit 1 on failure)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("export", help="export a run's episode table (csv, parquet) or leaderboard (markdown)")
    p.add_argument("run_dir", help="run directory")
    p.add_argument("--format", default="csv", choices=["csv", "parquet", "markdown"])
    p.add_argument("--output", help="output file (default DIR/episodes.csv|.parquet, DIR/leaderboard.md)")
    p.set_defaults(func=_cmd_export)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage block buried the message), exit status 2;
    ``COMMAND --help`` still shows the usage."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # a negative percentage ("--tolerance -5%") is a value, so that its own check can say
        # what the allowed range is; Python < 3.12.7 took it for an unknown option
        self._negative_number_matcher = re.compile(r"^-\d+%?$|^-\d*\.\d+%?$")

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(EXIT_BAD_INPUT, f"dockbench: error: {terminal(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dockbench",
        description="Benchmark landing controllers for a VTOL UAV on a heaving offshore deck.")
    parser.add_argument("--version", action="version", version=f"dockbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("suites", help="list the shipped suites and their sea states")
    p.set_defaults(func=_cmd_suites)

    p = sub.add_parser("controllers", help="list registered controller ids")
    p.set_defaults(func=_cmd_controllers)

    p = sub.add_parser("waves", help="statistics of a JONSWAP sea state and of a synthesized record")
    p.add_argument("--hs-m", type=float, required=True, help="significant wave height H_m0, m")
    p.add_argument("--tp-s", type=float, required=True, help="peak period, s")
    p.add_argument("--gamma", type=float, default=3.3, help="peak enhancement (default 3.3; 1 = PM)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthesized record (default 0)")
    p.add_argument("--duration-s", type=float, default=1800.0, help="record length, s (default 1800)")
    p.add_argument("--plot", metavar="FILE.png", help="write a plot of the record and its spectrum")
    p.set_defaults(func=_cmd_waves)

    _add_run_parser(sub)
    _add_check_parser(sub)
    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


def _writable(flag: str, path: str) -> None:
    """An output file's directory must exist and be writable, and the path not be a directory."""
    import os
    from pathlib import Path

    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory; give a file name")
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ConfigError(f"{flag} {path}: directory {parent} is not writable")


class _StdoutGuard:
    """``sys.stdout`` that stops writing, without an error, once its reader has gone
    (``dockbench ... | head``): the command finishes and keeps its own exit status."""

    def __init__(self, stream):
        self._stream, self._gone = stream, False

    def _lost(self) -> None:
        import os

        self._gone = True
        try:  # later writes of anyone (a C library, the interpreter's exit flush) go nowhere
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._lost()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._lost()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _optional_commands() -> list[Callable[[argparse._SubParsersAction], None]]:
    """Subcommands registered by the layers (each module's ``register(subparsers)``)."""
    import importlib

    out = []
    for module in ("dockbench.agents.cli", "dockbench.reports.cli"):
        try:
            out.append(importlib.import_module(module).register)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
    return out


_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = _optional_commands()


def main(argv: Sequence[str] | None = None) -> int:
    previous = sys.stdout
    if previous is not None and not isinstance(previous, _StdoutGuard):
        sys.stdout = _StdoutGuard(previous)
    try:
        return _main(argv)
    finally:
        if isinstance(sys.stdout, _StdoutGuard) and sys.stdout is not previous:
            sys.stdout.flush()
            sys.stdout = previous


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    if args.command not in ("suites", "controllers"):
        from dockbench import pin_blas_threads

        pin_blas_threads()
    restore = _on_sigterm(_raise_terminated) if args.command == "run" else None
    try:
        return int(args.func(args))
    except DockbenchError as exc:  # one line, whatever file names or values the message quotes
        print(f"dockbench: error: {terminal(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        print(_interrupted(getattr(args, "run_options", None), args, exc), file=sys.stderr)
        return 128 + (signal.SIGTERM if isinstance(exc, _Terminated) else signal.SIGINT)
    finally:
        if restore is not None:
            restore()


def _on_sigterm(handler) -> Callable[[], None] | None:
    """Install ``handler`` for SIGTERM; return what puts the previous one back (None where
    none can be set: not the main thread, no SIGTERM)."""
    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except (ValueError, AttributeError, OSError):
        return None
    return lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
