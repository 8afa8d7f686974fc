"""Measurements on crack histories: the tip on the symmetry edge, the three phases of the
crack speed (Fig. 6), the steady speed and the tearing energy (docs/model.md section 6).

Pure numpy on arrays; nothing here knows about meshes or files.
"""
from __future__ import annotations

import math

import numpy as np


def tip_position(y: np.ndarray, d: np.ndarray, level: float) -> float:
    """Highest point of an edge (sorted coordinates ``y``, values ``d``) where ``d`` reaches
    ``level``, linearly interpolated between the last node at or above it and the next one.
    Returns ``y[0]`` when no node reaches the level."""
    above = np.flatnonzero(d >= level)
    if above.size == 0:
        return float(y[0])
    j = int(above[-1])
    if j == len(y) - 1:
        return float(y[-1])
    s = (d[j] - level) / (d[j] - d[j + 1])
    return float(y[j] + s * (y[j + 1] - y[j]))


def _time_at_length(t, a, lengths):
    """Times at which the running maximum of ``a(t)`` reaches ``lengths``: the non-decreasing
    ``a`` inverted by interpolation on its strictly increasing part."""
    keep = np.concatenate([[True], np.diff(a) > 0])
    return np.interp(lengths, a[keep], t[keep])


def resample_by_length(t, a, spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Times at which the (non-decreasing) crack length ``a(t)`` passes a uniform grid of
    lengths with the given ``spacing``: returns ``(a_grid, t_grid)``."""
    t = np.asarray(t, float)
    a = np.maximum.accumulate(np.asarray(a, float))
    grid = np.arange(math.ceil(a[0] / spacing) * spacing, a[-1] + 1e-12, spacing)
    return grid, _time_at_length(t, a, grid)


def local_speed(a_grid, t_grid, half_window: int = 3) -> np.ndarray:
    """Speed on the length grid, centred differences over ``2 half_window`` grid intervals."""
    n = len(a_grid)
    v = np.full(n, np.nan)
    for k in range(n):
        i, j = max(0, k - half_window), min(n - 1, k + half_window)
        if j > i and t_grid[j] > t_grid[i]:
            v[k] = (a_grid[j] - a_grid[i]) / (t_grid[j] - t_grid[i])
    return v


def steady_window(t, a, tol: float = 0.03, spacing: float = 1.0, half_window: int = 3,
                  min_length: float = 5.0) -> dict | None:
    """The constant-speed phase of a crack history (Fig. 6), found automatically.

    The local speed ``v(a)`` (see :func:`local_speed`) is scanned for the longest range of
    crack lengths over which it stays within ``tol`` (relative) of its mean on that range;
    ties go to the earlier range.  Returns a dict with the range ``a_start, a_end``, the
    steady ``speed`` (least-squares slope of ``a(t)`` over the range), the spread of ``v`` in
    it, and the grid (``a_grid``, ``v``) for plots; ``None`` if no range of ``min_length`` is
    found.
    """
    t = np.asarray(t, float)
    a = np.asarray(a, float)
    if len(t) < 4 or a[-1] - a[0] < min_length:
        return None
    ag, tg = resample_by_length(t, a, spacing)
    v = local_speed(ag, tg, half_window)
    best = None
    n = len(ag)
    for i in range(n):
        for j in range(n - 1, i, -1):
            if best is not None and ag[j] - ag[i] <= best[1] - best[0]:
                break
            seg = v[i:j + 1]
            if np.any(~np.isfinite(seg)):
                continue
            m = seg.mean()
            if np.max(np.abs(seg - m)) <= tol * m:
                best = (ag[i], ag[j])
                break
    if best is None or best[1] - best[0] < min_length:
        return None
    a0, a1 = best
    sel = (a >= a0) & (a <= a1)
    speed = float(np.polyfit(t[sel], a[sel], 1)[0]) if sel.sum() >= 2 else math.nan
    inside = (ag >= a0) & (ag <= a1)
    return {"a_start": float(a0), "a_end": float(a1), "speed": speed,
            "speed_spread": float(np.ptp(v[inside]) / np.mean(v[inside])),
            "a_grid": ag, "v": v, "t_grid": tg}


def speed_over(t, a, a0: float, a1: float) -> float:
    """Mean crack speed over the advance from ``a0`` to ``a1``: ``(a1 - a0) / (t(a1) - t(a0))``,
    the times interpolated on the running maximum of ``a`` (a tip that steps back does not
    count twice); ``nan`` if the crack did not reach ``a1``.  The same window for every run of a
    sequence compares them even where no steady phase was found."""
    t = np.asarray(t, float)
    a = np.maximum.accumulate(np.asarray(a, float))
    if a.size == 0 or a[-1] < a1 or a[0] > a0:
        return math.nan
    t0, t1 = _time_at_length(t, a, [a0, a1])
    return float((a1 - a0) / (t1 - t0))


def richardson(h, q) -> dict:
    """Richardson extrapolation of ``q(h) = q0 + C h^p`` from three sizes with a constant ratio
    ``r = h1/h2 = h2/h3`` (within 2 %): ``r^p = (q1 - q2)/(q2 - q3)``,
    ``q0 = q3 + (q3 - q2)/(r^p - 1)``.  Returns ``q0``, the observed order ``p`` and the error of
    the finest member, ``q3/q0 - 1``.  Raises ``ValueError`` when the sequence is not monotone
    (the differences change sign, or one vanishes): then it is not in its asymptotic range and
    no limit can be given."""
    h1, h2, h3 = (float(v) for v in h)
    q1, q2, q3 = (float(v) for v in q)
    r = h1 / h2
    if not (h1 > h2 > h3 > 0) or abs(h2 / h3 / r - 1.0) > 0.02:
        raise ValueError(f"richardson: sizes {h} must fall by a constant ratio")
    d12, d23 = q1 - q2, q2 - q3
    if d12 * d23 <= 0.0:
        raise ValueError(f"richardson: {q} is not monotone in h; no limit")
    rp = d12 / d23
    p = math.log(rp) / math.log(r)
    if p <= 0.0:
        raise ValueError(f"richardson: {q} does not converge (observed order {p:.2f})")
    q0 = q3 + (q3 - q2) / (rp - 1.0)
    return {"limit": q0, "order": p, "finest_error": q3 / q0 - 1.0}


def sequence_limit(h, q) -> dict:
    """What a refinement sequence (sizes ``h`` falling, values ``q``) says about its limit:
    :func:`richardson` of its finest three members (``limit``, ``order``, ``finest_error``), or
    ``limit None`` and ``why`` it was refused; ``rising``: ``q`` rises at every refinement, and
    then ``lower_estimate`` is its finest value (else ``None``)."""
    q = [float(v) for v in q]
    rising = all(b > a for a, b in zip(q, q[1:]))
    try:
        out = richardson(h[-3:], q[-3:])
    except ValueError as err:
        out = {"limit": None, "why": str(err)}
    return {**out, "rising": rising, "lower_estimate": q[-1] if rising else None}


#: least spread (max / min) of the cells' aspect ratios for :func:`linear_limit`: the cells of
#: a structured band of "squares" differ from square by up to 6 % (0.167 x 0.177 at band_h
#: 0.177), the rectangles measured by a factor 2-4
MIN_ASPECT_SPREAD = 1.25


def linear_limit(h_across, h_along, q, leave_one_out: bool = True) -> dict:
    """Mesh limit of runs on rectangular cells ``h_across x h_along`` from the least-squares
    fit ``q = q0 + A h_across + B h_along`` (first order in each size).

    A sequence of squares alone (``h_across = h_along``) cannot separate ``A`` from ``B``:
    where the two errors have opposite signs it creeps towards ``q0`` with steps that need not
    shrink.  Returns ``limit`` (``q0``), ``A``, ``B``, ``residuals`` (measured minus fitted),
    ``max_residual`` and, from four runs on, ``loo_limits``: the limit with each run left out in
    turn (``None`` where the rest do not determine it), whose range shows how much the limit
    rests on any one run (``leave_one_out = False``: not computed; the refits compute none
    of their own, so a fit of n runs costs n + 1 least-squares solves, not n!).  Raises
    ``ValueError`` for fewer than three runs or sizes that do not determine the three
    coefficients: all cells of about one aspect ratio (within a factor
    :data:`MIN_ASPECT_SPREAD`: the "squares" of a structured band are not exactly square, and
    a plane through near-squares would separate ``A`` from ``B`` on their few per cent of
    aspect difference, i.e. on noise)."""
    hx, hy, q = (np.asarray(v, float) for v in (h_across, h_along, q))
    if not hx.shape == hy.shape == q.shape or hx.ndim != 1:
        raise ValueError("linear_limit: h_across, h_along and q must be 1-d of one length")
    m = np.column_stack([np.ones_like(hx), hx, hy])
    aspect = hx / hy
    if len(q) < 3 or np.linalg.matrix_rank(m, tol=1e-9 * max(1.0, np.abs(m).max())) < 3 \
            or aspect.max() / aspect.min() < MIN_ASPECT_SPREAD:
        cells = [(round(x, 4), round(y, 4)) for x, y in zip(hx.tolist(), hy.tolist())]
        raise ValueError(f"linear_limit: {len(q)} runs with cells {cells} do not determine q0, "
                         f"A and B (at least three runs, with aspect ratios h_across/h_along "
                         f"spanning a factor {MIN_ASPECT_SPREAD:g} or more)")
    (q0, A, B), *_ = np.linalg.lstsq(m, q, rcond=None)
    res = q - m @ np.array([q0, A, B])
    out = {"limit": float(q0), "A": float(A), "B": float(B),
           "residuals": [float(r) for r in res], "max_residual": float(np.abs(res).max())}
    if leave_one_out and len(q) >= 4:
        loo = []
        for k in range(len(q)):
            keep = np.arange(len(q)) != k
            try:
                loo.append(linear_limit(hx[keep], hy[keep], q[keep],
                                        leave_one_out=False)["limit"])
            except ValueError:
                loo.append(None)
        out["loo_limits"] = loo
    return out


def rate_per_length(a, q, a0: float, a1: float) -> float:
    """``dq/da`` over ``a0 <= a <= a1`` by least squares (e.g. ``-dF/da`` = tearing energy)."""
    a = np.asarray(a, float)
    q = np.asarray(q, float)
    sel = (a >= a0) & (a <= a1)
    if sel.sum() < 2:
        return math.nan
    return float(np.polyfit(a[sel], q[sel], 1)[0])


#: |drift| of :func:`release_drift` above which a Gamma is not taken as the steady one: in the
#: cutting runs whose Gamma matches eq. (25) to 0.9 % it is at most 2.1 %, in those that fall
#: 4-26 % short (the wake still recovering) 5.4-12 %
RELEASE_DRIFT_LIMIT = 0.05


def release_drift(a, q, a0: float, a1: float) -> tuple[float, float, float]:
    """``-dq/da`` over the first and the second half of ``[a0, a1]``, and their change
    relative to the whole window's value: ``(G1, G2, (G2 - G1) / G)``.

    A crack can run at a steady speed while the energy it releases per unit length is still
    rising: material left behind the tip recovers viscously, and until the wake behind the tip
    is longer than that recovery length, ``-dF/da`` stays below the far-field value of
    eq. (25).  A drift of a few per cent says the window is too short (or too close to the
    initial crack) for ``Gamma`` to be the steady one.
    """
    mid = 0.5 * (a0 + a1)
    g1 = -rate_per_length(a, q, a0, mid)
    g2 = -rate_per_length(a, q, mid, a1)
    g = -rate_per_length(a, q, a0, a1)
    return g1, g2, (g2 - g1) / g if g else math.nan


def pure_shear_energy(lambda_pre: float, law=None) -> float:
    """The equilibrium energy of pure shear at the stretch ``lambda_pre``
    (``F = diag(lambda, 1, 1/lambda)``): ``1/2 (lambda^2 + lambda^-2 - 2)`` for the Gaussian
    material, ``psi_eq(I1 = lambda^2 + 1 + lambda^-2)`` of a KLP material ``law`` (in the
    units of the run, :meth:`ngvpf.params.CuttingRun.law`)."""
    if law is None:
        return 0.5 * (lambda_pre ** 2 + lambda_pre ** -2 - 2.0)
    from .kinematics import Sym3
    from .materials import klp
    return float(klp.psi_eq(Sym3(lambda_pre ** 2, 0.0, 1.0, lambda_pre ** -2), law))


def tearing_energy_analytic(lambda_pre: float, width: float, thickness: float = 1.0,
                            law=None) -> float:
    """Eq. (25) and its generalisation: ``Gamma = b w psi_ps(lambda)``, the pure-shear energy
    (:func:`pure_shear_energy`) of the relaxed pre-stretch per unit length of the crack, for
    the width ``b`` (use the half width for the half domain); ``b w/2 (lambda^2 + lambda^-2 -
    2)`` for the Gaussian material."""
    return width * thickness * pure_shear_energy(lambda_pre, law)
