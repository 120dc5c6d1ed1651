"""Restarted Arnoldi whose whole state can be saved: checkpoints and bit-identical resume of the stationary solve.

The stationary periodic PDF is the dominant eigenvector of the one-period PI operator P = S_K ⋯ S_1 (eqs. (12)-(18)
applied over one forcing period). ``stationary.dominant_eigenpair`` finds it with ARPACK's implicitly restarted
Arnoldi (dnaupd/dneupd) in reverse communication: ARPACK asks for y = P x, the caller computes it, ARPACK goes on.
In recent SciPy, ARPACK is a C translation whose every saved variable lives in a dictionary next to the work arrays
(``resid``, ``v``, ``ipntr``, ``workd``, ``workl``), so between two requests the solver state is plain data. This
module drives that loop itself (as ``scipy.sparse.linalg.eigs`` does), saves the state every
``CHECKPOINT_SECONDS`` and at the end, and restores it on resume: a resumed solve repeats exactly the products of
an uninterrupted one and returns the same bits (the PI operator is deterministic).

The driver class is SciPy's private ``_UnsymmetricArpackParams``. When a SciPy without it (or with a different
state layout) is installed, ``available()`` is False and the caller falls back to ``eigs`` without checkpoints.

References
----------
Lehoucq, R. B., Sorensen, D. C., Yang, C. (1998). ARPACK Users' Guide. SIAM.
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from taichi_gear.io import atomic_save_npz, read_npz
from taichi_gear.params import ParamError

__all__ = ["ResumableArnoldi", "available", "CHECKPOINT_SECONDS", "STATE_ARRAYS"]

CHECKPOINT_SECONDS = 60.0     # the solver state is saved at most this often (and when it converges)
STATE_ARRAYS = ("resid", "v", "ipntr", "workd", "workl")
RNG_SEED = 0                  # ARPACK asks for a random vector only after a breakdown; seeded for reproducibility


def _driver_class():
    try:
        from scipy.sparse.linalg._eigen.arpack.arpack import _UnsymmetricArpackParams  # lazy: scipy.sparse
    except ImportError:  # pragma: no cover - depends on the SciPy version
        return None
    return _UnsymmetricArpackParams


def available() -> bool:
    """True when this SciPy's ARPACK keeps its whole state in data that can be saved (its C translation)."""
    cls = _driver_class()
    if cls is None:
        return False
    try:
        probe = cls(6, 1, "d", lambda x: x, 1, None, None, None, 4, np.ones(6), 10, "LM", 0.0,
                    np.random.default_rng(RNG_SEED))
    except Exception:  # pragma: no cover
        return False
    d = getattr(probe, "arpack_dict", None)
    return isinstance(d, dict) and {"aitr_j", "aup2_iter", "getv0_iter"} <= set(d) and \
        all(hasattr(probe, a) for a in STATE_ARRAYS)


class ResumableArnoldi:
    """ARPACK's dnaupd on ``matvec`` (R^n -> R^n) for the k eigenvalues of largest modulus, with saved state.

    Parameters
    ----------
    matvec : callable, x (n,) -> A x (n,)
    n, k, ncv, tol, maxiter : as ``scipy.sparse.linalg.eigs`` (which='LM')
    v0 : (n,) start vector
    checkpoint : path of the state file (npz) or None
    fingerprint : text that identifies the solve (settings); a checkpoint with another one is refused
    checkpoint_seconds : save at most this often (None: ``CHECKPOINT_SECONDS``; 0: after every product)
    """

    def __init__(self, matvec, n, *, k, ncv, v0, tol, maxiter, checkpoint=None, fingerprint="",
                 checkpoint_seconds=None):
        cls = _driver_class()
        if cls is None:  # pragma: no cover
            raise RuntimeError("this SciPy has no resumable ARPACK driver")
        self.n, self.k = int(n), int(k)
        self.applications = 0
        self._matvec = matvec
        self._p = cls(self.n, self.k, "d", self._counted, 1, None, None, None, int(ncv),
                      np.asarray(v0, dtype=np.float64), int(maxiter), "LM", float(tol),
                      np.random.default_rng(RNG_SEED))
        self.checkpoint = Path(checkpoint) if checkpoint is not None else None
        self.fingerprint = str(fingerprint)
        self.every = float(CHECKPOINT_SECONDS if checkpoint_seconds is None else checkpoint_seconds)
        self.resumed_from = None      # applications done before this process (a resumed solve)
        self.saved = 0                # checkpoints written

    def _counted(self, x):
        self.applications += 1
        return self._matvec(x)

    # ---- state ----------------------------------------------------------------------------------------
    def state(self) -> dict:
        """The solver state as arrays (``STATE_ARRAYS``) and one JSON text (dictionary, counters, RNG)."""
        p = self._p
        meta = dict(arpack_dict=p.arpack_dict, converged=bool(p.converged), applications=self.applications,
                    rng=p.rng.bit_generator.state, fingerprint=self.fingerprint, n=self.n, k=self.k)
        arrays = {a: np.array(getattr(p, a), copy=True) for a in STATE_ARRAYS}
        return dict(arrays, __state__=np.array(json.dumps(meta, default=_py)))

    def save(self):
        if self.checkpoint is None:
            return
        self.checkpoint.parent.mkdir(parents=True, exist_ok=True)
        atomic_save_npz(self.checkpoint, compress=False, **self.state())   # the Krylov basis does not compress
        self.saved += 1

    def load(self):
        """Restore the state from ``checkpoint``; ParamError if it belongs to another solve."""
        f = read_npz(self.checkpoint, "Arnoldi state (rerun without --resume to start afresh)")
        meta = json.loads(str(f["__state__"]))
        arrays = {a: f[a] for a in STATE_ARRAYS}
        if meta.get("fingerprint") != self.fingerprint or meta.get("n") != self.n or meta.get("k") != self.k:
            raise ParamError(f"`resume`: the Arnoldi checkpoint {self.checkpoint} is of another solve; allowed: the "
                             f"same settings as that run (saved: {meta.get('fingerprint')})")
        p = self._p
        for a in STATE_ARRAYS:
            target = getattr(p, a)
            if target.shape != arrays[a].shape:
                raise ParamError(f"`resume`: the Arnoldi checkpoint {self.checkpoint} has {a} of shape "
                                 f"{arrays[a].shape}, this solve needs {target.shape}")
            target[...] = arrays[a]
        p.arpack_dict.clear()
        p.arpack_dict.update(meta["arpack_dict"])
        p.converged = bool(meta["converged"])
        p.rng.bit_generator.state = meta["rng"]
        self.applications = int(meta["applications"])
        self.resumed_from = self.applications

    # ---- the loop -------------------------------------------------------------------------------------
    @property
    def restarts(self) -> int:
        """Arnoldi restarts done so far (ARPACK's iteration counter)."""
        return int(self._p.arpack_dict.get("aup2_iter", self._p.arpack_dict.get("iter", 0)))

    @property
    def n_converged(self) -> int:
        """Ritz values ARPACK counted as converged at its last restart."""
        return int(self._p.arpack_dict.get("aup2_numcnv", self._p.arpack_dict.get("nconv", 0)))

    def run(self, resume: bool = False, on_progress=None, progress_seconds: float = 5.0):
        """Iterate to convergence; returns (eigenvalues, eigenvectors) as ``eigs``. ``ArpackNoConvergence``
        propagates as from ``eigs`` (with the partial results). ``on_progress(self)`` is called at most every
        ``progress_seconds``."""
        if resume and self.checkpoint is not None and self.checkpoint.exists():
            self.load()
        last = last_say = time.perf_counter()
        p = self._p
        while not p.converged:
            p.iterate()
            now = time.perf_counter()
            if self.checkpoint is not None and now - last >= self.every:
                self.save()
                last = time.perf_counter()
            if on_progress is not None and now - last_say >= progress_seconds:
                on_progress(self)
                last_say = now
        if self.checkpoint is not None:
            self.save()
        return p.extract(True)


def _py(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o)} is not JSON serialisable")
