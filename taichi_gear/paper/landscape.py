"""Physics read off the stationary landscape for the paper: regimes, peaks of marginals, the design
advice of Sect. 8 (δ/ε), and the exact ε = 0 region masses.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.grid import default_ranges
from taichi_gear.model import potential
from taichi_gear.params import GearParams, ParamError

PEAK_MIN_FRACTION = 0.05         # theta_peaks: a local maximum counts when above this fraction of the maximum ...


PEAK_MIN_PROMINENCE = 0.05       # ... and it rises this fraction of the maximum above the deeper side's minimum


EXACT_QUAD_NODES = 200_001      # exact_eps0_masses: quadrature nodes in Θ


REGIME_CODES = {"permanent contact": 0, "one-sided impacts (upper)": 1, "one-sided impacts (lower)": 2,
                "two-sided impacts": 3}


REGIME_SHORT = {"permanent contact": "contact", "one-sided impacts (upper)": "1-sided up",
                "one-sided impacts (lower)": "1-sided low", "two-sided impacts": "2-sided"}


WELL_BEHAVED = ("permanent contact", "one-sided impacts (upper)")   # Sect. 8: "optimal" and "behaving nicely"


# ================================================================================================================
# analysis helpers (pure numpy; tested)
# ================================================================================================================
def theta_peaks(x, m, *, min_fraction=PEAK_MIN_FRACTION, min_prominence=PEAK_MIN_PROMINENCE) -> list:
    """Positions of the modes of a 1-D density ``m`` on nodes ``x`` (e.g. the Θ marginal; Fig. 7 "two peaks").

    A mode is a local maximum (``scipy.signal.find_peaks``; a plateau counts once, at its middle) higher than
    ``min_fraction`` × max and with a topographic prominence of at least ``min_prominence`` × max. Returns the x of
    the modes, by decreasing height.
    """
    from scipy.signal import find_peaks  # lazy: scipy.signal (~0.7 s)

    m = np.asarray(m, dtype=float)
    x = np.asarray(x, dtype=float)
    if m.ndim != 1 or m.shape != x.shape or m.size < 3:
        raise ParamError("theta_peaks: x and m must be 1-D arrays of the same length >= 3")
    top = float(np.nanmax(m))
    if not top > 0:
        return []
    # pad with the edge minimum so that a maximum on the first or last node is found too
    lo = min(float(m.min()), 0.0)
    mp = np.concatenate([[lo], m, [lo]])
    idx, props = find_peaks(mp, height=min_fraction * top, prominence=min_prominence * top, plateau_size=1)
    centre = (props["left_edges"] + props["right_edges"]) / 2.0 - 1.0
    xs = np.interp(centre, np.arange(x.size), x)
    order = np.argsort(-props["peak_heights"], kind="stable")
    return [float(xs[k]) for k in order]


def regime_code(regime: str) -> int:
    """Number of a regime string of ``analysis.classify`` (``REGIME_CODES``); −1 for an unknown one."""
    return REGIME_CODES.get(str(regime), -1)


def orbit_labels(orbits, stable_only=True) -> list:
    """Sorted distinct labels P(m,n+,n−) of ``orbits`` (``orbits.Orbit`` or their dicts)."""
    labs = set()
    for o in orbits:
        d = o if isinstance(o, dict) else o.to_dict()
        if stable_only and not d["stable"]:
            continue
        labs.add((d["m"], d["n_plus"], d["n_minus"]))
    return [f"P({m},{a},{b})" for m, a, b in sorted(labs)]


def design_advice(points) -> dict:
    """Test Sect. 8's advice "high δ/ε gives a well-behaved gear" on map points.

    Parameters
    ----------
    points : list of dict with delta, eps, regime, mass_upper, impacts_upper, impacts_lower

    Returns
    -------
    dict
        ratio_threshold: the smallest δ/ε R* such that every point with δ/ε >= R* is well behaved (``WELL_BEHAVED``:
        permanent contact or one-sided upper impacts), None if the point of largest ratio is not; n_above,
        n_below and bad_below (not well-behaved points with δ/ε < R*); good_below; spearman rank correlations
        of log δ/ε with mass_upper and with the two-sidedness impacts_lower/impacts_upper (rho, p); diagonals:
        for every δ/ε shared by >= 2 points, the spread (max − min) of mass_upper and of the two-sidedness and
        whether the regime is the same; spread_all: the same spreads over all points (the diagonal spreads
        being much smaller says that δ/ε alone sets the behaviour, Sect. 7).
    """
    from scipy.stats import spearmanr  # lazy: scipy.stats (~0.6 s)

    pts = [dict(p, ratio=p["delta"] / p["eps"]) for p in points if p["eps"] > 0 and np.isfinite(p["mass_upper"])]
    if not pts:
        return dict(n=0)
    for p in pts:
        hi = max(p["impacts_upper"], 1e-300)
        p["two_sided"] = float(max(p["impacts_lower"], 0.0) / hi)
        p["good"] = p["regime"] in WELL_BEHAVED
    for p in pts:
        p["rkey"] = round(math.log10(p["ratio"]), 6)     # equal ratios compare equal despite rounding
    pts.sort(key=lambda p: p["rkey"])
    thr = thr_key = None
    for key in sorted({p["rkey"] for p in pts}):
        if all(q["good"] for q in pts if q["rkey"] >= key):
            thr_key = key
            thr = min(p["ratio"] for p in pts if p["rkey"] == key)
            break
    below = [p for p in pts if thr_key is None or p["rkey"] < thr_key]
    out = dict(n=len(pts), ratio_threshold=thr, n_above=len(pts) - len(below), n_below=len(below),
               bad_below=sum(not p["good"] for p in below), good_below=sum(p["good"] for p in below))
    lr = np.log([p["ratio"] for p in pts])
    if len(pts) >= 3:
        for key in ("mass_upper", "two_sided"):
            v = np.array([p[key] for p in pts])
            if np.ptp(v) > 0:
                rho, pv = spearmanr(lr, v)
                out[f"spearman_{key}"] = dict(rho=float(rho), p=float(pv))
    groups = {}
    for p in pts:
        groups.setdefault(p["rkey"], []).append(p)
    diags = []
    for key, g in sorted(groups.items()):
        if len(g) < 2:
            continue
        mu = [q["mass_upper"] for q in g]
        ts = [q["two_sided"] for q in g]
        diags.append(dict(ratio=g[0]["ratio"], points=[(q["delta"], q["eps"]) for q in g],
                          mass_upper=mu, two_sided=ts, regimes=[q["regime"] for q in g],
                          spread_mass_upper=float(np.ptp(mu)), spread_two_sided=float(np.ptp(ts)),
                          same_regime=len({q["regime"] for q in g}) == 1))
    out["diagonals"] = diags
    out["spread_all"] = dict(mass_upper=float(np.ptp([p["mass_upper"] for p in pts])),
                             two_sided=float(np.ptp([p["two_sided"] for p in pts])))
    out["points"] = [dict(delta=p["delta"], eps=p["eps"], ratio=p["ratio"], regime=p["regime"],
                          mass_upper=p["mass_upper"], two_sided=p["two_sided"], good=p["good"]) for p in pts]
    return out


def exact_eps0_masses(p: GearParams, n: int = EXACT_QUAD_NODES) -> dict:
    """Region masses and std Φ of the exact ε = 0 stationary PDF by 1-D quadrature, independent of any PI grid.

    For ε = 0 the PDF is p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) (``model.potential``): Φ is exactly N(0, λ²/(2δ)) and the
    Θ marginal is ∝ exp(−(2δ/λ²)V(Θ)), integrated here on ``n`` nodes over the default Θ box widened to hold
    THETA_SIGMAS contact standard deviations around the equilibrium.
    """
    (a, b), _ = default_ranges(p)
    th_eq = p.beta + p.contact_offset
    a = min(a, -th_eq - 12 * p.sigma_theta)
    b = max(b, th_eq + 12 * p.sigma_theta)
    x = np.linspace(a, b, int(n))
    v = potential(x, p)
    w = np.exp(-(2 * p.delta / p.lam**2) * (v - v.min()))
    w /= w.sum()
    return dict(upper=float(w[x > p.beta].sum()), lower=float(w[x < -p.beta].sum()),
                free=float(w[np.abs(x) <= p.beta].sum()), std_phi=float(p.sigma_phi))
