"""Compiled inner loops (numba): the deck on a time grid and the touchdown search.

Owns: the two loops every episode runs that numpy cannot make cheap -- the sum of ~200
deck components at every control step, and locating a touchdown inside a step (a sub-grid
of the step, then Brent's method on the exact in-step state). In numpy they were ~220 of an
offshore episode's ~520 us (``benchmarks/episode_costs.py``), spent on temporaries and
call overhead rather than arithmetic. Does not own: what is summed (``dockbench.waves``) or
the plant matrices (``dockbench.dynamics``), which call these.

Both the one-episode and the batched core call the same kernels, and a record's result
never depends on the other records of a call, so the two paths stay bit-identical by
construction. The kernels are plain IEEE arithmetic in a fixed order (numba's default: no
fast-math, no contraction into FMA) plus libm's ``cos``/``sin``, so the same machine and
library versions give the same bits in any process. Compiled on first use (~3 s) and
cached next to this file (``cache=True``), so a later process loads them (~0.25 s, plus
~0.3 s to import numba); numba's compiler and runtime add ~125 MB to a process's RSS.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["deck_grid", "locate_touchdown", "warm"]


def _jit(**options):
    """``numba.njit(cache=True, ...)``, or uncached where numba finds no writable cache
    directory (a read-only install without NUMBA_CACHE_DIR): compiled per process then."""
    def decorate(fn):
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return numba.njit(**options)(fn)
    return decorate


@_jit()
def deck_grid(w, ph, amp, t0, dt, n, q, velocity, out):  # pragma: no cover - compiled
    """Heave, its rate (if ``velocity``) and acceleration of each record at t0 + j dt.

    ``w``, ``ph``, ``amp``: (m, K) angular frequencies, phases and amplitudes; ``out``
    (m, 3, n) receives sum_k a_k cos(th), -a_k w_k sin(th), -a_k w_k^2 cos(th) with
    th = w_k t + ph_k (row 1 untouched without ``velocity``). Each component's phasor at
    j = p q + i is the exact start phasor times the outer rotation r^(p q) (p - 1 products)
    times the inner power r^i (i products), r = exp(i w dt), so it carries ~(n/q + q)
    roundings; but the rounding of r itself (~1e-16 in phase) repeats at every step, so the
    error grows like n x 1e-16 relative (~4e-15 m at n = 64, ~3e-14 at 700 on the offshore
    deck; a direct sum of cosines ~1e-15). Components are added in order.
    """
    m, k = w.shape
    inner_r = np.empty(q)
    inner_i = np.empty(q)
    for r in range(m):
        for c in range(3):
            if c == 1 and not velocity:
                continue
            for j in range(n):
                out[r, c, j] = 0.0
        for kk in range(k):
            wk = w[r, kk]
            a = amp[r, kk]
            aw = a * wk
            aw2 = aw * wk
            rr = math.cos(wk * dt)
            ri = math.sin(wk * dt)
            cr, ci = 1.0, 0.0
            for i in range(q):
                inner_r[i] = cr
                inner_i[i] = ci
                cr, ci = cr * rr - ci * ri, cr * ri + ci * rr
            qr, qi = cr, ci  # r^q
            arg = wk * t0 + ph[r, kk]
            orr, ori = math.cos(arg), math.sin(arg)
            base = 0
            while base < n:
                top = min(q, n - base)
                for i in range(top):
                    re = orr * inner_r[i] - ori * inner_i[i]
                    out[r, 0, base + i] += a * re
                    out[r, 2, base + i] -= aw2 * re
                    if velocity:
                        out[r, 1, base + i] -= aw * (orr * inner_i[i] + ori * inner_r[i])
                orr, ori = orr * qr - ori * qi, orr * qi + ori * qr
                base += q
    return out


@_jit(inline="always")
def _deck_at(t, w, ph, amp):  # pragma: no cover - compiled
    z = 0.0
    for kk in range(w.size):
        z += amp[kk] * math.cos(w[kk] * t + ph[kk])
    return z


DECK_TAYLOR_TOL = 1e-17
"""Relative truncation bound of the deck's Taylor polynomial in a step (x sum |a_k|)."""
DECK_TAYLOR_MAX_PHASE = 4.0
"""Above this w_max x dt (rad) the search sums the components directly: the polynomial's
largest term, (w_max dt)^4 / 4! ~ 11 x sum |a_k| at 4 rad, would start to cost digits."""


@_jit(inline="always")
def _deck_taylor(t0, span, w, ph, amp):  # pragma: no cover - compiled
    """Coefficients d_i of the deck's heave z_w(t0 + s) = sum_i d_i s^i for 0 <= s <= span.

    d_i = sum_k a_k w_k^i / i! cos^(i)(w_k t0 + ph_k) (cos, -sin, -cos, sin, ...) with as
    many terms M as make the remainder, at most sum_k |a_k| (w_max s)^M / M!, below
    DECK_TAYLOR_TOL x sum_k |a_k| (13-15 terms on the offshore decks at dt = 50 ms, ~30 at
    w_max dt = 2.5). One cos and one sin per component, instead of a cos per component at
    each of the search's ~15 instants. Empty above DECK_TAYLOR_MAX_PHASE: then the search
    sums the components directly.
    """
    wmax = 0.0
    for kk in range(w.size):
        wmax = max(wmax, abs(w[kk]))
    r = wmax * span
    if not r <= DECK_TAYLOR_MAX_PHASE:
        return np.empty(0)
    m, bound = 1, r
    while bound > DECK_TAYLOR_TOL:
        m += 1
        bound *= r / m
    nk = w.size
    c, sn, pw = np.empty(nk), np.empty(nk), np.empty(nk)
    for kk in range(nk):
        th = w[kk] * t0 + ph[kk]
        c[kk], sn[kk], pw[kk] = math.cos(th), math.sin(th), amp[kk]
    d = np.empty(m)
    fact = 1.0
    for i in range(m):  # pw = a_k w_k^i; four partial sums in a fixed order, then / i!
        trig = c if i % 2 == 0 else sn
        acc0 = acc1 = acc2 = acc3 = 0.0
        top = nk - nk % 4
        for kk in range(0, top, 4):
            acc0 += pw[kk] * trig[kk]
            acc1 += pw[kk + 1] * trig[kk + 1]
            acc2 += pw[kk + 2] * trig[kk + 2]
            acc3 += pw[kk + 3] * trig[kk + 3]
        for kk in range(top, nk):
            acc0 += pw[kk] * trig[kk]
        total = (acc0 + acc1) + (acc2 + acc3)
        if i > 0:
            fact *= i
        d[i] = (total if i % 4 == 0 or i % 4 == 3 else -total) / fact
        for kk in range(nk):
            pw[kk] *= w[kk]
    return d


@_jit(inline="always")
def _horner(c, s):  # pragma: no cover - compiled
    z = 0.0
    for i in range(c.size - 1, -1, -1):  # highest power first
        z = z * s + c[i]
    return z


@_jit(inline="always")
def _deck_in_step(tau, dc, t0, w, ph, amp):  # pragma: no cover - compiled
    """The deck's heave tau into the step: its Taylor polynomial ``dc``, or the direct sum."""
    if dc.size:
        return _horner(dc, tau)
    return _deck_at(t0 + tau, w, ph, amp)


@_jit(inline="always")
def _rel_height(tau, lo, zc, dc, t0, w, ph, amp):  # pragma: no cover - compiled
    return _horner(zc, tau - lo) - _deck_in_step(tau, dc, t0, w, ph, amp)


@_jit(inline="always")
def _brent(lo, hi, zc, dc, t0, w, ph, amp, xtol, rtol, maxiter):  # pragma: no cover - compiled
    """scipy's ``brentq`` (scipy/optimize/Zeros/brentq.c), on :func:`_rel_height`."""
    xpre, xcur = lo, hi
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    fpre = _rel_height(xpre, lo, zc, dc, t0, w, ph, amp)
    fcur = _rel_height(xcur, lo, zc, dc, t0, w, ph, amp)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    if (fpre < 0.0) == (fcur < 0.0):  # the sub-grid said otherwise: a contact within rounding
        return lo if fpre < 0.0 else hi  # of the step's start (below already) or of hi
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):  # good short step
                spre, scur = scur, stry
            else:  # bisect
                spre, scur = sbis, sbis
        else:  # bisect
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0.0 else -delta
        fcur = _rel_height(xcur, lo, zc, dc, t0, w, ph, amp)
    return xcur


@_jit()
def locate_touchdown(y, sub_z, powers, taylor, sub_taus, h0, t0, w, ph, amp):  # pragma: no cover - compiled
    """First tau in (0, dt] with z(tau) <= z_w(t0 + tau), or NaN: see ``ExactPlant.locate``.

    ``y`` = [x, U, 1]; ``sub_z`` (k, n + 2) gives z at the sub-grid instants ``sub_taus``
    (k,); ``powers`` (k + 1, n + 2, n + 2) are E^j; ``taylor`` (terms, n + 2, n + 2) the
    M^i / i!; ``h0`` the relative height at the step's start; the deck is (w, ph, amp).
    """
    k = sub_taus.size
    nn = y.size
    dc = _deck_taylor(t0, sub_taus[k - 1], w, ph, amp)
    j = -1
    h_prev = h0
    h_j = 0.0
    for jj in range(k):
        z = 0.0
        for c in range(nn):
            z += sub_z[jj, c] * y[c]
        h = z - _deck_in_step(sub_taus[jj], dc, t0, w, ph, amp)
        if h <= 0.0:
            j, h_j = jj, h
            break
        h_prev = h
    if j < 0:
        return math.nan
    lo = 0.0 if j == 0 else sub_taus[j - 1]
    hi = sub_taus[j]
    if h_prev <= 0.0:  # only at j = 0: the step started on the deck
        return lo
    if h_j == 0.0:
        return hi
    ys = np.zeros(nn)  # E^j y: the state at lo
    for a in range(nn):
        for b in range(nn):
            ys[a] += powers[j, a, b] * y[b]
    terms = taylor.shape[0]
    zc = np.zeros(terms)  # z(lo + s) = sum_i zc[i] s^i, zc[i] = (M^i / i! E^j y)[0]
    for i in range(terms):
        for b in range(nn):
            zc[i] += taylor[i, 0, b] * ys[b]
    return _brent(lo, hi, zc, dc, t0, w, ph, amp, 1e-9, 1e-12, 100)


def warm() -> None:
    """Compile (or load from the cache) both kernels for the argument types the cores pass,
    so that no episode's wall-clock budget pays for it (the harness calls this once per
    process before its first episode; ~3 s the first time after an install, ms after)."""
    w, ph, amp = np.ones((1, 2)), np.zeros((1, 2)), np.full((1, 2), 0.1)
    deck_grid(w, ph, amp, 0.0, 0.05, 3, 2, True, np.empty((1, 3, 3)))
    deck = [a[0].copy() for a in (w, ph, amp)]
    for a in deck:  # a DeckMotion's arrays are read-only, which numba types apart
        a.setflags(write=False)
    eye = np.stack([np.eye(4)] * 3)
    locate_touchdown(np.array([1.0, -1.0, 0.0, 1.0]), np.ascontiguousarray(eye[1:, 0, :]), eye, eye,
                     np.array([0.025, 0.05]), 1.0, 0.0, *deck)
