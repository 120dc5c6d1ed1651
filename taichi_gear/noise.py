"""The noise kernel of one PI step: the Gaussian of eq. (18) as discrete weights on the Φ nodes.

The physical kernel λ√Δt of one step is far below one cell (0.002-0.06 cells at the paper's parameters):
weights obtained by integrating the Gaussian over cells are then the identity to machine precision and the
noise is lost entirely (``cell_integrated_weights`` shows it). ``noise_weights`` keeps a Gaussian shape and
solves its width so that the discrete variance is exactly λ²Δt, so the step adds exactly the diffusion
λ²Δt ∂²/∂Φ²/2 of eq. (11).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Eq. (18).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_gear.params import ParamError

__all__ = ["NoiseKernel", "noise_weights", "cell_integrated_weights", "noise_leak", "NOISE_SIGMAS"]

NOISE_SIGMAS = 6.0             # noise weights kept out to this many widths s (at least k = ±1)
NOISE_BISECT_ITERS = 200       # bisection steps on log s (converges to adjacent floats well before)


@dataclass(frozen=True)
class NoiseKernel:
    """Discrete noise kernel on the Φ nodes: ``weights`` (2K + 1,) for offsets k = −K..K cells.

    ``width`` is the solved shape width s (in cells), ``var`` the target variance λ²Δt, ``h`` the cell.
    """

    weights: np.ndarray
    width: float
    var: float
    h: float

    @property
    def half_width(self) -> int:
        return (len(self.weights) - 1) // 2

    def variance(self) -> float:
        """Σ g_k (k h)², equal to ``var`` by construction."""
        k = np.arange(-self.half_width, self.half_width + 1)
        return float(np.sum(self.weights * (k * self.h) ** 2))


def _shape_variance(s, K):
    """Variance (cells²) and weights of the normalised exp(−k²/(2s²)), k = −K..K."""
    k = np.arange(-K, K + 1, dtype=np.float64)
    e = np.exp(-0.5 * (k / s) ** 2)
    g = e / e.sum()
    return float(np.sum(g * k * k)), g


def _solve_width(target, K):
    """Width s (cells) with Σ g_k k² = target on k = −K..K (bisection on log s, to adjacent floats)."""
    lo, hi = 1e-3, 1.0
    while _shape_variance(hi, K)[0] < target:
        hi *= 2.0
        if hi > 1e8:
            raise ParamError(f"noise variance {target} cells² cannot be reached with {2 * K + 1} weights")
    for _ in range(NOISE_BISECT_ITERS):
        mid = math.sqrt(lo * hi)
        if not lo < mid < hi:
            break
        if _shape_variance(mid, K)[0] < target:
            lo = mid
        else:
            hi = mid
    vlo, vhi = _shape_variance(lo, K)[0], _shape_variance(hi, K)[0]
    return lo if abs(vlo - target) <= abs(vhi - target) else hi


def noise_weights(var: float, h: float, sigmas: float = NOISE_SIGMAS) -> NoiseKernel:
    """Noise weights g_k ∝ exp(−(k h)²/(2 s²)), k = −K..K, Σ g_k = 1 and Σ g_k (k h)² = var exactly.

    Parameters
    ----------
    var : float
        Variance λ²Δt of the Φ increment of one step (eq. 18); 0 gives the identity [1].
    h : float
        Cell width hΦ.
    sigmas : float
        K = max(1, ceil(sigmas · s / h)).

    Notes
    -----
    The width s is solved (bisection on log s) for the given K, then K is recomputed from s until it
    is stable. For a sub-cell kernel (√var ≪ h) the result is [a, 1 − 2a, a] with a = var/(2h²) up to
    terms e^{−2h²/s²} ≈ a⁴.
    """
    if not (math.isfinite(var) and var >= 0) or not (math.isfinite(h) and h > 0):
        raise ParamError(f"noise variance {var} and cell {h}: allowed var >= 0, h > 0, finite")
    if var == 0:
        return NoiseKernel(weights=np.array([1.0]), width=0.0, var=0.0, h=h)
    target = var / h**2
    # first guess of s (cells): the 3-point form for sub-cell kernels, √target for wide ones
    s = math.sqrt(target) if target > 0.25 else 1.0 / math.sqrt(2.0 * math.log(2.0 / target))
    K = max(1, math.ceil(sigmas * s))
    for _ in range(20):
        s = _solve_width(target, K)
        K_new = max(1, math.ceil(sigmas * s))
        if K_new <= K:
            break
        K = K_new
    _, g = _shape_variance(s, K)
    return NoiseKernel(weights=g, width=s, var=var, h=h)


def cell_integrated_weights(var: float, h: float, K: int | None = None) -> np.ndarray:
    """Weights of N(0, var) integrated over the cells [(k − ½)h, (k + ½)h], k = −K..K (NOT used).

    For a sub-cell kernel they are [0, 1, 0] to machine precision: the physical noise is lost. Kept to
    document (and test) why ``noise_weights`` matches the variance instead.
    """
    from scipy.special import ndtr  # lazy: scipy.special (~0.07 s)
    sd = math.sqrt(var)
    if K is None:
        K = max(1, math.ceil(NOISE_SIGMAS * sd / h))
    k = np.arange(-K, K + 1)
    g = ndtr((k + 0.5) * h / sd) - ndtr((k - 0.5) * h / sd)
    return g / g.sum()


def noise_leak(n_phi, g):
    """Fraction of the mass at each Φ column that the noise kernel g carries off the grid, shape (NΦ,)."""
    K = (len(g) - 1) // 2
    j = np.arange(n_phi)
    leak = np.zeros(n_phi)
    for k in range(-K, K + 1):
        leak += np.where((j + k < 0) | (j + k >= n_phi), g[k + K], 0.0)
    return leak

