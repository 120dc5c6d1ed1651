"""Periodic orbits P(m, n+, n−) of the deterministic gear model, eq. (10), and their Floquet multipliers.

Method
------
1. Start grids. Phase-0 states on a main grid over ``deterministic.search_box`` and on one small grid per m over
   ``wall_box(p, m)`` (the P(m, 1, 0) orbits of small δ are tiny next to the main box) are advanced
   ``max_period`` periods in one kernel each (``kernels.det.ensemble_kernel``); for each m the scaled return
   distance ``r_m = |S^m(x) − x|`` is formed (Θ in units of β, Φ in units of v_orbit,
   ``deterministic.state_scales``). Local minima of r_m (8-neighbour), the best ``MAX_SEEDS_PER_PERIOD`` per grid
   below ``SEED_MAX_RESIDUAL``, are the seeds; the contact equilibrium (forced linear response about
   Θ* = β + 2πδ/κ) is added for m = 1.
2. Shooting on F(x) = S^m(x) − x, vectorised over the seeds (``refine``): Jacobian of S^m by 4th-order central
   differences of the exact flow; Newton steps (fractions, each with a second-order correction back onto the
   resonance valley) and Levenberg-Marquardt steps are tried together and the best is taken; converged when
   |F| < ``NEWTON_TOL`` (scaled). The valley correction matters: near-conservative resonances make D S^m − I
   strongly non-normal and a plain damped Newton crawls along the curved valley for hundreds of steps.
   Seeds that stall close to a root (a fixed point whose phase-0 point lies next to Θ = ±β, where the central
   differences straddle the switch) are refined again for S^m at the section phases ``RETRY_PHASES``.
3. Minimal period: the smallest divisor d of m with |S^d(x) − x| < ``SAME_POINT_TOL`` — an orbit found with
   m = 2 that is a P(1) orbit is reported with m = 1. Duplicates (the same orbit found from several of its m
   phase-0 points, or for several m) are removed by comparing the sets of their m stroboscopic points.
4. Classification P(m, n+, n−): **n+ and n− count the entries into Θ > β and into Θ < −β during one period of
   the orbit, i.e. during m forcing periods** (the paper's "per period" read as per period of the solution, as in
   Halse et al. [11]; P(1, 1, 0) bounces once per forcing period on the upper side, P(2, 1, 1) once on each side
   in two forcing periods). A state that never leaves contact is P(1, 0, 0).
5. Floquet multipliers: eigenvalues μ of D S^m at the orbit by Ridders' extrapolation of central differences
   (``jacobian_ridders``, error estimate kept), at a section phase whose points are away from Θ = ±β
   (``section_phase``); stable when all |μ| < 1. For a weakly damped orbit the margin
   1 − exp(−δm/2) is ~1e-5..1e-4, so a fixed-step FD is not good enough. Liouville: μ1 μ2 = det D S^m =
   exp(−δ m) (the field is continuous across Θ = ±β, so no saltation factor); ``Orbit.det_error`` keeps that
   check and a warning is issued if it exceeds ``DET_WARN`` or if max |μ| is within the error of 1.

Rounding: the exact stroboscopic map is smooth to ~1e-15 (scaled units) over one period (measured: residual of a
quadratic fit along a line of starts 1e-11 apart); ``NEWTON_TOL`` leaves a margin of 1000 for m <= 12 and
strongly expanding saddles.

The representative point (theta0, phi0) of an orbit is, among its m phase-0 points, the one with the largest Θ;
``points`` lists the m phase-0 points in time order starting from it.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_gear.dynamics.deterministic import ENGINES, run_ensemble, search_box, state_scales, strobe
from taichi_gear.dynamics.flowmap import flow, trajectory
from taichi_gear.io import atomic_write_text
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference.flow import flow_exact

__all__ = ["Orbit", "OrbitSearch", "find_orbits", "refine", "jacobian", "jacobian_ridders", "floquet", "make_orbit",
           "contact_seed", "wall_box", "section_phase", "orbits_to_json", "orbits_from_json", "orbit_path", "format_table", "JSON_KEYS"]

SEARCH_SHAPE = (160, 224)     # main start grid (nΘ, nΦ) over search_box at phase 0
WALL_SHAPE = (60, 60)         # start grid over wall_box(p, m), one per m (small P(m, 1, 0) orbits)
WALL_MARGIN = 1.5             # wall_box: margin on the P(m, 1, 0) speed, reach and penetration
MAX_PERIOD_LIMIT = 12         # largest --max-period accepted
MAX_SEEDS_PER_PERIOD = 150    # Newton seeds kept per m (the best local minima of r_m)
SEED_MAX_RESIDUAL = 0.5       # a local minimum of r_m above this (scaled) is not a seed
NEWTON_MAXITER = 60
POLISH_ITER = 5               # Newton iterations that polish the representative point of an orbit
NEWTON_TOL = 1e-12            # converged when |S^m(x) − x| < this (scaled; the map's rounding noise is ~1e-15)
MAX_NEWTON_STEP = 0.5         # cap on a Newton step (scaled)
NEWTON_FRACTIONS = (1.0, 0.5, 0.25, 0.1, 0.03)   # candidate fractions of the Newton step ...
LM_FACTORS = (0.1, 1.0, 10.0)   # ... and Levenberg-Marquardt steps with λ_k × these; the best |F| is taken
LM_START = 1e-2              # initial λ (GᵀG is O(1) in scaled units)
LM_SHRINK = 10.0             # after a successful plain-Newton step λ_k shrinks by this
LM_MIN, LM_MAX = 1e-12, 1e6
FD_STEP = 3e-4                # central-difference step (scaled) for D S^m (4th-order stencil; see _fd)
SAME_POINT_TOL = 1e-7         # two phase-0 points are the same (scaled): minimal period, duplicates
DEDUP_TOL = 1e-6              # two converged orbits are the same when a point of one is this close to the other's (scaled)
DET_WARN = 1e-6               # warn when |det D S^m − exp(−δ m)| exceeds this
RIDDERS_H0 = 3e-3             # Floquet Jacobian: Ridders' extrapolation from this step (scaled) ...
RIDDERS_CON = 1.4             # ... shrinking by this factor ...
RIDDERS_NTAB = 16             # ... at most this many steps
SECTION_PHASES = 16           # candidate section phases j/16 for the Floquet Jacobian (see section_phase)
SECTION_MIN_DIST = RIDDERS_H0  # phase 0 serves when every phase-0 point is this far (scaled) from Θ = ±β
RETRY_PHASES = (0.5, 0.25, 0.75)   # Newton is retried at these section phases for seeds that stall ...
RETRY_MAX_RESIDUAL = 1e-4     # ... with a final residual below this (scaled) ...
RETRY_NEAR_SWITCH = 4 * 2 * FD_STEP   # ... and a phase-0 point this close (scaled) to Θ = ±β (4 × the FD stencil)
RETRY_MAXITER = 20            # Newton iterations of a retry (it converges in a few when the section is good)
JSON_KEYS = ("m", "n_plus", "n_minus", "theta0", "phi0", "floquet", "stable")


@dataclass(frozen=True)
class Orbit:
    """A periodic orbit P(m, n_plus, n_minus) of eq. (10) through (theta0, phi0) at phase 0.

    Attributes
    ----------
    m : int
        Minimal period in forcing periods.
    n_plus, n_minus : int
        Entries into Θ > β and into Θ < −β during one orbit period (m forcing periods).
    theta0, phi0 : float
        Representative phase-0 point (the one of largest Θ).
    floquet : tuple of float
        Moduli |μ| of the Floquet multipliers (eigenvalues of D S^m), descending.
    stable : bool
        All |μ| < 1.
    multipliers : tuple of complex
        The multipliers themselves (same order as ``floquet``).
    points : tuple of (float, float)
        The m phase-0 points in time order, starting with (theta0, phi0).
    residual : float
        Scaled |S^m(x) − x| at the representative point.
    det_error : float
        |μ1 μ2 − exp(−δ m)|, the Liouville check of the finite-difference Jacobian.
    jac_error : float
        Ridders' error estimate of the Jacobian entries (scaled units).
    section : float
        Section phase in [0, 1) at which the multipliers were computed (``section_phase``; they do not depend
        on it, but the finite differences need a section whose points are away from Θ = ±β).
    """

    m: int
    n_plus: int
    n_minus: int
    theta0: float
    phi0: float
    floquet: tuple
    stable: bool
    multipliers: tuple = field(default=(), compare=False)
    points: tuple = field(default=(), compare=False)
    residual: float = field(default=float("nan"), compare=False)
    det_error: float = field(default=float("nan"), compare=False)
    jac_error: float = field(default=float("nan"), compare=False)
    section: float = field(default=0.0, compare=False)

    @property
    def label(self) -> str:
        return f"P({self.m},{self.n_plus},{self.n_minus})"

    def to_dict(self) -> dict:
        """The JSON object of the ``orbits`` command (keys ``JSON_KEYS``)."""
        return dict(m=int(self.m), n_plus=int(self.n_plus), n_minus=int(self.n_minus), theta0=float(self.theta0),
                    phi0=float(self.phi0), floquet=[float(v) for v in self.floquet], stable=bool(self.stable))

    def to_full_dict(self) -> dict:
        """``to_dict`` plus multipliers ([re, im] pairs), points, residual, det_error (lossless round trip)."""
        d = self.to_dict()
        d.update(multipliers=[[float(np.real(z)), float(np.imag(z))] for z in self.multipliers],
                 points=[[float(a), float(b)] for a, b in self.points], residual=float(self.residual),
                 det_error=float(self.det_error), jac_error=float(self.jac_error),
                 section=float(self.section))
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Orbit":
        pts = tuple((float(a), float(b)) for a, b in d.get("points", [[d["theta0"], d["phi0"]]]))
        mus = tuple(complex(a, b) for a, b in d.get("multipliers", []))
        return cls(m=int(d["m"]), n_plus=int(d["n_plus"]), n_minus=int(d["n_minus"]), theta0=float(d["theta0"]),
                   phi0=float(d["phi0"]), floquet=tuple(float(v) for v in d["floquet"]), stable=bool(d["stable"]),
                   multipliers=mus, points=pts, residual=float(d.get("residual", "nan")),
                   det_error=float(d.get("det_error", "nan")), jac_error=float(d.get("jac_error", "nan")),
                   section=float(d.get("section", 0.0)))


@dataclass(frozen=True)
class OrbitSearch:
    """Result of ``find_orbits``: the orbits (sorted by m, stable first, then n+, n−, Θ0) and diagnostics."""

    orbits: tuple
    params: GearParams
    max_period: int
    shape: tuple
    box: tuple
    n_seeds: dict          # m -> seeds tried
    n_converged: dict      # m -> Newton runs that converged
    seconds: float
    engine: str
    message: str = ""

    @property
    def stable(self) -> tuple:
        return tuple(o for o in self.orbits if o.stable)


# ---------------------------------------------------------------------------------------------- Newton
def _fd(p, th, ph, m, engine, t0=0.0):
    """S^m and its scaled FD Jacobian at (th, ph) (arrays (n,)): returns F (n, 2) scaled S^m(x) − x,
    J (n, 2, 2) scaled D S^m. Fourth-order central differences (steps ±h, ±2h, h = FD_STEP scaled):
    a fixed step that is not too small keeps rounding and grazing-free truncation errors below ~1e-8."""
    st, sp = state_scales(p)
    n = th.size
    ht, hp = FD_STEP * st, FD_STEP * sp
    offs = np.array([0.0, 1.0, -1.0, 2.0, -2.0])
    T = np.concatenate([th] + [th + o * ht for o in offs[1:]] + [th] * 4)
    P = np.concatenate([ph] * 5 + [ph + o * hp for o in offs[1:]])
    a, b, _, _ = strobe(T, P, p, m, t0=t0, engine=engine)
    a, b = a.reshape(9, n) / st, b.reshape(9, n) / sp
    F = np.stack([a[0] - th / st, b[0] - ph / sp], axis=1)

    def d(f, k):  # k = 1: Θ column (rows 1..4), k = 5: Φ column (rows 5..8)
        return (8.0 * (f[k] - f[k + 1]) - (f[k + 2] - f[k + 3])) / (12.0 * FD_STEP)

    J = np.empty((n, 2, 2))
    J[:, 0, 0], J[:, 1, 0] = d(a, 1), d(b, 1)
    J[:, 0, 1], J[:, 1, 1] = d(a, 5), d(b, 5)
    return F, J


def jacobian(p: GearParams, theta, phi, m: int, engine: str = "taichi") -> np.ndarray:
    """D S^m (unscaled, (n, 2, 2), rows (Θ, Φ)) at phase-0 states by central finite differences of the
    exact flow; the step is ``FD_STEP`` in scaled units."""
    th = np.atleast_1d(np.asarray(theta, float)).ravel()
    ph = np.atleast_1d(np.asarray(phi, float)).ravel()
    _, J = _fd(p, th, ph, int(m), engine)
    st, sp = state_scales(p)
    D = np.array([st, sp])
    return J * D[None, :, None] / D[None, None, :]


def _resid(p, tt, pp, m, engine, t0=0.0):
    """Scaled F = S^m(x) − x at the states (tt, pp) (any shape): returns (Fθ, FΦ) of that shape."""
    st, sp = state_scales(p)
    a, b, _, _ = strobe(tt.ravel(), pp.ravel(), p, m, t0=t0, engine=engine)
    return ((a - tt.ravel()) / st).reshape(tt.shape), ((b - pp.ravel()) / sp).reshape(tt.shape)


def refine(p: GearParams, theta, phi, m: int, engine: str = "taichi", maxiter: int = NEWTON_MAXITER, t0: float = 0.0):
    """Fixed points of S^m from the seeds (theta, phi) (arrays (n,)): safeguarded Newton, vectorised over seeds.

    Near-conservative resonances make G = D S^m − I strongly non-normal (the twist shear): |F| is small
    along a thin curved valley (the resonance curve) and a straight Newton step leaves it. So each
    iteration tries, for all seeds at once, (a) the fractions ``NEWTON_FRACTIONS`` of the Newton step
    −G⁻¹F, each also with a second-order correction back onto the valley (a chord step along the strong
    right singular vector v1 of G: x ← x − v1 (u1·F(x))/σ1), and (b) Levenberg-Marquardt steps
    −(GᵀG + λI)⁻¹GᵀF with λ = λ_k × ``LM_FACTORS``; the candidate of smallest |F| is taken if it lowers
    |F|, else the seed stops. Steps are capped at ``MAX_NEWTON_STEP`` (scaled units).

    Returns
    -------
    theta, phi : (n,) arrays
        Final iterates.
    residual : (n,) array
        Scaled |S^m(x) − x| at the final iterates.
    converged : (n,) bool
        residual < NEWTON_TOL.
    """
    st, sp = state_scales(p)
    th = np.array(theta, float).ravel()
    ph = np.array(phi, float).ravel()
    n = th.size
    res = np.full(n, np.inf)
    conv = np.zeros(n, bool)
    alive = np.ones(n, bool)
    lam = np.full(n, LM_START)
    facs = np.asarray(LM_FACTORS, float)
    alphas = np.asarray(NEWTON_FRACTIONS, float)
    na, nl = alphas.size, facs.size
    for _ in range(int(maxiter)):
        idx = np.nonzero(alive & ~conv)[0]
        if idx.size == 0:
            break
        F, J = _fd(p, th[idx], ph[idx], m, engine, t0)
        r = np.hypot(F[:, 0], F[:, 1])
        res[idx] = r
        ok = r < NEWTON_TOL
        conv[idx[ok]] = True
        idx, F, J, r = idx[~ok], F[~ok], J[~ok], r[~ok]
        k = idx.size
        if k == 0:
            break
        G = J - np.eye(2)[None]
        if not np.all(np.isfinite(G)):
            bad = ~np.all(np.isfinite(G), axis=(1, 2))
            alive[idx[bad]] = False
            G[bad] = np.eye(2)
        U, S, Vt = np.linalg.svd(G)
        S = np.maximum(S, S[:, :1] * 1e-14 + 1e-300)
        # Newton step via the SVD (a pseudo-inverse when G is singular)
        uf = np.einsum("nki,nk->ni", U, F)                       # Uᵀ F
        dn = -np.einsum("nik,nk->ni", np.transpose(Vt, (0, 2, 1)), uf / S)
        # Levenberg-Marquardt steps
        GtG = np.einsum("nki,nkj->nij", G, G)
        GtF = np.einsum("nki,nk->ni", G, F)
        lams = lam[idx][None, :] * facs[:, None]                  # (nl, k)
        A = GtG[None] + lams[:, :, None, None] * np.eye(2)[None, None]
        det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        lx = -(A[..., 1, 1] * GtF[None, :, 0] - A[..., 0, 1] * GtF[None, :, 1]) / det
        ly = -(-A[..., 1, 0] * GtF[None, :, 0] + A[..., 0, 0] * GtF[None, :, 1]) / det
        dx = np.concatenate([alphas[:, None] * dn[None, :, 0], lx])  # (na + nl, k)
        dy = np.concatenate([alphas[:, None] * dn[None, :, 1], ly])
        nrm = np.hypot(dx, dy)
        cap = np.where(nrm > MAX_NEWTON_STEP, MAX_NEWTON_STEP / np.maximum(nrm, 1e-300), 1.0)
        ux = th[idx][None, :] / st + dx * cap                     # scaled candidates
        uy = ph[idx][None, :] / sp + dy * cap
        fx, fy = _resid(p, ux * st, uy * sp, m, engine, t0)
        # second-order correction of the Newton candidates onto the valley
        c1 = U[None, :, 0, 0] * fx[:na] + U[None, :, 1, 0] * fy[:na]   # u1 · F(x_t)
        cx = ux[:na] - Vt[None, :, 0, 0] * c1 / S[None, :, 0]
        cy = uy[:na] - Vt[None, :, 0, 1] * c1 / S[None, :, 0]
        gx, gy = _resid(p, cx * st, cy * sp, m, engine, t0)
        cand_x = np.concatenate([ux, cx])
        cand_y = np.concatenate([uy, cy])
        rn = np.hypot(np.concatenate([fx, gx]), np.concatenate([fy, gy]))
        rn = np.where(np.isfinite(rn), rn, np.inf)
        best = np.argmin(rn, axis=0)
        sel = np.arange(k)
        take = rn[best, sel] < r
        th[idx[take]] = cand_x[best[take], sel[take]] * st
        ph[idx[take]] = cand_y[best[take], sel[take]] * sp
        is_lm = (best >= na) & (best < na + nl)
        lam[idx] = np.clip(np.where(is_lm, lams[np.clip(best - na, 0, nl - 1), sel], lam[idx] / LM_SHRINK),
                           LM_MIN, LM_MAX)
        alive[idx[~take]] = False
    idx = np.nonzero(~conv)[0]
    if idx.size:
        fx, fy = _resid(p, th[idx], ph[idx], m, engine, t0)
        res[idx] = np.hypot(fx, fy)
        conv[idx] = res[idx] < NEWTON_TOL
    return th, ph, res, conv


def jacobian_ridders(p: GearParams, theta: float, phi: float, m: int, engine: str = "taichi", t0: float = 0.0):
    """D S^m (scaled units) at one phase-0 state by Ridders' extrapolation of central differences.

    Steps h_i = ``RIDDERS_H0`` / ``RIDDERS_CON``^i (scaled), i < ``RIDDERS_NTAB``, all evaluated in one batch;
    the Neville tableau gives the estimate of smallest error (Numerical Recipes' ``dfridr``, per column,
    error = max over the two components; the whole tableau is scanned, no early stop, because the largest
    steps may straddle a grazing contact where the map is not smooth). A fixed step cannot serve all orbits: the stroboscopic map is
    nonlinear on scales ~1e-3 (scaled) near grazing contacts and carries ~1e-15 rounding noise, while the
    stability margin 1 − exp(−δm/2) of a weakly damped orbit is only ~1e-5.

    Returns
    -------
    J : (2, 2) array (scaled), err : (2,) array, the error estimate of each column.
    """
    st, sp = state_scales(p)
    nt, con = int(RIDDERS_NTAB), float(RIDDERS_CON)
    h = RIDDERS_H0 / con ** np.arange(nt)
    T = np.concatenate([theta + h * st, theta - h * st, np.full(2 * nt, theta)])
    P = np.concatenate([np.full(2 * nt, phi), phi + h * sp, phi - h * sp])
    a, b, _, _ = strobe(T, P, p, int(m), t0=t0, engine=engine)
    a, b = a / st, b / sp
    J = np.empty((2, 2))
    err = np.empty(2)
    for col in range(2):
        o = 2 * nt * col
        d = np.stack([(a[o:o + nt] - a[o + nt:o + 2 * nt]), (b[o:o + nt] - b[o + nt:o + 2 * nt])], 1) / (2 * h[:, None])
        tab = [[d[0]]]
        best, e_best = d[0], np.inf
        for i in range(1, nt):
            row = [d[i]]
            fac = con * con
            for j in range(1, i + 1):
                row.append((row[j - 1] * fac - tab[i - 1][j - 1]) / (fac - 1.0))
                fac *= con * con
                e = max(np.max(np.abs(row[j] - row[j - 1])), np.max(np.abs(row[j] - tab[i - 1][j - 1])))
                if e <= e_best:
                    e_best, best = e, row[j]
            tab.append(row)
        J[:, col] = best
        err[col] = e_best
    return J, err


def floquet(p: GearParams, theta: float, phi: float, m: int, engine: str = "taichi", t0: float = 0.0):
    """Floquet multipliers of the period-m orbit through the phase-0 point (theta, phi).

    Returns
    -------
    mu : (2,) complex array
        Eigenvalues of D S^m (``jacobian_ridders``), sorted by modulus, descending.
    det_error : float
        |det D S^m − exp(−δ m)| (Liouville check of the FD Jacobian).
    jac_error : float
        Ridders' error estimate of the Jacobian (largest column).
    """
    J, err = jacobian_ridders(p, float(theta), float(phi), int(m), engine, t0)
    mu = np.linalg.eigvals(J)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    return mu, abs(float(np.linalg.det(J)) - math.exp(-p.delta * m)), float(np.max(err))


def make_orbit(p: GearParams, theta: float, phi: float, m: int, engine: str = "taichi") -> Orbit:
    """The Orbit through a (converged) fixed point of S^m: minimal period, points, counts, multipliers."""
    st, sp = state_scales(p)
    e = run_ensemble([theta], [phi], p, m, m, engine=engine)
    xs, ys = e.theta[0], e.phi[0]
    d = m
    for q in range(1, m):
        if m % q == 0 and math.hypot((xs[q] - xs[0]) / st, (ys[q] - ys[0]) / sp) < SAME_POINT_TOL:
            d = q
            break
    k = int(np.argmax(xs[:d]))
    order = [(k + j) % d for j in range(d)]
    pts = tuple((float(xs[j]), float(ys[j])) for j in order)
    npl = int(e.n_plus[0, :d].sum())
    nmi = int(e.n_minus[0, :d].sum())
    th0, ph0 = pts[0]
    if k != 0 or d != m:   # polish at the representative point (iterating amplifies the error by |μ|^k)
        x, y, _, ok = refine(p, np.array([th0]), np.array([ph0]), d, engine=engine, maxiter=POLISH_ITER)
        if ok[0]:
            th0, ph0 = float(x[0]), float(y[0])
            pts = ((th0, ph0),) + pts[1:]
    F, _ = _fd(p, np.array([th0]), np.array([ph0]), d, engine)
    tau, (ta, pa) = section_phase(p, th0, ph0, d)
    mu, derr, jerr = floquet(p, ta, pa, d, engine, t0=tau)
    mods = tuple(float(v) for v in np.abs(mu))
    return Orbit(m=d, n_plus=npl, n_minus=nmi, theta0=th0, phi0=ph0, floquet=mods, stable=bool(max(mods) < 1.0),
                 multipliers=tuple(complex(z) for z in mu), points=pts, residual=float(np.hypot(*F[0])),
                 det_error=derr, jac_error=jerr, section=tau)


def section_phase(p: GearParams, theta: float, phi: float, m: int):
    """A section phase for the finite differences of S^m along the orbit through the phase-0 point (theta, phi).

    S^m is smooth wherever the orbit crosses Θ = ±β transversally, but a central difference whose steps start on
    both sides of a switching line (a section point closer to ±β than the step) is not: the Jacobian of a grazing
    P(2, 3, 0) orbit at δ = 0.5e-4, whose phase-0 point lies 7e-8 below β, came out with |μ| = 1.0225 and
    |det − exp(−δm)| = 0.046 at phase 0, and |μ| = 0.99995, det error 5e-13 at phase 0.5. The multipliers do
    not depend on the section, so phase 0 is kept when each of its points is at least ``SECTION_MIN_DIST``
    (scaled, Ridders' largest step) from ±β, and otherwise the phase j/``SECTION_PHASES`` whose points are
    farthest from ±β is used.

    Returns
    -------
    tau : float
        The phase.
    (theta_tau, phi_tau) : floats
        The orbit's state at time tau.
    """
    st, _ = state_scales(p)
    t, TH, PH = trajectory(float(theta), float(phi), 0.0, float(m), 1.0 / SECTION_PHASES, p)
    dist = np.abs(np.abs(TH[:-1]) - p.beta).reshape(int(m), SECTION_PHASES).min(axis=0) / st
    j = 0 if dist[0] >= SECTION_MIN_DIST else int(np.argmax(dist))
    return j / SECTION_PHASES, (float(TH[j]), float(PH[j]))


def _retry_at_shifted_sections(p, x, y, res, ok, m, engine):
    """Newton again at the phases ``RETRY_PHASES`` for the seeds that stalled near a root (residual below
    ``RETRY_MAX_RESIDUAL``) with one of their m phase-0 points within ``RETRY_NEAR_SWITCH`` of Θ = ±β: there the
    finite-difference Jacobian of S^m is wrong (``section_phase``), so the seed is moved to phase tau, refined for
    S^m at tau and moved back to phase 0 (time 1). Updates x, y, res, ok in place; returns the number of seeds
    it converged."""
    st, _ = state_scales(p)
    cand = np.nonzero(~ok & (res < RETRY_MAX_RESIDUAL))[0]
    if cand.size == 0:
        return 0
    e = run_ensemble(x[cand], y[cand], p, m, m, engine=engine)
    near = (np.abs(np.abs(e.theta[:, :m]) - p.beta) / st).min(axis=1) < RETRY_NEAR_SWITCH
    retry = np.zeros_like(ok)
    retry[cand[near]] = True
    n_new = 0
    for tau in RETRY_PHASES:
        idx = np.nonzero(retry & ~ok)[0]
        if idx.size == 0:
            break
        a, b = flow(x[idx], y[idx], 0.0, tau, p)
        a, b, r, c = refine(p, a, b, m, engine=engine, maxiter=RETRY_MAXITER, t0=tau)
        if not c.any():
            continue
        a0, b0 = flow(a[c], b[c], tau, 1.0 - tau, p)
        sel = idx[c]
        x[sel], y[sel], res[sel], ok[sel] = a0, b0, r[c], True
        n_new += int(c.sum())
    return n_new


def _near(a: float, b: float, q: Orbit, st, sp) -> bool:
    """The phase-0 point (a, b) is one of q's points (within DEDUP_TOL, scaled)."""
    pts = np.asarray(q.points)
    return bool(np.min(np.hypot((pts[:, 0] - a) / st, (pts[:, 1] - b) / sp)) < DEDUP_TOL)


def _same(o: Orbit, q: Orbit, st, sp) -> bool:
    """o and q are the same orbit: same minimal period and o's representative point is one of q's points."""
    return o.m == q.m and _near(o.theta0, o.phi0, q, st, sp)


def _local_minima(r: np.ndarray, max_seeds: int, max_res: float):
    pad = np.pad(r, 1, constant_values=np.inf)
    nt, nphi = r.shape
    neigh = np.min(np.stack([pad[1 + di:1 + di + nt, 1 + dj:1 + dj + nphi]
                             for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]), axis=0)
    ii, jj = np.nonzero((r <= neigh) & (r < max_res) & np.isfinite(r))
    order = np.argsort(r[ii, jj], kind="stable")[:max_seeds]
    return ii[order], jj[order]


def contact_seed(p: GearParams) -> tuple[float, float]:
    """Phase-0 state of the forced linear response in permanent upper contact:
    Θ = Θ* + Re(ε e^{2πit}/(2κ − 4π² + 2πiδ)), Θ* = β + 2πδ/κ (a P(1, 0, 0) orbit if it stays in contact)."""
    z = p.eps / complex(2 * p.kappa - 4 * math.pi**2, 2 * math.pi * p.delta)
    return p.beta + 2 * math.pi * p.delta / p.kappa + z.real, (2j * math.pi * z).real


def wall_box(p: GearParams, m: int):
    """Box of the phase-0 points of a P(m, 1, 0) orbit (bounces on the upper side only), or None.

    It leaves Θ = β at about v = 2πδm, reaches back πδm²/2 into the free play and penetrates v/ω; it exists
    only while πδm²/2 < 2β. The box is ``WALL_MARGIN`` times that. Such orbits are small next to the main
    search box for small δ (δ = 0.5e-4, m = 1: |Φ| < 3e-4 and 5e-5 deep, against a box 5e-3 by 2e-3).
    """
    v = 2 * math.pi * p.delta * m
    reach = math.pi * p.delta * m * m / 2
    if v <= 0 or reach >= 2 * p.beta:
        return None
    v = WALL_MARGIN * v + p.eps / (2 * math.pi)
    return (p.beta - min(WALL_MARGIN * reach, 2 * p.beta), p.beta + WALL_MARGIN * v / p.omega, -v, v)


def _grid(box, shape):
    nt, nphi = shape
    th = box[0] + (np.arange(nt) + 0.5) * (box[1] - box[0]) / nt
    ph = box[2] + (np.arange(nphi) + 0.5) * (box[3] - box[2]) / nphi
    return np.meshgrid(th, ph, indexing="ij")


def find_orbits(p: GearParams, max_period: int = 4, *, shape=SEARCH_SHAPE, box=None, wall_shape=WALL_SHAPE,
                engine: str = "taichi", max_seeds: int = MAX_SEEDS_PER_PERIOD, progress=None) -> OrbitSearch:
    """All periodic orbits with period <= ``max_period`` that the start grids lead to (see module docstring).

    Parameters
    ----------
    p : GearParams
    max_period : int
        Largest m searched (1..MAX_PERIOD_LIMIT).
    shape : (nΘ, nΦ)
        Main start grid over ``box`` (default ``deterministic.search_box(p, max_period)``).
    wall_shape : (nΘ, nΦ) or None
        Extra start grid over ``wall_box(p, m)`` for each m (None: no wall grids).
    engine : {'taichi', 'numpy'}
    max_seeds : int
        Newton seeds per m and per grid.
    progress : callable(str) or None
        Receives one line per stage.

    Returns
    -------
    OrbitSearch
    """
    if int(max_period) != max_period or not 1 <= max_period <= MAX_PERIOD_LIMIT:
        raise ParamError(f"max_period = {max_period} is out of range; allowed: integer 1..{MAX_PERIOD_LIMIT}")
    if engine not in ENGINES:
        raise ParamError(f"engine {engine!r} is not supported; allowed: {', '.join(ENGINES)}")
    shapes = [tuple(int(v) for v in shape)] + ([tuple(int(v) for v in wall_shape)] if wall_shape else [])
    for sh in shapes:
        if len(sh) != 2 or min(sh) < 3:
            raise ParamError(f"search grid shape {sh} is out of range; allowed: at least 3 x 3")
    M = int(max_period)
    box = search_box(p, M) if box is None else tuple(float(b) for b in box)
    grids = [(box, shapes[0])]
    if wall_shape:
        grids += [(b, shapes[1]) for b in (wall_box(p, m) for m in range(1, M + 1)) if b is not None]
    st, sp = state_scales(p)
    say = progress or (lambda s: None)
    tic = time.perf_counter()
    seeds = {m: ([], []) for m in range(1, M + 1)}
    for gbox, gshape in grids:
        TH, PH = _grid(gbox, gshape)
        e = run_ensemble(TH.ravel(), PH.ravel(), p, M, M, engine=engine)
        for m in range(1, M + 1):
            r = np.hypot((e.theta[:, m] - e.theta[:, 0]) / st, (e.phi[:, m] - e.phi[:, 0]) / sp).reshape(gshape)
            ii, jj = _local_minima(r, int(max_seeds), SEED_MAX_RESIDUAL)
            seeds[m][0].extend(TH[ii, jj])
            seeds[m][1].extend(PH[ii, jj])
    c = contact_seed(p)
    seeds[1][0].append(c[0])
    seeds[1][1].append(c[1])
    say(f"{len(grids)} start grid(s), {M} periods: {time.perf_counter() - tic:.2f} s")
    found: list[Orbit] = []
    n_seeds, n_conv = {}, {}
    for m in range(1, M + 1):
        s_th, s_ph = np.asarray(seeds[m][0], float), np.asarray(seeds[m][1], float)
        n_seeds[m] = int(s_th.size)
        if s_th.size == 0:
            n_conv[m] = 0
            continue
        x, y, res, ok = refine(p, s_th, s_ph, m, engine=engine)
        _retry_at_shifted_sections(p, x, y, res, ok, m, engine)
        n_conv[m] = int(ok.sum())
        for a, b in zip(x[ok], y[ok]):
            if any(_near(float(a), float(b), q, st, sp) for q in found):
                continue
            o = make_orbit(p, float(a), float(b), m, engine=engine)
            if not any(_same(o, q, st, sp) for q in found):
                found.append(o)
        say(f"m={m}: {n_seeds[m]} seeds, {n_conv[m]} converged, {len(found)} distinct orbits so far "
            f"({time.perf_counter() - tic:.1f} s)")
    for o in found:
        if o.det_error > DET_WARN:
            warnings.warn(f"{o.label} at ({o.theta0:.6g}, {o.phi0:.6g}): det D S^m differs from exp(-delta m) "
                          f"by {o.det_error:.2g}; Floquet moduli are uncertain at that level", RuntimeWarning)
        if abs(o.floquet[0] - 1.0) < 10 * max(o.jac_error, o.det_error):
            warnings.warn(f"{o.label} at ({o.theta0:.6g}, {o.phi0:.6g}): largest |multiplier| {o.floquet[0]:.8f} "
                          f"is within the Jacobian error ({o.jac_error:.2g}) of 1; the stable flag is uncertain",
                          RuntimeWarning)
    found.sort(key=lambda o: (o.m, not o.stable, o.n_plus, o.n_minus, -o.theta0))
    msg = f"{len(found)} orbits ({sum(o.stable for o in found)} stable) with m <= {M}"
    return OrbitSearch(orbits=tuple(found), params=p, max_period=M, shape=shapes[0], box=box, n_seeds=n_seeds,
                       n_converged=n_conv, seconds=time.perf_counter() - tic, engine=engine, message=msg)


# ---------------------------------------------------------------------------------------------- output
def orbits_to_json(orbits, path=None, full: bool = False) -> str:
    """JSON text: a list of objects with keys ``JSON_KEYS`` (``full``: also multipliers, points, ...)."""
    data = [o.to_full_dict() if full else o.to_dict() for o in orbits]
    text = json.dumps(data, indent=2)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text + "\n")
    return text


def orbits_from_json(text_or_path) -> list:
    s = str(text_or_path)
    text = Path(s).read_text() if not s.lstrip().startswith("[") else s
    return [Orbit.from_dict(d) for d in json.loads(text)]


def format_table(orbits) -> str:
    """Plain-text table: m, n+, n−, theta0, phi0, |floquet|, stable."""
    lines = [f"{'orbit':<11} {'m':>2} {'n+':>3} {'n-':>3} {'theta0':>13} {'phi0':>13}  {'|floquet|':<21} stable"]
    for o in orbits:
        fl = " ".join(f"{v:.6f}" for v in o.floquet)
        lines.append(f"{o.label:<11} {o.m:>2} {o.n_plus:>3} {o.n_minus:>3} {o.theta0:>13.6e} {o.phi0:>13.6e}  "
                     f"{fl:<21} {'yes' if o.stable else 'no'}")
    return "\n".join(lines)


def orbit_path(p: GearParams, orbit: Orbit, samples_per_period: int = 400):
    """Dense trajectory of one orbit period from its representative point (exact flow, numpy twin).

    Returns t, theta, phi : arrays (m · samples_per_period + 1,)
    """
    n = int(orbit.m) * int(samples_per_period)
    h = 1.0 / int(samples_per_period)
    t = np.arange(n + 1) * h
    th = np.empty(n + 1)
    ph = np.empty(n + 1)
    th[0], ph[0] = orbit.theta0, orbit.phi0
    a, b = np.array([orbit.theta0]), np.array([orbit.phi0])
    for k in range(n):
        a, b = flow_exact(a, b, k * h, h, p)
        th[k + 1], ph[k + 1] = a[0], b[0]
    return t, th, ph
