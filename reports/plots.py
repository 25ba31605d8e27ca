"""Figures for reports and the CLI (matplotlib, Agg backend, no display needed).

Owns: turning records and statistics into matplotlib figures and SVG/PNG bytes. Does not own:
any computation of statistics (``dockbench.stats``) or page layout (the report builders).
"""

from __future__ import annotations

import io
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["wave_figure", "save_wave_figure", "figure_svg"]


def wave_figure(rec: Any, window_s: float = 120.0):
    """The paper's wave figure: a window of the deck record (left) and its spectrum (right)."""
    from scipy.signal import welch

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.2), constrained_layout=True)
    n = int(window_s / (rec.t_s[1] - rec.t_s[0]))
    a1.plot(rec.t_s[:n], rec.z_m[:n], lw=0.9, color="#1f5f8b")
    a1.set_xlabel("time [s]")
    a1.set_ylabel("deck heave $z_w$ [m]")
    a1.set_title(f"Record (Hs {rec.hs_m:g} m, Tp {rec.tp_s:g} s, $\\gamma$ {rec.gamma:g})")
    dt = rec.t_s[1] - rec.t_s[0]
    f, p = welch(rec.z_m - rec.z_m.mean(), fs=1 / dt, nperseg=min(len(rec.z_m), int(600 / dt)))
    a2.plot(rec.f_hz, rec.s_m2phz, label="JONSWAP S(f)", color="black", lw=1.2)
    a2.plot(f, p, label="record (Welch)", color="#d95f02", lw=0.9, alpha=0.8)
    a2.set_xlim(0, rec.f_hz[-1])
    a2.set_xlabel("frequency [Hz]")
    a2.set_ylabel("S(f) [m$^2$/Hz]")
    a2.legend(frameon=False)
    return fig


def save_wave_figure(rec: Any, path: str) -> None:
    fig = wave_figure(rec)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_svg(fig) -> str:
    """The figure as an inline SVG string (closes the figure)."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    plt.close(fig)
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]
