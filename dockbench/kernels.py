"""Compiled inner loops (numba): the deck on a time grid, the touchdown search, and the
row loops of the baselines' batched filters.

Owns: the loops every episode runs that numpy cannot make cheap -- the sum of ~200 deck
components at every control step (:func:`deck_grid`); locating a touchdown inside a step
(:func:`locate_touchdown`: a sub-grid of the step, then Brent's method on the exact in-step
state against the deck's Taylor polynomial about the step's start); the batched core's
step arithmetic row by row (:func:`batch_step`: the ZOH step, the contact guard, the
bounds, ~50 numpy passes over the batch before); and, for batched
controllers, the fixed-order filter arithmetic of ``baselines/batched.py`` row by row
(:func:`ordered_affine`, :func:`ordered_correct`, :func:`fixed_gain_filter`) and their descent
reference (:func:`descent_exponential`). In numpy they
were spent on temporaries and call overhead rather than arithmetic (the deck and the search
were ~220 of an offshore episode's ~520 us, the LQR observer ~60; ``benchmarks/episode_costs.py``).
Does not own: what is summed (``dockbench.waves``), the plant matrices (``dockbench.dynamics``)
or the filters' designs (``baselines``), which call these.

Both the one-episode and the batched core call the same kernels, and a record's (a row's)
result never depends on the other records of a call, so the two paths stay bit-identical
by construction. The kernels are plain IEEE arithmetic in a fixed order (numba's default:
no fast-math, no contraction into FMA) plus libm's ``cos``/``sin``, so the same machine and
library versions give the same bits in any process; the filter kernels perform exactly the
numpy forms' operations in their order, so they equal them to the bit (tests). Compiled on
first use (~10 s for all seven) and cached next to this file (``cache=True``), so a later
process loads them (~0.4 s, plus ~0.3 s to import numba); numba's compiler and runtime add
~125 MB to a process's RSS.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["deck_grid", "locate_touchdown", "ordered_affine", "ordered_correct", "fixed_gain_filter", "batch_step",
           "descent_exponential", "warm"]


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
def deck_rotation(w, dt, rot_r, rot_i):  # pragma: no cover - compiled
    """cos and sin of w_k dt for every component of every record (``deck_grid``'s rotations
    r = exp(i w dt), which depend on the record and dt only: computed once per record)."""
    m, k = w.shape
    for r in range(m):
        for kk in range(k):
            rot_r[r, kk] = math.cos(w[r, kk] * dt)
            rot_i[r, kk] = math.sin(w[r, kk] * dt)


@_jit()
def deck_grid(w, ph, amp, rot_r, rot_i, rows, t0, n, q, velocity, out):  # pragma: no cover - compiled
    """Heave, its rate (if ``velocity``) and acceleration of records ``rows`` at t0 + j dt.

    ``w``, ``ph``, ``amp``: (m, K) angular frequencies, phases and amplitudes; ``rot_r``,
    ``rot_i`` their :func:`deck_rotation` at dt; ``out`` (rows.size, 3, n) receives, for
    record ``rows[o]`` in row o, sum_k a_k cos(th), -a_k w_k sin(th), -a_k w_k^2 cos(th) with
    th = w_k t + ph_k (row 1 untouched without ``velocity``). Each component's phasor at
    j = p q + i is the exact start phasor times the outer rotation r^(p q) (p - 1 products)
    times the inner power r^i (i products), r = exp(i w dt), so it carries ~(n/q + q)
    roundings; but the rounding of r itself (~1e-16 in phase) repeats at every step, so the
    error grows like n x 1e-16 relative (~4e-15 m at n = 64, ~3e-14 at 700 on the offshore
    deck; a direct sum of cosines ~1e-15). Components are added in order. The records are
    read where they lie (no gathered copies), and a record's numbers do not depend on the
    others of the call.
    """
    k = w.shape[1]
    inner_r = np.empty(q)
    inner_i = np.empty(q)
    re = np.empty(n)  # one component's cos(th) at every j (and sin(th) in im)
    im = np.empty(n)
    acc0, acc1, acc2 = np.empty(n), np.empty(n), np.empty(n)  # a record's sums, components in order
    for o in range(rows.size):
        r = rows[o]
        for j in range(n):
            acc0[j] = 0.0
            acc1[j] = 0.0
            acc2[j] = 0.0
        for kk in range(k):
            wk = w[r, kk]
            a = amp[r, kk]
            aw = a * wk
            aw2 = aw * wk
            rr = rot_r[r, kk]
            ri = rot_i[r, kk]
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
                    re[base + i] = orr * inner_r[i] - ori * inner_i[i]
                if velocity:
                    for i in range(top):
                        im[base + i] = orr * inner_i[i] + ori * inner_r[i]
                orr, ori = orr * qr - ori * qi, orr * qi + ori * qr
                base += q
            # the sums in separate loops over j, which the compiler vectorizes (each j's
            # additions stay in component order)
            for j in range(n):
                acc0[j] += a * re[j]
                acc2[j] -= aw2 * re[j]
            if velocity:
                for j in range(n):
                    acc1[j] -= aw * im[j]
        for j in range(n):
            out[o, 0, j] = acc0[j]
            out[o, 2, j] = acc2[j]
        if velocity:
            for j in range(n):
                out[o, 1, j] = acc1[j]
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


@_jit(inline="always")
def _ordered_row(cols, coef, x, i, p):  # pragma: no cover - compiled
    """(A x)_i of ``baselines.batched.OrderedMatrix``: the products of row i's padded
    columns, then the fixed pairwise tree of ``rowwise.tree_sum`` (width a power of two):
    level by level, element j gets element j + width/2 added. Written out for the widths
    the baselines have (1, 2, 4, 8; a loop of levels is ~10x slower), else that loop."""
    width = cols.shape[1]
    if width == 4:
        return ((x[cols[i, 0]] * coef[i, 0]) + (x[cols[i, 2]] * coef[i, 2])) + (
            (x[cols[i, 1]] * coef[i, 1]) + (x[cols[i, 3]] * coef[i, 3]))
    if width == 2:
        return (x[cols[i, 0]] * coef[i, 0]) + (x[cols[i, 1]] * coef[i, 1])
    if width == 1:
        return x[cols[i, 0]] * coef[i, 0]
    if width == 8:
        q0 = (x[cols[i, 0]] * coef[i, 0]) + (x[cols[i, 4]] * coef[i, 4])
        q1 = (x[cols[i, 1]] * coef[i, 1]) + (x[cols[i, 5]] * coef[i, 5])
        q2 = (x[cols[i, 2]] * coef[i, 2]) + (x[cols[i, 6]] * coef[i, 6])
        q3 = (x[cols[i, 3]] * coef[i, 3]) + (x[cols[i, 7]] * coef[i, 7])
        return (q0 + q2) + (q1 + q3)
    for j in range(width):
        p[j] = x[cols[i, j]] * coef[i, j]
    while width > 1:
        width //= 2
        for j in range(width):
            p[j] = p[j] + p[j + width]
    return p[0]


@_jit(inline="always")
def _affine_row(f_cols, f_coef, b, us, xr, yr, p):  # pragma: no cover - compiled
    """xr <- (F xr + b0 us) + b1 (yr scratch): ``f(x) + b[:, 0] * u[:, None] + b[:, 1]``."""
    n = xr.size
    for i in range(n):
        yr[i] = (_ordered_row(f_cols, f_coef, xr, i, p) + b[i, 0] * us) + b[i, 1]
    for i in range(n):
        xr[i] = yr[i]


@_jit(inline="always")
def _correct_row(h_cols, h_coef, k, y, r, xr, res, p):  # pragma: no cover - compiled
    """xr <- xr + K (y[r] - H xr): ``x + dense_apply(k, y - h(x))`` (K's terms left to right)."""
    m = h_cols.shape[0]
    for j in range(m):
        res[j] = y[r, j] - _ordered_row(h_cols, h_coef, xr, j, p)
    for i in range(xr.size):
        acc = k[i, 0] * res[0]
        for j in range(1, m):
            acc = acc + k[i, j] * res[j]
        xr[i] = xr[i] + acc


@_jit()
def ordered_affine(x, cols, coef, b, u, out):  # pragma: no cover - compiled
    """Each row x[r] carried through the steps of u[r] (rows, S): x <- (F x + b0 u) + b1,
    with F x as ``OrderedMatrix(F)(x)`` computes it (``cols``/``coef``) and b = [b0, b1]
    (n, 2); the result in ``out`` (rows, n). Per row the operations of the numpy form
    ``f(x) + b[:, 0] * u[:, None] + b[:, 1]``, in its order, so the bits are the same."""
    rows, n = x.shape
    xr, yr, p = np.empty(n), np.empty(n), np.empty(cols.shape[1])
    for r in range(rows):
        xr[:] = x[r]
        for s in range(u.shape[1]):
            _affine_row(cols, coef, b, u[r, s], xr, yr, p)
        out[r] = xr
    return out


@_jit()
def ordered_correct(x, y, cols, coef, k, out):  # pragma: no cover - compiled
    """out[r] = x[r] + K (y[r] - H x[r]) for every row: H x as ``OrderedMatrix(H)(x)``
    (``cols``/``coef``), K (n, m) applied as ``batched.dense_apply`` (terms left to right)."""
    rows, n = x.shape
    xr, res, p = np.empty(n), np.empty(cols.shape[0]), np.empty(cols.shape[1])
    for r in range(rows):
        xr[:] = x[r]
        _correct_row(cols, coef, k, y, r, xr, res, p)
        out[r] = xr
    return out


@_jit()
def fixed_gain_filter(x_all, index, y, uh, n_pred, f_cols, f_coef, b, h_cols, h_coef, k, now):  # pragma: no cover
    """One decision of a fixed-gain filter with a latency bridge, for the episodes ``index``.

    Per row r (episode e = index[r], its state x_all[e], updated in place): predict through
    the commands uh[0:n_pred, e], correct with y[r], then carry a copy through the commands
    uh[n_pred:, e] into now[r] -- ``ordered_affine``, ``ordered_correct``, ``ordered_affine``
    row by row, in one call per decision instead of five numpy passes over the batch."""
    n = x_all.shape[1]
    xr, yr, res = np.empty(n), np.empty(n), np.empty(h_cols.shape[0])
    p = np.empty(max(f_cols.shape[1], h_cols.shape[1]))
    for r in range(index.size):
        e = index[r]
        xr[:] = x_all[e]
        for s in range(n_pred):
            _affine_row(f_cols, f_coef, b, uh[s, e], xr, yr, p)
        _correct_row(h_cols, h_coef, k, y, r, xr, res, p)
        x_all[e] = xr
        for s in range(n_pred, uh.shape[0]):
            _affine_row(f_cols, f_coef, b, uh[s, e], xr, yr, p)
        now[r] = xr
    return now


@_jit()
def descent_exponential(h0, s_star, index, big_s, off, decay, k_v, k_a1, k_a2, below_h, below_v, below_a,
                        h, v, a):  # pragma: no cover - compiled
    """The exponential descent reference of episodes ``index`` at one instant, row by row
    (``baselines.batched.BatchDescent.at``): above the deck's reach (S <= S*) c = (h0 + v_f/lambda)
    e^(-lambda S), h = c - v_f/lambda, h' = k_v c, h'' = k_a1 c + k_a2 c; below it h = -v_f (S - S*)
    and the constant rates. The scalars (the shared time's exponential and products) come
    computed; the per-row operations are the numpy form's, in its order (the same bits)."""
    for r in range(index.size):
        e = index[r]
        if big_s <= s_star[e]:
            c = (h0[e] + off) * decay
            h[r] = c - off
            v[r] = k_v * c
            a[r] = k_a1 * c + k_a2 * c
        else:
            h[r] = below_h * (big_s - s_star[e])
            v[r] = below_v
            a[r] = below_a


@_jit(inline="always")
def _np_max(a, b):  # pragma: no cover - compiled
    """``np.maximum(a, b)`` of two floats: a NaN propagates."""
    return a if (a >= b or a != a) else b


@_jit(inline="always")
def _np_min(a, b):  # pragma: no cover - compiled
    """``np.minimum(a, b)`` of two floats: a NaN propagates."""
    return a if (a <= b or a != a) else b


@_jit()
def batch_step(x, u_cmd, u_min, u_max, phi, gam, u0, b, g, cv, cz, jerk_dt2, dt, zw0, aw0, zblk, ablk, col,
               max_height, ids, effort_sq, saturated, xn, zw1, aw1, h, search, outside):  # pragma: no cover
    """The arithmetic of one step of the batched core, row by row (``BatchLandingSim.step``).

    Per active row r (episode ids[r]; x (n, rows) the states, phi/gam (rows, n, n)/(rows, n, 2)
    its ZOH matrices): the command clipped to [u_min, u_max] (numpy's NaN rules); the
    episode's effort (U - U_hover)^2 and saturation count updated; xn = ``dynamics.zoh_step``
    (its terms, left to right); the deck's heave and acceleration at the step's end read from
    column ``col`` of the blocks (into zw1, aw1); h = z - z_w there; ``search`` where the
    smaller of the step's end heights is within ``ExactPlant.contact_guard`` (the same bound,
    term by term); ``outside`` where h is not finite or above max_height. The same IEEE
    operations in the same order as the numpy form it replaces, so the same bits."""
    n, rows = x.shape
    for r in range(rows):
        e = ids[r]
        u = _np_min(_np_max(u_cmd[r], u_min), u_max)
        if u <= u_min or u >= u_max:
            saturated[e] += 1
        d = u - u0[r]
        effort_sq[e] += d * d
        for i in range(n):
            acc = phi[r, i, 0] * x[0, r]
            for j in range(1, n):
                acc = acc + phi[r, i, j] * x[j, r]
            acc = acc + gam[r, i, 0] * u
            xn[i, r] = acc + gam[r, i, 1]
        z1 = zblk[r, col]
        a1 = ablk[r, col]
        zw1[r] = z1
        aw1[r] = a1
        ua = x[2, r] if n == 3 else u
        a_thrust = _np_max(abs(b[r] * u - g[r]), abs(b[r] * ua - g[r]))
        v = abs(x[1, r])
        a_pos = cz[r] * (abs(x[0, r]) + v * dt + 1.0)
        v_max = v + 2.0 * (a_thrust + a_pos + cv[r] * v) * dt
        a_deck = _np_max(abs(aw0[r]), abs(a1)) + jerk_dt2[r]
        guard = 2.0 * (a_thrust + a_pos + cv[r] * v_max + a_deck) * dt * dt / 8.0
        h1 = xn[0, r] - z1
        search[r] = _np_min(x[0, r] - zw0[r], h1) <= guard
        h[r] = h1
        outside[r] = not (math.isfinite(h1) and h1 <= max_height)


def warm() -> None:
    """Compile (or load from the cache) the kernels for the argument types the cores and the
    baselines' batched filters pass, so that no episode's wall-clock budget pays for it (the
    harness calls this once per process before its first episode; ~10 s the first time after
    an install, ~0.4 s after)."""
    w, ph, amp = np.ones((1, 2)), np.zeros((1, 2)), np.full((1, 2), 0.1)
    rot_r, rot_i = np.empty((1, 2)), np.empty((1, 2))
    deck_rotation(w, 0.05, rot_r, rot_i)
    deck_grid(w, ph, amp, rot_r, rot_i, np.zeros(1, dtype=np.intp), 0.0, 3, 2, True, np.empty((1, 3, 3)))
    deck = [a[0].copy() for a in (w, ph, amp)]
    for a in deck:  # a DeckMotion's arrays are read-only, which numba types apart
        a.setflags(write=False)
    eye = np.stack([np.eye(4)] * 3)
    locate_touchdown(np.array([1.0, -1.0, 0.0, 1.0]), np.ascontiguousarray(eye[1:, 0, :]), eye, eye,
                     np.array([0.025, 0.05]), 1.0, 0.0, *deck)
    x, cols = np.zeros((1, 2)), np.zeros((2, 2), dtype=np.intp)
    ordered_affine(x, cols, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((1, 1)), np.empty((1, 2)))
    ordered_correct(x, np.zeros((1, 2)), cols, np.zeros((2, 2)), np.zeros((2, 2)), np.empty((1, 2)))
    fixed_gain_filter(np.zeros((1, 2)), np.zeros(1, dtype=np.intp), np.zeros((1, 2)), np.zeros((1, 1)), 1, cols,
                      np.zeros((2, 2)), np.zeros((2, 2)), cols, np.zeros((2, 2)), np.zeros((2, 2)), np.empty((1, 2)))
    one, i1 = np.zeros(1), np.zeros(1, dtype=np.intp)
    batch_step(np.zeros((3, 1)), one, 0.0, 1.0, np.zeros((1, 3, 3)), np.zeros((1, 3, 2)), one, one, one, one, one,
               one, 0.05, one, one, np.zeros((1, 2)), np.zeros((1, 2)), 1, 1.0, i1, np.zeros(1),
               np.zeros(1, dtype=np.int64), np.empty((3, 1)), np.empty(1), np.empty(1), np.empty(1),
               np.empty(1, dtype=np.bool_), np.empty(1, dtype=np.bool_))
    descent_exponential(one, one, i1, 0.0, 0.4, 1.0, -0.5, 0.0, 0.25, -0.2, -0.2, 0.0, np.empty(1), np.empty(1),
                        np.empty(1))
