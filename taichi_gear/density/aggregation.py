"""Two-level solver for the stationary periodic PDF p = P p on energy shells (aggregation / Galerkin coarse space).

P is the one-period path-integration operator (the K steps of eqs. (12)-(18)). Its slowest transients are
energy-diffusion modes (1 − μ ≈ nδ per period): within a period the lightly damped oscillation carries mass
around a level set of the unperturbed energy

    H(Θ, Φ) = Φ²/2 + V(Θ),   V(Θ) = κ·max(|Θ| − β, 0)² − 4πδΘ      (eq. (11) with ε = λ = 0; V convex)

many times, while the noise and the damping move it across level sets only slowly. A coarse space of functions
of H removes those modes; the within-shell (phase) errors are left to the smoother, plain periods of P.

One cycle from the current iterate x (Σ x·w = 1):

1. Coarse space: hat functions φ_J(H) on energy nodes E_1 < ... < E_n (placed at mass quantiles of the start),
   a partition of unity. Trial functions x·φ_J, test functions φ_I:
       A[I, J] = Σ_i φ_I(H_i) (P(x φ_J))_i,      B[I, J] = Σ_i φ_I(H_i) φ_J(H_i) x_i
   (one application of P per hat). Σ_J P(x φ_J) = P x gives the residual of x for free.
2. Coarse solve: A f = μ B f, the eigenvector f whose eigenvalue is nearest the mass ratio Σ P x / Σ x.
   The fixed point is a fixed point of the cycle: for x = p, f = 1 (consistency).
3. Correction and smoothing: x' = P(x·f) = Σ_J f_J P(x φ_J) (already computed), then ``smooth − 1`` more periods.
4. Anderson acceleration (type II, memory m) of the cycle map x → x'.

Measured on Table 1 (see ``scripts/bench_stationary.py``): the coarse correction removes an energy-profile error in
one cycle, but the within-shell error of the iterate biases the coarse operator (its spectral gap is ~δ per
period), so the cycle converges linearly; it reaches the landscape metrics (P(Θ > β)) to ~1e-3 quickly and a
residual of 1e-10 slowly. The residual ‖P x/Σ(P x)w − x‖₁/‖x‖₁ is always measured, never estimated.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["unperturbed_energy", "energy_nodes", "hat_weights", "coarse_operators", "coarse_vector",
           "solve_twolevel", "boltzmann_start", "N_HATS", "SMOOTH_PERIODS", "ANDERSON_MEMORY", "PRE_SMOOTH_PERIODS",
           "MAX_APPLICATIONS", "CHECKPOINT_NAME"]

N_HATS = 12                 # coarse functions of H (one application of P each per cycle)
SMOOTH_PERIODS = 16         # periods of P per cycle (the first comes with the coarse step)
ANDERSON_MEMORY = 15        # Anderson history length (0: plain two-level cycles); 5 -> 15 halved the cycles
PRE_SMOOTH_PERIODS = 16     # periods of P before the first coarse step (the start's within-shell error)
MAX_APPLICATIONS = 20000    # cap on applications of P
PROGRESS_SECONDS = 5.0      # a progress line on stderr at most this often
CHECKPOINT_SECONDS = 30.0   # the solver state is saved at most this often (and at the end)
CHECKPOINT_NAME = "stationary_checkpoint.npz"
RESTART_GROWTH = 10.0       # Anderson history is dropped when the residual grows by this factor
STALL_CYCLES = 5            # the coarse step is dropped when the best residual has not fallen by STALL_FACTOR
STALL_FACTOR = 0.9          # in this many cycles (a spurious fixed point of the cycle; plain periods follow)


def unperturbed_energy(grid, params) -> np.ndarray:
    """H = Φ²/2 + V(Θ) at the grid nodes, (Nθ, NΦ); V of ``model.potential`` (the ε = 0 Boltzmann exponent)."""
    from taichi_gear.model import potential
    th, ph = grid.mesh()
    return 0.5 * ph**2 + potential(th, params)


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


def hat_weights(H, E):
    """Hat functions of H on the nodes E: node i has φ_k = 1 − t, φ_{k+1} = t (constant beyond the end nodes)."""
    k = np.clip(np.searchsorted(E, H) - 1, 0, len(E) - 2)
    t = np.clip((H - E[k]) / (E[k + 1] - E[k]), 0.0, 1.0)
    return k, t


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
        zf = z.ravel()
        A[:, J] = np.bincount(kf, zf * (1.0 - tf), n) + np.bincount(kf + 1, zf * tf, n)
    B = np.zeros((n, n))
    np.add.at(B, (kf, kf), xf * (1 - tf) ** 2)
    np.add.at(B, (kf + 1, kf + 1), xf * tf**2)
    np.add.at(B, (kf, kf + 1), xf * tf * (1 - tf))
    np.add.at(B, (kf + 1, kf), xf * tf * (1 - tf))
    return A, B, images, images.sum(axis=0)


def coarse_vector(A, B, mu_est):
    """Eigenvector f of A f = μ B f with μ nearest ``mu_est`` (real part), the other eigenvalues by modulus.

    Returns (f, mu, mu2): f real, scaled to mean 1 over the active functions; mu2 the next eigenvalue by modulus.
    """
    import scipy.linalg as sla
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


class _Anderson:
    """Type-II Anderson mixing of a fixed-point map x -> g(x) on flattened vectors."""

    def __init__(self, m):
        self.m, self.X, self.F = int(m), [], []

    def reset(self):
        self.X, self.F = [], []

    def __call__(self, x, gx):
        if self.m <= 0:
            return gx
        fx = (gx - x).ravel()
        self.X.append(x.ravel().copy())
        self.F.append(fx)
        if len(self.X) > self.m + 1:
            self.X.pop(0)
            self.F.pop(0)
        if len(self.X) < 2:
            return gx
        dF = np.array([self.F[i + 1] - self.F[i] for i in range(len(self.F) - 1)]).T
        dX = np.array([self.X[i + 1] - self.X[i] for i in range(len(self.X) - 1)]).T
        gam = np.linalg.lstsq(dF, fx, rcond=None)[0]
        return (x.ravel() + fx - (dX + dF) @ gam).reshape(x.shape)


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


def solve_twolevel(apply, p0, H, *, weights=1.0, tol=1e-6, n_hats=N_HATS, smooth=SMOOTH_PERIODS,
                   anderson=ANDERSON_MEMORY, pre_smooth=PRE_SMOOTH_PERIODS, max_applications=MAX_APPLICATIONS,
                   progress=True, checkpoint=None, resume=False, fingerprint="", label="stationary") -> dict:
    """Fixed point p = P p / Σ(P p)w of a one-period operator by two-level cycles on shells of H (module docstring).

    Parameters
    ----------
    apply : callable, x (shape of p0) -> P x, linear
    p0 : start vector (e.g. the ε = 0 Boltzmann PDF exp(−2δH/λ²), the stochastic-averaging warm start)
    H : array of p0's shape, the slow variable (``unperturbed_energy``)
    weights : cell area (scalar or array) for the normalisation Σ p w = 1
    tol : stop when the measured residual ‖P x/Σ(P x)w − x‖₁/‖x‖₁ < tol
    n_hats, smooth, anderson, pre_smooth : coarse functions, periods per cycle, Anderson memory, start smoothing
    max_applications : cap on applications of P (then status 'not-converged')
    progress : a line on stderr at most every ``PROGRESS_SECONDS`` (cycle, applications, residual, ETA)
    checkpoint : path of the solver-state file (``CHECKPOINT_NAME`` in a run directory) or None
    resume : continue from ``checkpoint`` when it exists (same fingerprint)

    Returns
    -------
    dict: p, residual, applications, cycles, mu (mass ratio Σ P p/Σ p per period), mu_coarse, mu2_coarse (next
    coarse eigenvalue: the slowest energy transient), history (applications, residual) per cycle, wall_s,
    status ('ok' or 'not-converged'), message, resumed (bool), energy_nodes.
    """
    t0 = time.perf_counter()
    w = weights
    x = np.array(p0, dtype=np.float64)
    if x.shape != np.shape(H):
        raise ValueError(f"p0 of shape {x.shape} and H of shape {np.shape(H)} differ")
    napp = 0
    cycles = 0
    hist = []
    wall_before = 0.0
    resumed = False
    E = None
    coarse_on = True
    notes = []
    acc = _Anderson(anderson)
    ck_path = Path(checkpoint) if checkpoint is not None else None
    if resume and ck_path is not None and ck_path.exists():
        with np.load(ck_path, allow_pickle=False) as f:
            ck = {k: f[k] for k in f.files}
        if str(ck["fingerprint"]) != fingerprint:
            from taichi_gear.params import ParamError
            raise ParamError(f"`resume`: the stationary checkpoint {ck_path} is of another solve "
                             f"({str(ck['fingerprint'])}); allowed: the same settings as that run")
        x, napp, cycles = ck["x"].copy(), int(ck["applications"]), int(ck["cycles"])
        E, wall_before = ck["energy_nodes"].copy(), float(ck["wall_s"])
        hist = [tuple(h) for h in ck["history"].tolist()]
        coarse_on = bool(ck["coarse_on"])
        notes = [str(v) for v in ck["notes"]]
        acc.X = [v.ravel().copy() for v in ck["anderson_x"]]
        acc.F = [v.ravel().copy() for v in ck["anderson_f"]]
        resumed = True
    else:
        x /= np.sum(x * w)
        for _ in range(int(pre_smooth)):
            x = apply(x)
            napp += 1
            x /= np.sum(x * w)
        E = energy_nodes(H, x, n_hats)
    k, t = hat_weights(np.asarray(H, dtype=float), E)
    n = len(E)
    last_print = last_ck = time.perf_counter()
    res = float("inf")
    mu = mu_c = 1.0
    mu2_c = None
    best = (np.inf, x)

    def save():
        if ck_path is None:
            return
        from taichi_gear.io import atomic_save_npz
        ck_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_save_npz(ck_path, x=x, applications=np.array(napp), cycles=np.array(cycles), energy_nodes=E,
                        wall_s=np.array(wall_before + time.perf_counter() - t0),
                        history=np.array(hist, dtype=float).reshape(-1, 2), fingerprint=np.array(fingerprint),
                        anderson_x=np.array(acc.X).reshape(len(acc.X), *x.shape),
                        anderson_f=np.array(acc.F).reshape(len(acc.F), *x.shape), coarse_on=np.array(coarse_on),
                        notes=np.array(notes, dtype=str))

    status, message = "not-converged", ""
    while True:
        if napp + (n if coarse_on else 1) > max_applications:
            message = (f"stopped at the cap of {max_applications} applications of P with residual {res:.2e} "
                       f"(tol {tol:g})")
            break
        if coarse_on:
            A, B, images, px = coarse_operators(apply, x, k, t, n)
            napp += n
        else:
            px = apply(x)
            napp += 1
        sx, spx = float(np.sum(x * w)), float(np.sum(px * w))
        mu = spx / sx
        res = float(np.abs(px / spx - x / sx).sum() / np.abs(x / sx).sum())
        hist.append((napp, res))
        if res < best[0]:
            best = (res, x.copy())
        now = time.perf_counter()
        if progress and (now - last_print >= PROGRESS_SECONDS or res < tol):
            el = wall_before + now - t0
            eta = _eta(hist, tol, (now - t0) / max(napp, 1))
            eta_txt = f"eta {eta:.3g} s" if np.isfinite(eta) else "eta unknown (residual not decreasing)"
            print(f"{label}: two-level cycle {cycles}, {napp} applications of P, residual {res:.2e} (target "
                  f"{tol:g}), {el:.1f} s elapsed, {eta_txt}", file=sys.stderr, flush=True)
            last_print = now
        if res < tol:
            status, message = "ok", f"two-level residual {res:.2e} < tol {tol:g} after {napp} applications of P"
            break
        if coarse_on and len(hist) > STALL_CYCLES and \
                min(h[1] for h in hist[-STALL_CYCLES:]) > STALL_FACTOR * min(h[1] for h in hist[:-STALL_CYCLES]):
            coarse_on = False
            acc.reset()
            notes.append(f"the coarse step stalled at residual {res:.2e} after {napp} applications; continued "
                         f"with plain periods of P")
            if progress:
                print(f"{label}: {notes[-1]}", file=sys.stderr, flush=True)
        if coarse_on:
            f, mu_c, mu2_c = coarse_vector(A, B, mu)
            y = np.tensordot(f, images, axes=1)
        else:
            y = px
        y /= np.sum(y * w)
        for _ in range(int(smooth) - 1):
            y = apply(y)
            napp += 1
            y /= np.sum(y * w)
        if len(hist) >= 2 and res > RESTART_GROWTH * min(h[1] for h in hist):
            acc.reset()
        xn = acc(x, y)
        s = np.sum(xn * w)
        x = xn / s if np.isfinite(s) and s > 0 else y
        cycles += 1
        if ck_path is not None and time.perf_counter() - last_ck >= CHECKPOINT_SECONDS:
            save()
            last_ck = time.perf_counter()
    if notes:
        message += "; " + "; ".join(notes)
    save()  # the state to resume from (before the best iterate is picked)
    if status != "ok" and best[0] < res:
        x, res = best[1], best[0]  # the best measured iterate (its residual was measured, not estimated)
        message += f"; returned the best iterate, residual {res:.2e}"
    return dict(p=x / np.sum(x * w), residual=res, applications=napp, cycles=cycles, mu=complex(mu),
                mu_coarse=complex(mu_c), mu2_coarse=mu2_c, history=np.array(hist, dtype=float).reshape(-1, 2),
                wall_s=wall_before + time.perf_counter() - t0, status=status, message=message, resumed=resumed,
                energy_nodes=E)


def boltzmann_start(grid, params) -> np.ndarray:
    """exp(−2δ(H − min H)/λ²) on the grid: the exact ε = 0 PDF, the warm start (stochastic averaging in H)."""
    H = unperturbed_energy(grid, params)
    a = 2.0 * params.delta / params.lam**2
    return np.exp(-a * (H - H.min()))

