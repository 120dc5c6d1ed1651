"""Type-II Anderson mixing of a fixed-point map x -> g(x): the acceleration of the two-level cycle
(``aggregation.solve_twolevel``), whose checkpoint keeps the history and the ring's row order."""
from __future__ import annotations

import numpy as np

__all__ = ["Anderson", "GRAM_RCOND"]

GRAM_RCOND = 1e-13  # relative cut of the Gram matrix's pseudo-inverse (singular values of ΔF ~3e-7)


class Anderson:
    """Type-II Anderson mixing of a fixed-point map x -> g(x) on flattened vectors.

    The least-squares problem min ‖f − ΔF γ‖ is solved through the m×m Gram matrix ΔFᵀΔF, kept up to date one
    column per call, with a pseudo-inverse cut at ``GRAM_RCOND``: ``np.linalg.lstsq`` on the N×m matrix took 45 ms
    per call at 256×128 and m = 30 (3.5 periods of P). The sums are einsum's, not BLAS's (BLAS right after Taichi
    kernels took 18 ms per call for m = 80, thread contention, against 1 ms idle). Each Gram entry is one row's dot
    product, which does not depend on the other rows; the mixed vector x + f − Σ γ_i (ΔX_i + ΔF_i) is one einsum
    over the ring's rows in their storage order (4.8 ms against 8.4 ms for a loop in logical order, 556×225,
    m = 64). X and F (the last m + 1 iterates and residuals) and the ring's row order are the state a checkpoint
    keeps; the rows and the Gram matrix are rebuilt from them with the same sums, so a resumed solve has the
    same bits.
    """

    def __init__(self, m):
        self.m = int(m)
        self.reset()

    def reset(self):
        self.X, self.F = [], []
        self._DF = self._DXF = None    # (m, N) ring buffers: rows ΔF_i and ΔX_i + ΔF_i
        self._slot = []                # their rows in logical order, oldest first
        self._G = np.zeros((0, 0))

    def _rows(self, size):
        if self._DF is None or self._DF.shape[1] != size:
            self._DF = np.empty((self.m, size))
            self._DXF = np.empty((self.m, size))
            self._slot = []
            self._G = np.zeros((0, 0))

    def _push(self, dx, df):
        self._rows(df.size)
        if len(self._slot) == self.m:                   # the oldest difference's row is reused
            r = self._slot.pop(0)
            self._G = self._G[1:, 1:]
        else:
            r = len(self._slot)
        np.copyto(self._DF[r], df)
        np.add(dx, df, out=self._DXF[r])
        self._slot.append(r)
        n = len(self._slot)
        col = np.einsum("ij,j->i", self._DF[:n], df)[self._slot]     # rows 0..n-1 are the ones in use
        G = np.empty((n, n))
        G[:n - 1, :n - 1] = self._G
        G[:, n - 1] = col
        G[n - 1, :] = col
        self._G = G

    def _sync(self, slot=None):
        """Rebuild the rows (at the storage rows ``slot``, in logical order; default 0, 1, ...) and the Gram matrix
        from X and F (after a resume), with the same dot products."""
        X, F = self.X, self.F
        self.reset()
        self.X, self.F = X, F
        n = len(X) - 1
        if n < 1:
            return
        slot = list(range(n)) if slot is None or len(slot) != n else [int(r) for r in slot]
        self._rows(X[0].size)
        for i, r in enumerate(slot):
            np.subtract(F[i + 1], F[i], out=self._DF[r])
            np.add(X[i + 1] - X[i], self._DF[r], out=self._DXF[r])
        self._slot = slot
        G = np.empty((n, n))
        for j, r in enumerate(slot):           # column j as _push computed it when row j was the newest
            col = np.einsum("ij,j->i", self._DF[:max(slot[:j + 1]) + 1], self._DF[r])
            G[:j + 1, j] = col[slot[:j + 1]]
            G[j, :j + 1] = G[:j + 1, j]
        self._G = G

    def __call__(self, x, gx):
        if self.m <= 0:
            return gx
        fx = (gx - x).ravel()
        if len(self._slot) != max(len(self.F) - 1, 0):
            self._sync()
        self.X.append(x.ravel().copy())
        self.F.append(fx)
        if len(self.X) > self.m + 1:
            self.X.pop(0)
            self.F.pop(0)
        if len(self.X) < 2:
            return gx
        self._push(self.X[-1] - self.X[-2], self.F[-1] - self.F[-2])
        n = len(self._slot)
        rhs = np.einsum("ij,j->i", self._DF[:n], fx)[self._slot]
        gam = np.linalg.lstsq(self._G, rhs, rcond=GRAM_RCOND)[0]
        gs = np.empty(n)
        gs[self._slot] = gam                           # the coefficients in the rows' storage order
        out = x.ravel() + fx
        out -= np.einsum("i,ij->j", gs, self._DXF[:n])
        return out.reshape(x.shape)
