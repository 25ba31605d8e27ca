"""Figures for reports and the CLI (matplotlib, Agg backend, no display needed).

Owns: drawing records and statistics into a matplotlib ``Figure`` or ``SubFigure`` (so one
drawing serves the HTML page, as SVG, and a PDF page, as vector graphics), and the report's
matplotlib style. Does not own: any statistic (``dockbench.stats``, ``reports.analysis``) or
page layout (``content``, ``html``, ``pdf``).

User-supplied strings (controller ids, condition names) become matplotlib text; ``label``
makes them literal (no mathtext, no legend-hiding leading underscore).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["wave_figure", "save_wave_figure", "figure_svg", "draw_wave", "draw_distribution",
           "draw_success_vs_sea_state", "draw_inference", "draw_profiles", "draw_pareto",
           "draw_trajectories", "draw_training", "STYLE", "label", "colors_for"]

STYLE = {
    "font.size": 8.5, "axes.titlesize": 9, "axes.labelsize": 8.5, "legend.fontsize": 7.5,
    "xtick.labelsize": 7.5, "ytick.labelsize": 7.5, "axes.spines.top": False,
    "axes.spines.right": False, "axes.grid": True, "grid.alpha": 0.25, "grid.linewidth": 0.5,
    "svg.fonttype": "none", "svg.hashsalt": "dockbench", "pdf.fonttype": 42,
    "font.family": "DejaVu Sans", "legend.frameon": False,
}
"""rcParams of every report figure: real text in SVG and PDF, deterministic SVG ids."""

_DECK = "#222222"


def label(text: Any) -> str:
    """A user string as literal matplotlib text: ``$`` escaped, no leading ``_`` (legend-hidden)."""
    s = str(text).replace("$", r"\$")
    return "\u2009" + s if s.startswith("_") else s


def colors_for(ids: Sequence[str]) -> dict[str, Any]:
    """A stable colour per controller id (position in the run's controller order)."""
    cmap = plt.get_cmap("tab10" if len(ids) <= 10 else "tab20")
    return {cid: cmap(i % cmap.N) for i, cid in enumerate(ids)}


# -- the wave figure (also `dockbench waves --plot`) -------------------------------------------
def draw_wave(fig, rec: Any, window_s: float = 120.0) -> None:
    """The paper's wave figure: a window of the deck record (left) and its spectrum (right)."""
    from scipy.signal import welch

    a1, a2 = fig.subplots(1, 2)
    dt = rec.t_s[1] - rec.t_s[0]
    n = int(window_s / dt)
    a1.plot(rec.t_s[:n], rec.z_m[:n], lw=0.9, color="#1f5f8b")
    a1.set_xlabel("time [s]")
    a1.set_ylabel("deck heave z_w [m]")
    a1.set_title(f"Record (Hs {rec.hs_m:g} m, Tp {rec.tp_s:g} s, \u03b3 {rec.gamma:g})")
    f, p = welch(rec.z_m - rec.z_m.mean(), fs=1 / dt, nperseg=min(len(rec.z_m), int(600 / dt)))
    a2.plot(rec.f_hz, rec.s_m2phz, label="JONSWAP S(f)", color="black", lw=1.2)
    a2.plot(f, p, label="record (Welch)", color="#d95f02", lw=0.9, alpha=0.8)
    a2.set_xlim(0, rec.f_hz[-1])
    a2.set_xlabel("frequency [Hz]")
    a2.set_ylabel("S(f) [m\u00b2/Hz]")
    a2.set_title("Spectrum")
    a2.legend()


def wave_figure(rec: Any, window_s: float = 120.0):
    fig = plt.figure(figsize=(10, 3.2), layout="constrained")
    draw_wave(fig, rec, window_s)
    return fig


def save_wave_figure(rec: Any, path: str) -> None:
    fig = wave_figure(rec)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_svg(fig) -> str:
    """The figure as an inline SVG string (closes the figure); no date, so rebuilds are identical."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    plt.close(fig)
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]


# -- run figures -------------------------------------------------------------------------------
def draw_distribution(fig, *, order: Sequence[str], values: dict[str, dict[str, list[float]]],
                      totals: dict[str, int], conditions: Sequence[str], xlabel: str,
                      limit: float | None = None, limit_label: str = "", seed: int = 0) -> None:
    """Box plot per controller (rows) with each episode as a point coloured by sea state.

    ``values[cid][condition]`` are the landed episodes' values; the y label says n/total.
    """
    ax = fig.subplots()
    rng = np.random.default_rng(seed)
    cond_colors = dict(zip(conditions, plt.get_cmap("viridis")(np.linspace(0.1, 0.85, max(len(conditions), 1)))))
    rows = list(order)[::-1]
    for y, cid in enumerate(rows):
        allv = [v for c in conditions for v in values.get(cid, {}).get(c, [])]
        if allv:
            ax.boxplot([allv], positions=[y], orientation="horizontal", widths=0.6, showfliers=False,
                       medianprops={"color": "black"}, boxprops={"color": "#555555"},
                       whiskerprops={"color": "#555555"}, capprops={"color": "#555555"})
        for c in conditions:
            v = values.get(cid, {}).get(c, [])
            if v:
                ax.scatter(v, y + rng.uniform(-0.22, 0.22, len(v)), s=5, alpha=0.55,
                           color=cond_colors[c], linewidths=0, zorder=3)
    ax.set_yticks(range(len(rows)), [label(f"{c} ({sum(len(v) for v in values.get(c, {}).values())}"
                                           f"/{totals.get(c, 0)})") for c in rows])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    if limit is not None:
        ax.axvline(limit, color="#b2182b", lw=0.9, ls="--", zorder=4)
        ax.text(limit, len(rows) - 0.35, " " + limit_label, color="#b2182b", fontsize=7, va="top")
    ax.set_xlabel(xlabel)
    ax.grid(axis="y", visible=False)
    handles = [plt.Line2D([], [], ls="", marker="o", ms=4, color=cond_colors[c], label=label(c))
               for c in conditions]
    if handles:
        ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), title="sea state",
                  title_fontsize=7)


def draw_success_vs_sea_state(fig, *, order: Sequence[str], conditions: Sequence[dict[str, Any]],
                              groups: dict[str, dict[str, dict[str, Any]]], colors: dict[str, Any],
                              privileged: set[str]) -> None:
    """Success rate (Wilson 95 % CI) per controller across the sea states (x: Hs)."""
    ax = fig.subplots()
    x = np.arange(len(conditions))
    width = min(0.3 / max(len(order), 1), 0.06)
    for i, cid in enumerate(order):
        xs, ys, lo, hi = [], [], [], []
        for j, c in enumerate(conditions):
            g = groups.get(c["name"], {}).get(cid)
            if g is None:
                continue
            xs.append(x[j] + (i - (len(order) - 1) / 2) * width)
            ys.append(100 * g["success_rate"])
            lo.append(max(0.0, 100 * (g["success_rate"] - g["success_ci95"][0])))  # ends of older
            hi.append(max(0.0, 100 * (g["success_ci95"][1] - g["success_rate"])))  # summaries may cross the point by ~1e-16
        if xs:
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="D" if cid in privileged else "o", ms=3.5,
                        lw=1.0, capsize=2, color=colors[cid], ls=":" if cid in privileged else "-",
                        label=label(cid + (" (bound)" if cid in privileged else "")))
    ax.set_xticks(x, [label(f"{c['name']}\nHs {c.get('hs_m', float('nan')):g} m") for c in conditions])
    ax.set_ylim(-3, 103)
    ax.set_ylabel("success rate [%]")
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))


def draw_inference(fig, *, order: Sequence[str], groups: dict[str, dict[str, Any]],
                   colors: dict[str, Any]) -> None:
    """Per-decision compute time per controller on a log axis: median p50, p99 and max."""
    ax = fig.subplots()
    rows = [c for c in order if (groups.get(c, {}).get("inference_us") or {}).get("p50")][::-1]
    for y, cid in enumerate(rows):
        inf = groups[cid]["inference_us"]
        ax.plot([inf["p50"], inf["max"]], [y, y], color=colors[cid], lw=1, alpha=0.6)
        ax.plot(inf["p50"], y, "o", color=colors[cid], ms=5)
        if inf.get("p99"):
            ax.plot(inf["p99"], y, "|", color=colors[cid], ms=9, mew=1.5)
        ax.plot(inf["max"], y, "x", color=colors[cid], ms=4)
    ax.set_xscale("log")
    ax.set_yticks(range(len(rows)), [label(c) for c in rows])
    ax.set_xlabel("compute time per decision [\u00b5s] (log)")
    ax.grid(axis="y", visible=False)
    handles = [plt.Line2D([], [], ls="", marker=m, color="#444444", label=t, ms=s)
               for m, t, s in (("o", "p50", 5), ("|", "p99", 9), ("x", "max", 4))]
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5))


def draw_profiles(fig, *, taus: np.ndarray, curves: dict[str, list[float]], colors: dict[str, Any],
                  privileged: set[str], limit: float | None = None) -> None:
    """Performance profiles: share of all episodes with |impact velocity| <= tau."""
    ax = fig.subplots()
    for cid, share in curves.items():
        ax.plot(taus, np.asarray(share) * 100, color=colors[cid], lw=1.3,
                ls=":" if cid in privileged else "-",
                label=label(cid + (" (bound)" if cid in privileged else "")))
    if limit is not None:
        ax.axvline(limit, color="#b2182b", lw=0.9, ls="--")
    ax.set_xlim(0, float(taus[-1]))
    ax.set_ylim(0, 101)
    ax.set_xlabel("impact-velocity threshold \u03c4 [m/s]")
    ax.set_ylabel("episodes with |v| \u2264 \u03c4 [%]")
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))


def draw_pareto(fig, *, points: dict[str, dict[str, Any]], front: Sequence[str],
                colors: dict[str, Any]) -> None:
    """Median impact velocity vs median time to land (95 % CI crosses); the front joined."""
    ax = fig.subplots()
    for cid, p in points.items():
        xe = _err(p["time"], p.get("time_ci95"))
        ye = _err(p["impact"], p.get("impact_ci95"))
        ax.errorbar(p["time"], p["impact"], xerr=xe, yerr=ye, color=colors[cid], lw=0.8, capsize=2,
                    marker="D" if p["privileged"] else ("*" if cid in front else "o"),
                    ms=8 if cid in front else 5, ls="",
                    label=label(cid + (" (bound)" if p["privileged"] else "")
                                + (" \u2605 front" if cid in front else "")))
    fr = sorted((points[c]["time"], points[c]["impact"]) for c in front)
    if len(fr) > 1:
        ax.plot(*zip(*fr), color="#777777", lw=0.8, ls="--", zorder=0)
    ax.set_xlabel("median time to land [s]")
    ax.set_ylabel("median impact velocity [m/s]")
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))


def _err(v: float, ci: Sequence[float] | None):
    """Error bar lengths of an interval; None (no bar) when it lacks an end."""
    if not ci or ci[0] is None or ci[1] is None:
        return None
    return [[max(v - ci[0], 0.0)], [max(ci[1] - v, 0.0)]]


def draw_trajectories(fig, *, trajectories: dict[str, dict[str, list[float]]],
                      touchdowns: dict[str, float | None], colors: dict[str, Any]) -> None:
    """Altitude of every controller with the deck (top) and commanded thrust (bottom), one scenario.

    Touchdown (first h <= 0, located inside the step) is marked with a triangle.
    """
    a1, a2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    deck_src = max(trajectories.values(), key=lambda d: len(d.get("t", [])))
    a1.plot(deck_src["t"], _arr(deck_src["deck"]), color=_DECK, lw=2.0, alpha=0.7, label="deck z_w")
    for cid, d in trajectories.items():
        t, z, u = np.asarray(d["t"], float), _arr(d["z"]), _arr(d["u"])
        a1.plot(t, z, color=colors[cid], lw=1.0, label=label(cid))
        a2.step(t, u, where="post", color=colors[cid], lw=0.9)
        td = touchdowns.get(cid)
        if td is not None and len(t):
            a1.plot(t[-1], z[-1], "v", color=colors[cid], ms=6, mec="black", mew=0.5, zorder=5)
            a2.axvline(td, color=colors[cid], lw=0.6, ls=":")
    a1.set_ylabel("altitude z [m]")
    a1.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))
    a2.set_ylabel("thrust U [m/s\u00b2]")
    a2.set_xlabel("time [s]  (\u25bc touchdown)")


def _arr(v: list[float | None]) -> np.ndarray:
    return np.array([math.nan if x is None else x for x in v], dtype=float)


_SERIES_LABELS = {"return_mean": "mean episode return", "success_rate": "success rate",
                  "impact_velocity_median_mps": "median impact velocity [m/s]", "epsilon": "\u03b5 (exploration)"}


def draw_training(fig, *, curves: dict[str, dict[str, Any]], colors: dict[str, Any]) -> None:
    """Training curves of agents, one panel per series name (at most four)."""
    names: list[str] = []
    for c in curves.values():
        names += [k for k in c["series"] if k not in names]
    names = names[:4]
    axes = np.atleast_1d(fig.subplots(1, len(names)))
    for ax, name in zip(axes, names):
        for cid, c in curves.items():
            if name in c["series"]:
                ax.plot(c["x"], _arr(c["series"][name]), color=colors.get(cid, "#333333"), lw=1.0,
                        label=label(cid))
        ax.set_title(label(_SERIES_LABELS.get(name, name)))
        ax.set_xlabel(label(next(iter(curves.values()))["x_name"]))
    axes[-1].legend(loc="best")
