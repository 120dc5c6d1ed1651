"""Two-level solver for the stationary periodic PDF p = P p on energy shells (aggregation / Galerkin coarse space).

P is the one-period path-integration operator (the K steps of eqs. (12)-(18)). Its slowest transients are
energy-diffusion modes (1 − μ ≈ nδ per period): within a period the lightly damped oscillation carries mass
around a level set of the unperturbed energy

    H(Θ, Φ) = Φ²/2 + V(Θ),   V(Θ) = κ·max(|Θ| − β, 0)² − 4πδΘ      (eq. (11) with ε = λ = 0; V convex)

many times, while the noise and the damping move it across level sets only slowly. A coarse space of functions
of H removes those modes; the within-shell (phase) errors are left to the smoother, plain periods of P. With
forcing the orbits leave the level sets of H, so ``stationary.solve_pi_stationary`` passes the shells of H
averaged along the flow over ``AVERAGE_PERIODS`` periods (``averaged_energy``), an invariant of the forced
period map to within its Birkhoff sum; any H gives the same fixed point.

The coarse operator is built once, from the iterate after ``PRE_SMOOTH_PERIODS`` periods of P:
hat functions φ_J(H) on energy nodes E_1 < ... < E_n (placed at mass quantiles of that iterate x₀), a partition
of unity; trial functions x₀·φ_J, test functions φ_I:
    A[I, J] = Σ_i φ_I(H_i) (P(x₀ φ_J))_i,      B[I, J] = Σ_i φ_I(H_i) φ_J(H_i) x₀_i
(one application of P per hat). Its generalised eigenvalues give the slowest energy transient (``mu2_coarse``).

One cycle from the current iterate x (a defect correction, so the fine fixed point is a fixed point of the cycle
whatever A and B are, and an operator built from an early iterate may serve to the end):

1. y = P x (one application), μ = Σy/Σx, and the coarse defect r_I = Σ_i φ_I(H_i)(y − μx)_i.
2. Coarse solve (``coarse_defect``): (A − μB) g = −r, bordered by Σ(Bg) = 0 (a multiple of the coarse fixed point is
   only a rescaling).
3. Correction applied to the smoothed vector: y·(1 + g(H)), then ``smooth − 1`` more periods of P.
4. Anderson acceleration (type II, memory m) of the cycle map x → x'.

With the outer shells' operator (below) the correction's coefficients are taken in units of the current iterate
(``_rescale``): g_J/c_J, with c_J the growth of hat J's mass since the build. Without it a shell whose mass has
grown c-fold is corrected c times too much. It is not used with the first operator: on Table 1's 256×128 box with
shells of H it made the solve stall (944 applications against 436).

Outer shells (forced operators, ``OUTER_*``). The quantile nodes end where the start's mass runs out (u =
2δ(H − min H)/λ² ≈ 3.7 at Table 1), but the forced PDF holds 10-30 times the Boltzmann mass at u = 8-12, most of it
in free play. Its profile there was the slowest error of the solve: after 100 applications the error was 0.053 in
L1, 93 % of it a function of the shells and half of that beyond the last node, and it took 200 applications to fall.
After ``OUTER_BUILD_AT`` applications the coarse operator is built once more, from the iterate then, on the quantile
nodes plus ``outer_nodes`` (every ``OUTER_SPACING`` λ²/(2δ) while ``OUTER_TAIL`` of the mass lies beyond). Built from
the start instead, or without the rescaled correction, these nodes stall the solve. If that operator's residual grows
``OUTER_GIVE_UP``-fold or stalls, the first operator and the best iterate are restored. Only on grids that resolve the
shells (``outer_scale``).

Should the residual stall (no 10 % gain in ``STALL_APPLICATIONS`` applications), the coarse step is dropped for plain
periods of P (``MAX_COARSE_BUILDS`` > 1 would first rebuild the coarse operator from the current iterate).

Measured (``scripts/bench_stationary.py``; the residual counts applications of P including the n of the build):
on Table 1, 256×128, Δt 0.25, the residual reaches 1e-6 after 336 applications, 1e-7 after 424 and 1e-8 after 668;
the earlier cycle (the Galerkin operator rebuilt every cycle, 16 periods of smoothing, memory 15) needed 811 for
1e-6. Rebuilding the operator when the residual has fallen 100-fold did not help (718 for 1e-8): what is left
near 1e-8 are within-shell (phase) errors, which no function of H reaches. The residual
‖P x/Σ(P x)w − x‖₁/‖x‖₁ is always measured, never estimated.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from taichi_gear.density.anderson import Anderson
from taichi_gear.density.autogrid import n_sigma_rule, stationary_sigmas
from taichi_gear.io import atomic_save_npz, read_npz
from taichi_gear.metrics import l1_distance, region_masses
from taichi_gear.model import potential
from taichi_gear.params import ParamError

__all__ = ["unperturbed_energy", "back_period", "averaged_energy", "AVERAGE_PERIODS", "OUTER_AVERAGE_PERIODS", "energy_nodes", "hat_weights",
           "coarse_operators", "coarse_vector", "solve_twolevel", "extend_coarse", "coarse_dominant", "coarse_defect", "restrict_to_hats", "hat_expand", "boltzmann_start", "averaging_model", "outer_nodes", "outer_scale", "N_HATS", "SMOOTH_PERIODS", "ANDERSON_MEMORY", "PRE_SMOOTH_PERIODS",
           "MAX_APPLICATIONS", "CHECKPOINT_NAME"]

N_HATS = 12                 # coarse functions of H (one application of P each per cycle)
SMOOTH_PERIODS = 4          # applications of P per cycle (the first gives the residual; scripts/bench_stationary.py)
ANDERSON_MEMORY = 80        # Anderson history length (0: plain two-level cycles); Table 1 343x147 to 1e-7: 30 -> 692
                            # applications, 50 -> 568, 80 -> 540, 120 -> 520
ANDERSON_BYTES = 256e6      # ... at most this much history (4 vectors per entry): fewer entries on big grids
MAX_COARSE_BUILDS = 1       # builds of the coarse operator; >1: rebuilt from the iterate when the residual stalls
                            # (rebuilding never helped where measured: Table 1 256x128, 718 vs 668 applications
                            # to 1e-8; an under-resolved δ = 3e-3 grid, 3 builds wasted 585 applications)
PLAIN_STALL_APPLICATIONS = 1000   # then plain periods; no 10 % gain in this many applications ends the solve
PRE_SMOOTH_PERIODS = 16     # periods of P before the first coarse step (the start's within-shell error)
AVERAGE_PERIODS = 4         # forced operators: the shells are level sets of H averaged over this many periods of the
                            # deterministic flow (``averaged_energy``). Cold solves to 3e-8, applications with the
                            # average (counted twice: H and 1 are transported) / with H (scripts/bench_stationary.py,
                            # routes twolevel and shells-H): Table 1 556x225 656 / 756, 343x147 540 / 560, 96x64
                            # 180 / 204, but 256x128 456 / 436 (before the outer shells)
OUTER_AVERAGE_PERIODS = 16  # ... this many where the outer build is made (``outer_scale``): in the outer shells
                            # (u = 5-8) H averaged over 4 periods changes by 0.19 λ²/(2δ) per period, over 16 by 0.04;
                            # with 8 or 12 the outer operator stalled (863-891 applications against 441)
OUTER_BUILD_AT = 60         # forced operators: after this many applications the coarse operator is built once
                            # more, from the iterate then, on nodes extended into the outer shells (``outer_nodes``);
                            # built from the start (16 periods in) or after 36 such nodes stalled the solve. Table 1
                            # 556x225, cold to 3e-8, the average counted as 16: 441 applications (44: 437, 80: 457; no outer
                            # build: 652)
OUTER_SPACING = 1.0         # ... a node every this many λ²/(2δ) beyond the last quantile node (556x225: 1.5 -> 495,
                            # 2.0 -> 498 applications)
OUTER_TAIL = 1e-4           # ... while the iterate's mass beyond the node is at least this fraction (1e-5: 418)
OUTER_MIN_RESOLUTION = 0.5  # ... only on grids with at least this fraction of the stationary cells per σ (outer_scale)
OUTER_GIVE_UP = 10.0        # ... and the first operator is restored when the residual exceeds this many times the
                            # residual at the outer build (or stalls)
MAX_APPLICATIONS = 20000    # cap on applications of P
PROGRESS_SECONDS = 5.0      # a progress line on stderr at most this often
CHECKPOINT_SECONDS = 30.0   # the solver state is saved at most this often (and at the end)
CHECKPOINT_NAME = "stationary_checkpoint.npz"
RESTART_GROWTH = 10.0       # Anderson history is dropped when the residual grows by this factor
STALL_APPLICATIONS = 160    # the coarse operator is rebuilt when the best residual has not fallen by STALL_FACTOR
                            # in this many applications (Table 1, 256x128: plateaus of 60 before it falls again)
STALL_FACTOR = 0.9
KEEP_RESIDUAL = 2e-5        # the iterate at which the residual first falls below this is kept: minus the fixed
                            # point it is the solve's slow error (``slow``), a deflation vector for the next solve on
                            # a finer grid on the same box. Table 1, 343x147 warm from its 172x74 half-cells solve:
                            # 638 -> 543 period-equivalents (scripts/bench_stationary.py, nested-deflated); in
                            # scratch runs kept at 1e-4 / 1e-5 / 3e-6 the fine solve took 413 / 393 / 445


def unperturbed_energy(grid, params) -> np.ndarray:
    """H = Φ²/2 + V(Θ) at the grid nodes, (Nθ, NΦ); V of ``model.potential`` (the ε = 0 Boltzmann exponent)."""
    th, ph = grid.mesh()
    return 0.5 * ph**2 + potential(th, params)


def back_period(op, f) -> np.ndarray:
    """f∘Φ⁻¹ at the nodes: one period of the operator's deterministic transport, its growth exp(δΔt) left out, so
    a function of the state (not a density) carried by the flow (``PIOperator.back_period``)."""
    return op.back_period(f)


def averaged_energy(op, H, periods: int = AVERAGE_PERIODS) -> np.ndarray:
    """The slow variable of a forced operator: H averaged along the deterministic flow, (H + Σ_n H∘Φ⁻ⁿ)/(N + 1).

    Φ is the period map of the flow at phase 0 (eq. (10) with λ = 0), so the average over N periods is (a finite
    Birkhoff sum of) an invariant of the forced stroboscopic map, where H is one only for ε = 0: the forcing
    moves the orbits off the level sets of H, most in free play (the forced excursion ε/(2π)² is about a tenth of
    σ_Θ at Table 1). H∘Φ⁻ⁿ is the operator's own transport (``back_period``: the interpolation at the
    pre-images, its growth divided out): N periods cost N·K transports, less than N periods of P. A node
    whose backward orbit leaves the box averages over the part inside (the transported constant 1 counts it) and
    keeps H where less than half of it is inside. Any function of the nodes gives the same fixed point (the
    cycle is a defect correction); this one only changes how fast it is reached (``AVERAGE_PERIODS``).
    """
    f = np.array(H, dtype=np.float64)
    one = np.ones_like(f)
    acc, cnt = f.copy(), one.copy()
    for _ in range(int(periods)):
        f, one = back_period(op, f), back_period(op, one)
        acc += f
        cnt += one
    inside = cnt > 0.5 * (int(periods) + 1)
    return np.where(inside, acc / np.where(inside, cnt, 1.0), H)


def energy_nodes(H, x, n) -> np.ndarray:
    """n energy nodes at the mass quantiles (j + ½)/n of |x| ordered by H (duplicates removed, at least 2)."""
    h = np.asarray(H, dtype=float).ravel()
    order = np.argsort(h, kind="stable")
    m = np.abs(np.asarray(x, dtype=float).ravel()[order])
    cm = np.cumsum(m)
    if cm[-1] <= 0:
        raise ValueError("energy_nodes: the start vector has no mass")
    cm /= cm[-1]
    q = (np.arange(n) + 0.5) / n
    E = np.unique(h[order][np.minimum(np.searchsorted(cm, q), h.size - 1)])
    if len(E) < 2:
        E = np.array([h.min(), h.max()])
    return E


def outer_nodes(H, x, E, scale, spacing=None, tail=None) -> np.ndarray:
    """E extended beyond its last node into the outer shells: nodes every ``spacing`` energy units ``scale``
    (λ²/(2δ), the Boltzmann scale) while the mass of |x| beyond the new node is at least ``tail`` of the total.

    The quantile nodes of ``energy_nodes`` stop where the start's mass runs out (the last near u = 2δ(H − min H)/λ²
    ≈ 3.7 at Table 1); the forced PDF has 10-30 times the Boltzmann mass at u = 8-12 (the outer shells, most of them
    in free play), whose profile is the solve's slowest error with quantile nodes only."""
    spacing = OUTER_SPACING if spacing is None else float(spacing)
    tail = OUTER_TAIL if tail is None else float(tail)
    h = np.asarray(H, dtype=float).ravel()
    m = np.abs(np.asarray(x, dtype=float).ravel())
    total = m.sum()
    nodes = list(np.asarray(E, dtype=float))
    while total > 0:
        e = nodes[-1] + spacing * float(scale)
        if e > h.max() or m[h > e].sum() < tail * total:
            break
        nodes.append(e)
    return np.array(nodes)


def outer_scale(op):
    """λ²/(2δ), the energy unit of ``outer_nodes``, where the operator's grid resolves the outer shells (at least
    ``OUTER_MIN_RESOLUTION`` of ``autogrid.n_sigma_rule`` cells per σ of the ε = 0 PDF on both axes), else None (no
    outer build). Measured on Table 1 boxes: 3.5-3.7 cells per σ_Θ (64×48, 256×128) the outer operator stalled or
    diverged and the solve fell back to the first one (424 -> 602 and 456 -> 465 applications); 16 and 21 cells
    (343×147, 556×225) 540 -> 404 and 652 -> 441."""
    p, g = op.params, op.grid
    st, sp = stationary_sigmas(p)
    if st is None:
        return None
    cells = min(st / g.dtheta, sp / g.dphi)
    if cells < OUTER_MIN_RESOLUTION * n_sigma_rule(p.delta, op.dt):
        return None
    return p.lam**2 / (2.0 * p.delta)


def hat_weights(H, E):
    """Hat functions of H on the nodes E: node i has φ_k = 1 − t, φ_{k+1} = t (constant beyond the end nodes)."""
    k = np.clip(np.searchsorted(E, H) - 1, 0, len(E) - 2)
    t = np.clip((H - E[k]) / (E[k + 1] - E[k]), 0.0, 1.0)
    return k, t


def restrict_to_hats(v, k, t, n) -> np.ndarray:
    """Σ_i φ_I(H_i) v_i for the n hats of ``hat_weights`` (k, t): the coarse (test-function) sums of v."""
    kf, tf, vf = np.ravel(k), np.ravel(t), np.ravel(v)
    return np.bincount(kf, vf * (1.0 - tf), n) + np.bincount(kf + 1, vf * tf, n)


def hat_expand(g, k, t) -> np.ndarray:
    """Σ_J g_J φ_J(H) at the nodes: the function of H with hat coefficients g (``hat_weights`` keeps k <= n − 2)."""
    g = np.asarray(g, dtype=float)
    return g[k] * (1.0 - t) + g[k + 1] * t


def coarse_operators(apply, x, k, t, n):
    """A[I, J] = Σ φ_I (P(x φ_J)), B[I, J] = Σ φ_I φ_J x, the images P(x φ_J) (n, ...) and P x (n applications)."""
    kf, tf = k.ravel(), t.ravel()
    xf = np.asarray(x, dtype=float).ravel()
    A = np.zeros((n, n))
    images = np.empty((n,) + x.shape)
    for J in range(n):
        phi = np.where(k == J, 1.0 - t, 0.0) + np.where(k + 1 == J, t, 0.0)
        z = apply(x * phi)
        images[J] = z
        A[:, J] = restrict_to_hats(z, k, t, n)
    B = np.zeros((n, n))
    np.add.at(B, (kf, kf), xf * (1 - tf) ** 2)
    np.add.at(B, (kf + 1, kf + 1), xf * tf**2)
    np.add.at(B, (kf, kf + 1), xf * tf * (1 - tf))
    np.add.at(B, (kf + 1, kf), xf * tf * (1 - tf))
    return A, B, images, images.sum(axis=0)


def extend_coarse(A, B, images, x, k, t, D, apply, tests=None):
    """The coarse operators with extra trial vectors D (m, ...) beside the n hats (deflation vectors, e.g. a slow
    mode found on a coarser grid) and their test vectors ``tests`` (m, ...; default D itself): Petrov-Galerkin
    blocks Σ s_i P(x φ_J), Σ φ_I P d_j, Σ s_i P d_j and their B counterparts. ``images`` are the P(x φ_J) of
    ``coarse_operators``; m more applications of P."""
    n, m = A.shape[0], len(D)
    Df = np.asarray(D, dtype=float).reshape(m, -1)
    Sf = Df if tests is None else np.asarray(tests, dtype=float).reshape(m, -1)
    PD = np.array([apply(d) for d in np.asarray(D, dtype=float)]).reshape(m, -1)
    Ae, Be = np.zeros((n + m, n + m)), np.zeros((n + m, n + m))
    Ae[:n, :n], Be[:n, :n] = A, B
    for i in range(m):
        Ae[:n, n + i] = restrict_to_hats(PD[i], k, t, n)
        Be[:n, n + i] = restrict_to_hats(Df[i], k, t, n)
        Be[n + i, :n] = restrict_to_hats(Sf[i] * np.ravel(x), k, t, n)
    Ae[n:, :n] = np.einsum("ij,kj->ik", Sf, np.asarray(images).reshape(n, -1))
    Ae[n:, n:] = np.einsum("ij,kj->ik", Sf, PD)
    Be[n:, n:] = np.einsum("ij,kj->ik", Sf, Df)
    return Ae, Be


def coarse_vector(A, B, mu_est):
    """Eigenvector f of A f = μ B f with μ nearest ``mu_est`` (real part), the other eigenvalues by modulus.

    Returns (f, mu, mu2): f real, scaled to mean 1 over the active functions; mu2 the next eigenvalue by modulus.
    """
    n = A.shape[0]
    active = np.diag(B) > 0
    w, V = sla.eig(A[np.ix_(active, active)], B[np.ix_(active, active)])
    ok = np.isfinite(w)
    if not ok.any():
        return np.ones(n), mu_est, None
    j = int(np.argmin(np.where(ok, np.abs(w - mu_est), np.inf)))
    f = np.ones(n)
    v = np.real(V[:, j])
    s = v.mean()
    if s == 0 or not np.all(np.isfinite(v)):
        return np.ones(n), mu_est, None
    f[active] = v / s
    rest = np.sort(np.abs(w[ok & (np.arange(len(w)) != j)]))[::-1]
    mu2 = complex(rest[0]) if len(rest) else None
    return f, complex(w[j]), mu2


def _stalled(hist, since, m) -> bool:
    """True when the best residual of the last m cycles is not STALL_FACTOR below the best since cycle ``since``."""
    return len(hist) - since > m and \
        min(h[1] for h in hist[-m:]) > STALL_FACTOR * min(h[1] for h in hist[since:-m])


def _eta(hist, tol, per_app):
    """Seconds to reach tol from the decay of log(residual) over the last cycles (nan when not decaying)."""
    if len(hist) < 3:
        return float("nan")
    a = np.array([h[0] for h in hist[-6:]], dtype=float)
    r = np.log(np.maximum([h[1] for h in hist[-6:]], 1e-300))
    slope = np.polyfit(a, r, 1)[0]
    if not slope < 0:
        return float("nan")
    return max(0.0, (np.log(tol) - r[-1]) / slope) * per_app


def coarse_dominant(A, B) -> float:
    """The largest real part among the finite generalised eigenvalues of A f = μ B f (the coarse dominant one).

    The coarse defect solve is shifted by it, not by the current mass ratio: a shift at the mass ratio of an iterate
    near a lower eigenvalue is a Rayleigh-quotient iteration and converges to that eigenvector (measured: a 40x24
    Table 1 grid, whose period operator has real eigenvalues 0.99990, 0.99828, 0.99312, ..., converged to the
    third one); a shift at the dominant one drives every other eigenvector away."""
    active = np.diag(B) > 0
    w = sla.eig(A[np.ix_(active, active)], B[np.ix_(active, active)], right=False)
    w = w[np.isfinite(w)]
    return float(np.max(w.real)) if w.size else 1.0


def coarse_defect(A, B, r, mu, one=None):
    """Coarse correction g of the defect-correction cycle: (A − μB) g = −r with Σ_I (B g)_I = 0 (bordered, least
    squares). r is the restricted residual Σ_i φ_I(H_i)(P x − μ x)_i; the border removes the multiple of the coarse
    fixed point (a rescaling of x, which normalisation undoes anyway). r = 0 gives g = 0: the fine fixed point is a
    fixed point of the cycle whatever A and B are (consistency), so A and B may be those of an earlier iterate.
    ``one``: the coefficients of the constant function in the coarse functions (default all ones, as for hats,
    which sum to 1)."""
    n = A.shape[0]
    if one is None:
        col, row = B @ np.ones(n), B.sum(axis=0)
    else:
        c = np.asarray(one, dtype=float)
        col, row = B @ c, c @ B
    M = np.block([[A - mu * B, col[:, None]], [row[None, :], np.zeros((1, 1))]])
    sol = np.linalg.lstsq(M, np.concatenate([-np.asarray(r, dtype=float), [0.0]]), rcond=None)[0]
    return sol[:n]


def solve_twolevel(apply, p0, H, *, weights=1.0, tol=1e-6, n_hats=N_HATS, smooth=SMOOTH_PERIODS,
                   anderson=ANDERSON_MEMORY, pre_smooth=PRE_SMOOTH_PERIODS, max_applications=MAX_APPLICATIONS,
                   progress=True, checkpoint=None, resume=False, fingerprint="", label="stationary", extra=None,
                   extra_tests=None,
                   keep_at=KEEP_RESIDUAL, energy_scale=None, outer_at=None, apply_many=None) -> dict:
    """Fixed point p = P p / Σ(P p)w of a one-period operator by two-level cycles on shells of H (module docstring).

    Parameters
    ----------
    apply : callable, x (shape of p0) -> P x, linear
    apply_many : callable, (x, m) -> P^m x, or None (m calls of ``apply``): the smoothing periods in one call
        (``PIOperator.periods`` keeps the state in Taichi memory between them)
    p0 : start vector (e.g. the ε = 0 Boltzmann PDF exp(−2δH/λ²), the stochastic-averaging warm start)
    H : array of p0's shape, the slow variable (``unperturbed_energy``)
    weights : cell area (scalar or array) for the normalisation Σ p w = 1
    tol : stop when the measured residual ‖P x/Σ(P x)w − x‖₁/‖x‖₁ < tol
    n_hats, smooth, anderson, pre_smooth : coarse functions, applications of P per cycle, Anderson memory, start
        smoothing
    max_applications : cap on applications of P (then status 'not-converged')
    progress : a line on stderr at most every ``PROGRESS_SECONDS`` (cycle, applications, residual, ETA)
    checkpoint : path of the solver-state file (``CHECKPOINT_NAME`` in a run directory) or None
    resume : continue from ``checkpoint`` when it exists (same fingerprint)
    extra : deflation vectors (m, ...) added to the coarse space as trial and test vectors (``extend_coarse``), e.g.
        the ``slow`` of a solve on a coarser grid prolonged to this one; m more applications of P per build
    extra_tests : test vectors (m, ...) of the extra trial vectors (default: ``extra`` itself); e.g. d_j/p_c, the
        vectors divided by a coarse fixed point (functions, as the hats' tests are): see scripts/bench_stationary.py,
        route coarse-deflated
    keep_at : the iterate where the residual first falls below this is kept (None: not kept)
    energy_scale : the unit of H for the outer nodes (λ²/(2δ)); None: no outer build. With it the coarse operator is
        built once more after ``outer_at`` applications, on ``outer_nodes`` (when they add any); should that
        operator stall or its residual grow ``OUTER_GIVE_UP``-fold, the first one and the best iterate are restored

    Returns
    -------
    dict: p, residual, applications, cycles, mu (mass ratio Σ P p/Σ p per period), mu_coarse, mu2_coarse (next
    coarse eigenvalue: the slowest energy transient), history (applications, residual) per cycle, wall_s,
    status ('ok' or 'not-converged'), message, resumed (bool), energy_nodes, coarse_builds, slow (the kept iterate
    minus the returned fixed point, both normalised, scaled to Σ|slow|w = 1; None when none was kept).
    """
    st = _TwoLevel(apply, p0, H, apply_many=apply_many, weights=weights, tol=tol, smooth=smooth, anderson=anderson,
                   max_applications=max_applications, progress=progress, checkpoint=checkpoint,
                   fingerprint=fingerprint, label=label, extra=extra, extra_tests=extra_tests, keep_at=keep_at,
                   energy_scale=energy_scale, outer_at=outer_at)
    if resume and st.ck_path is not None and st.ck_path.exists():
        st.resume()
    else:
        st.start(pre_smooth, n_hats)
    st.prepare()
    while True:
        st.outer_build()
        if not st.measure():
            break                                     # the cap of applications
        st.report()
        if st.res < tol:
            st.status = "ok"
            st.message = f"two-level residual {st.res:.2e} < tol {tol:g} after {st.napp} applications of P"
            break
        verdict = st.on_stall()
        if verdict == "restored":
            continue
        if verdict == "stop":
            break
        st.correct()
        st.checkpoint()
    return st.assemble()


def _deflation(p0, extra, extra_tests, size):
    """(extra, Df, Sf): the deflation vectors (m, ...) without their component along the start, and their trial and
    test rows flattened, (m, size) each ((0, size) without any)."""
    Df = np.zeros((0, size))
    if extra is not None and len(extra):
        # a deflation vector carries no mass: its component along the start is removed (mass is a rescaling, which
        # the border of coarse_defect handles; a prolonged slow error keeps some, 7e-4 of its |mass| from another box)
        x0 = np.asarray(p0, dtype=np.float64) / np.sum(p0)
        extra = np.array([d - np.sum(d) * x0 for d in np.asarray(extra, dtype=float)])
        Df = extra.reshape(len(extra), -1)
        if extra_tests is not None and np.shape(extra_tests) != np.shape(extra):
            raise ValueError(f"extra_tests of shape {np.shape(extra_tests)} and extra of shape {np.shape(extra)} differ")
    Sf = Df if extra_tests is None else np.asarray(extra_tests, dtype=float).reshape(len(Df), -1)
    return extra, Df, Sf


class _TwoLevel:
    """The state of one two-level solve (``solve_twolevel``) and its named steps.

    The state is what a checkpoint keeps: the iterate x, the counters (applications, cycles, coarse builds), the
    energy nodes and the coarse operator (A, B), the first operator while the outer shells' one is in use, the
    Anderson history, the residual history, the best and the kept iterates, the notes. A cycle is ``outer_build``
    (once), ``measure`` (P x, or the build of the coarse operator, and the measured residual), ``report``,
    ``on_stall`` and ``correct`` (coarse correction, smoothing periods, Anderson mixing); ``assemble`` makes the
    result.
    """

    def __init__(self, apply, p0, H, *, apply_many, weights, tol, smooth, anderson, max_applications, progress,
                 checkpoint, fingerprint, label, extra, extra_tests, keep_at, energy_scale, outer_at):
        self.t0 = time.perf_counter()
        self.apply, self.apply_many, self.w, self.tol, self.smooth = apply, apply_many, weights, tol, int(smooth)
        self.max_applications, self.progress, self.label = max_applications, progress, label
        self.fingerprint, self.keep_at, self.energy_scale = fingerprint, keep_at, energy_scale
        self.x = np.array(p0, dtype=np.float64)
        if self.x.shape != np.shape(H):
            raise ValueError(f"p0 of shape {self.x.shape} and H of shape {np.shape(H)} differ")
        self.H, self.Hf = H, np.asarray(H, dtype=float)
        self.napp = self.cycles = self.builds = 0
        self.hist, self.notes = [], []     # (applications, residual) per cycle; what changed on the way
        self.wall_before, self.resumed, self.coarse_on = 0.0, False, True
        self.E = self.A = self.B = None
        self.outer_done = energy_scale is None
        self.outer_at = OUTER_BUILD_AT if outer_at is None else int(outer_at)
        self.first = None                  # (E, A, B) of the first build while the outer one is in use
        self.outer_res = np.inf            # the residual when the outer build was made
        self.best = None                   # (residual, iterate) of the best measured iterate
        self.kept = None                   # the iterate where the residual first fell below keep_at
        self.acc = Anderson(max(min(int(anderson), int(ANDERSON_BYTES // (32 * self.x.size))),
                                 min(int(anderson), 10)))
        self.extra, self.Df, self.Sf = _deflation(p0, extra, extra_tests, self.x.size)
        self.ck_path = Path(checkpoint) if checkpoint is not None else None
        self.res, self.mu, self.mu_c, self.mu2_c, self.shift = float("inf"), 1.0, 1.0, None, None
        self.status, self.message = "not-converged", ""

    def many(self, v, m):
        """P^m v (``apply_many`` where given, else m applications)."""
        if self.apply_many is not None:
            return self.apply_many(v, m) if m > 0 else v
        for _ in range(m):
            v = self.apply(v)
        return v

    def start(self, pre_smooth, n_hats):
        """A fresh start: the normalised start after ``pre_smooth`` periods of P, and its energy nodes."""
        self.x /= np.sum(self.x * self.w)
        self.x = self.many(self.x, int(pre_smooth))
        self.napp += int(pre_smooth)
        self.x /= np.sum(self.x * self.w)
        self.E = energy_nodes(self.H, self.x, n_hats)

    def resume(self):
        """The state from the checkpoint, which must be of a solve with the same fingerprint and deflation vectors."""
        ck_path = self.ck_path
        ck = read_npz(ck_path, "stationary solver state (rerun without --resume to start afresh)")
        if str(ck["fingerprint"]) != self.fingerprint:
            raise ParamError(f"`resume`: the stationary checkpoint {ck_path} is of another solve "
                             f"({str(ck['fingerprint'])}); allowed: the same settings as that run")
        self.x, self.napp, self.cycles = ck["x"].copy(), int(ck["applications"]), int(ck["cycles"])
        self.E, self.wall_before = ck["energy_nodes"].copy(), float(ck["wall_s"])
        self.hist = [tuple(h) for h in ck["history"].tolist()]
        self.coarse_on = bool(ck["coarse_on"])
        self.builds = int(ck["coarse_builds"])
        if ck["coarse_A"].size:
            self.A, self.B = ck["coarse_A"].copy(), ck["coarse_B"].copy()
            if self.A.shape[0] != len(ck["energy_nodes"]) + len(self.Df):
                raise ParamError(f"`resume`: the stationary checkpoint {ck_path} was written with "
                                 f"{self.A.shape[0] - len(ck['energy_nodes'])} deflation vectors, this solve has "
                                 f"{len(self.Df)}; allowed: the same `extra` as that run")
        self.notes = [str(v) for v in ck["notes"]]
        self.outer_done = bool(ck["outer_done"]) if "outer_done" in ck else self.outer_done
        if "first_E" in ck and ck["first_E"].size:
            self.first = (ck["first_E"].copy(), ck["first_A"].copy(), ck["first_B"].copy())
            self.outer_res = float(ck["outer_res"])
        if "best_x" in ck and ck["best_x"].size:
            self.best = (float(ck["best_res"]), ck["best_x"].copy())
        self.acc.X = [v.ravel().copy() for v in ck["anderson_x"]]
        self.acc.F = [v.ravel().copy() for v in ck["anderson_f"]]
        self.acc._sync(ck["anderson_slot"].tolist() if "anderson_slot" in ck else None)
        self.kept = ck["kept"].copy() if "kept" in ck and ck["kept"].size else None
        self.resumed = True

    def prepare(self):
        """The hats of the energy nodes, the spectrum of a resumed coarse operator, the timers."""
        self.set_nodes(self.E)
        self.last_print = self.last_ck = time.perf_counter()
        if self.A is not None:
            self.spectrum(1.0)
        if self.best is None:
            self.best = (np.inf, self.x)
        self.build_at = len(self.hist)     # the cycle from which the stall test counts (reset by a rebuild)

    def set_nodes(self, E):
        self.E = E
        self.k, self.t = hat_weights(self.Hf, E)
        self.n = len(E)

    def spectrum(self, mu_est):
        """The coarse eigenvalues (``coarse_vector``, nearest ``mu_est``) and the shift of the defect solve."""
        _, self.mu_c, self.mu2_c = coarse_vector(self.A, self.B, mu_est)
        self.shift = coarse_dominant(self.A, self.B)

    def outer_build(self):
        """After ``outer_at`` applications, once: the nodes extended into the outer shells (``outer_nodes``) and the
        coarse operator dropped, to be built on them from the iterate then; the first one is kept to fall back on."""
        if self.outer_done or not self.coarse_on or self.A is None or self.napp < self.outer_at:
            return
        self.outer_done = True
        E2 = outer_nodes(self.H, self.x, self.E, self.energy_scale)
        if len(E2) > len(self.E):
            self.first, self.outer_res = (self.E, self.A, self.B), self.res
            self.A = self.B = None
            self.set_nodes(E2)
            self.acc.reset()
            self.notes.append(f"coarse operator rebuilt after {self.napp} applications on {self.n} energy nodes "
                              f"({self.n - len(self.first[0])} in the outer shells)")

    def measure(self) -> bool:
        """P x (or, without a coarse operator, its build: n applications, the sum of the images is P x) and the
        measured residual ‖P x/Σ(P x)w − x‖₁/‖x‖₁; False, with nothing applied, where that would pass the
        cap."""
        build = self.coarse_on and self.A is None
        if self.napp + (self.n if build else 1) > self.max_applications:
            self.message = (f"stopped at the cap of {self.max_applications} applications of P with residual "
                            f"{self.res:.2e} (tol {self.tol:g})")
            return False
        x, w = self.x, self.w
        if build:
            self.A, self.B, images, px = coarse_operators(self.apply, x, self.k, self.t, self.n)
            self.napp += self.n
            if len(self.Df):
                self.A, self.B = extend_coarse(self.A, self.B, images, x, self.k, self.t, self.extra, self.apply,
                                               tests=self.Sf)
                self.napp += len(self.Df)
            del images
            self.builds += 1
            self.spectrum(float(np.sum(px * w) / np.sum(x * w)))
            self.build_at = len(self.hist)
        else:
            px = self.apply(x)
            self.napp += 1
        sx, spx = float(np.sum(x * w)), float(np.sum(px * w))
        self.mu = spx / sx
        self.res = res = float(np.abs(px / spx - x / sx).sum() / np.abs(x / sx).sum())
        self.hist.append((self.napp, res))
        if self.keep_at is not None and self.kept is None and res < self.keep_at:
            self.kept = x / np.sum(x * w)
        if res < self.best[0]:
            self.best = (res, x.copy())
        self.px, self.sx, self.spx = px, sx, spx
        return True

    def report(self):
        """A progress line on stderr at most every ``PROGRESS_SECONDS`` (and at convergence)."""
        now = time.perf_counter()
        if self.progress and (now - self.last_print >= PROGRESS_SECONDS or self.res < self.tol):
            el = self.wall_before + now - self.t0
            eta = _eta(self.hist, self.tol, (now - self.t0) / max(self.napp, 1))
            eta_txt = f"eta {eta:.3g} s" if np.isfinite(eta) else "eta unknown (residual not decreasing)"
            print(f"{self.label}: two-level cycle {self.cycles}, {self.napp} applications of P, residual "
                  f"{self.res:.2e} (target {self.tol:g}), {el:.1f} s elapsed, {eta_txt}", file=sys.stderr, flush=True)
            self.last_print = now

    def on_stall(self):
        """What a stalled residual (or a diverged one, with the outer operator) changes: 'restored' (the first operator
        and the best iterate are back; the cycle starts again), 'stop' (plain periods stalled too) or None (the
        coarse operator dropped, to be rebuilt, or the coarse step off; or nothing)."""
        res, napp, hist = self.res, self.napp, self.hist
        diverged = self.first is not None and res > OUTER_GIVE_UP * self.outer_res
        stalled = _stalled(hist, self.build_at, max(5, -(-STALL_APPLICATIONS // self.smooth)))
        if self.coarse_on and (diverged or stalled):
            self.acc.reset()
            if self.first is not None:
                E, self.A, self.B = self.first    # the outer shells' operator stalled or diverged: back to the first
                self.first = None
                self.x = self.best[1].copy()      # ... and to the best iterate measured
                self.set_nodes(E)
                self.spectrum(1.0)
                self.build_at = len(hist)
                self.notes.append(f"the outer shells' coarse operator {'diverged' if diverged else 'stalled'} at "
                                  f"residual {res:.2e} after {napp} applications; restored the first one and the "
                                  f"best iterate (residual {self.best[0]:.2e})")
                if self.progress:
                    print(f"{self.label}: {self.notes[-1]}", file=sys.stderr, flush=True)
                return "restored"
            elif self.builds < MAX_COARSE_BUILDS:
                self.A = self.B = None            # the coarse operator of an early iterate no longer fits: rebuild it
                self.notes.append(f"the residual stalled at {res:.2e} after {napp} applications; rebuilt the coarse "
                                  f"operator")
            else:
                self.coarse_on = False
                self.build_at = len(hist)
                self.notes.append(f"the coarse step stalled at residual {res:.2e} after {napp} applications; "
                                  f"continued with plain periods of P")
            if self.progress:
                print(f"{self.label}: {self.notes[-1]}", file=sys.stderr, flush=True)
        elif not self.coarse_on and _stalled(hist, self.build_at, max(5, -(-PLAIN_STALL_APPLICATIONS // self.smooth))):
            self.message = (f"stalled at residual {res:.2e} after {napp} applications of P (tol {self.tol:g}): plain "
                            f"periods gain nothing either (a complex dominant eigenvalue, or an under-resolved grid)")
            return "stop"
        return None

    def correct(self):
        """The rest of the cycle from P x: the coarse correction y·(1 + g(H)) (``coarse_defect``; the deflation
        vectors' part added), ``smooth − 1`` more periods of P, Anderson mixing of the cycle map x → x'."""
        x, w, px, sx, spx, k, t, n = self.x, self.w, self.px, self.sx, self.spx, self.k, self.t, self.n
        y = px / spx
        if self.coarse_on and self.A is not None:
            A, B, Df = self.A, self.B, self.Df
            rr = px / sx - self.mu * x / sx
            rc = restrict_to_hats(rr, k, t, n)
            rs = _rescale(B[:n, :n], y, k, t, n) if self.first is not None else 1.0   # outer operator only
            if len(Df):                 # deflation vectors: their test sums, additive correction
                rc = np.concatenate([rc, self.Sf @ rr.ravel()])
                g = coarse_defect(A, B, rc, self.shift, np.r_[np.ones(n), np.zeros(len(Df))])
                y = y * (1.0 + hat_expand(g[:n] * rs, k, t)) + (g[n:] @ Df).reshape(y.shape)
            else:
                g = coarse_defect(A, B, rc, self.shift)
                y = y * (1.0 + hat_expand(g * rs, k, t))
        y /= np.sum(y * w)
        y = self.many(y, self.smooth - 1)
        self.napp += self.smooth - 1
        y /= np.sum(y * w)
        if len(self.hist) >= 2 and self.res > RESTART_GROWTH * min(h[1] for h in self.hist):
            self.acc.reset()
        xn = self.acc(x, y)
        s = np.sum(xn * w)
        self.x = xn / s if np.isfinite(s) and s > 0 else y
        self.cycles += 1

    def checkpoint(self):
        """The state saved, at most every ``CHECKPOINT_SECONDS``."""
        if self.ck_path is not None and time.perf_counter() - self.last_ck >= CHECKPOINT_SECONDS:
            self.save()
            self.last_ck = time.perf_counter()

    def save(self):
        if self.ck_path is None:
            return
        x, acc, first = self.x, self.acc, self.first
        self.ck_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_save_npz(self.ck_path, compress=False, x=x, applications=np.array(self.napp),
                        cycles=np.array(self.cycles), energy_nodes=self.E,
                        wall_s=np.array(self.wall_before + time.perf_counter() - self.t0),
                        history=np.array(self.hist, dtype=float).reshape(-1, 2),
                        fingerprint=np.array(self.fingerprint),
                        anderson_x=np.array(acc.X).reshape(len(acc.X), *x.shape),
                        anderson_f=np.array(acc.F).reshape(len(acc.F), *x.shape),
                        anderson_slot=np.array(acc._slot, dtype=np.int64), coarse_on=np.array(self.coarse_on),
                        coarse_builds=np.array(self.builds), coarse_A=self.A if self.A is not None else np.zeros(0),
                        coarse_B=self.B if self.B is not None else np.zeros(0),
                        notes=np.array(self.notes, dtype=str),
                        kept=self.kept if self.kept is not None else np.zeros(0), outer_done=np.array(self.outer_done),
                        first_E=first[0] if first else np.zeros(0), first_A=first[1] if first else np.zeros(0),
                        first_B=first[2] if first else np.zeros(0), outer_res=np.array(self.outer_res),
                        best_res=np.array(self.best[0]), best_x=self.best[1])

    def assemble(self) -> dict:
        """The result (``solve_twolevel``'s Returns), after the state is saved; a solve that did not converge
        returns its best measured iterate."""
        if self.notes:
            self.message += "; " + "; ".join(self.notes)
        self.save()  # the state to resume from (before the best iterate is picked)
        x, res, w = self.x, self.res, self.w
        if self.status != "ok" and self.best[0] < res:
            x, res = self.best[1], self.best[0]  # the best measured iterate (its residual was measured, not estimated)
            self.message += f"; returned the best iterate, residual {res:.2e}"
        return dict(p=x / np.sum(x * w), residual=res, applications=self.napp, cycles=self.cycles,
                    mu=complex(self.mu), mu_coarse=complex(self.mu_c), mu2_coarse=self.mu2_c,
                    history=np.array(self.hist, dtype=float).reshape(-1, 2),
                    wall_s=self.wall_before + time.perf_counter() - self.t0, status=self.status,
                    message=self.message, resumed=self.resumed, energy_nodes=self.E, coarse_builds=self.builds,
                    slow=_slow(self.kept, x / np.sum(x * w), w))


def _rescale(B, y, k, t, n):
    """Hat coefficients of the coarse solution in units of the current iterate y instead of the built one x_b.

    The coarse model is for perturbations Σ g_J x_b φ_J; applied as y·(1 + Σ g'_J φ_J) with y ≈ x_b·c(H) (the slow
    error is a function of the shells) the coefficients are g'_J = g_J / c_J, c_J = Σ y φ_J / Σ x_b φ_J (B's row sums
    are the latter, since the hats sum to 1). Without it a shell whose mass has grown c-fold since the build is
    corrected c times too much (a period-2 instability of the outer shells). Returns 1/c (1 where undefined)."""
    mb = B.sum(axis=1)
    my = restrict_to_hats(y, k, t, n)
    ok = (mb > 0) & (my > 0)
    return np.where(ok, mb / np.where(ok, my, 1.0), 1.0)



def _slow(kept, p, w):
    """kept − p scaled to Σ|·|w = 1 (None without a kept iterate or when it is the fixed point itself)."""
    if kept is None:
        return None
    d = kept - p
    s = float(np.sum(np.abs(d) * w))
    return d / s if s > 0 and np.isfinite(s) else None


def boltzmann_start(grid, params) -> np.ndarray:
    """exp(−2δ(H − min H)/λ²) on the grid: the exact ε = 0 PDF, the warm start (stochastic averaging in H)."""
    H = unperturbed_energy(grid, params)
    a = 2.0 * params.delta / params.lam**2
    return np.exp(-a * (H - H.min()))



def averaging_model(pdf_mean, grid, params) -> dict:
    """First-order stochastic averaging in energy as a model in its own right, against a PI period-mean PDF.

    Averaged over the fast oscillation, H obeys a 1-D Fokker–Planck equation with drift −δ⟨Φ²⟩_H + λ²/2 and
    diffusion λ²⟨Φ²⟩_H; its stationary density in the phase plane is exp(−2δH/λ²) (``boltzmann_start``). The
    forcing ε cos 2πt is away from the contact resonance and averages out at first order, so the model is the exact
    ε = 0 PDF whatever ε: it costs nothing and misses what the forcing does (resonant layers, impacts). Returns
    mass_upper (P(Θ > β) of the model), error_upper (|model − PI|, P(Θ > β) of ``pdf_mean``), l1 (L1 distance of
    the two PDFs on the grid).
    """
    q = boltzmann_start(grid, params)
    up = region_masses(q, grid.theta, grid.phi, params.beta)["upper"]
    up_pi = region_masses(pdf_mean, grid.theta, grid.phi, params.beta)["upper"]
    return dict(mass_upper=float(up), error_upper=float(abs(up - up_pi)),
                l1=float(l1_distance(q, pdf_mean, grid.theta, grid.phi)["joint"]),
                model="first-order stochastic averaging in H: exp(-2 delta H / lambda^2), forcing averaged out")
