"""The resumable Arnoldi driver (``density.arnoldi``): same bits as ``scipy.sparse.linalg.eigs``, and a solve
interrupted at any product and resumed from its saved state returns the same bits as an uninterrupted one, from
the driver up to ``pi --stationary`` (``run_stationary_checked``)."""
import numpy as np
import pytest
from scipy.sparse.linalg import LinearOperator, eigs

from taichi_gear.density import arnoldi
from taichi_gear.params import ParamError

pytestmark = pytest.mark.skipif(not arnoldi.available(), reason="this SciPy has no resumable ARPACK state")


class Crash(Exception):
    pass


def _stochastic(n=240, seed=3):
    a = np.random.default_rng(seed).random((n, n))
    return a / a.sum(axis=0)


def _crash_after(apply, n_ok):
    calls = [0]

    def f(x):
        calls[0] += 1
        if calls[0] > n_ok:
            raise Crash
        return apply(x)
    return f


def test_driver_gives_the_bits_of_eigs():
    A = _stochastic()
    n = A.shape[0]
    kw = dict(k=3, ncv=20, tol=1e-12, maxiter=300)
    ref_vals, ref_vecs = eigs(LinearOperator((n, n), matvec=lambda x: A @ x, dtype=float), which="LM",
                              v0=np.ones(n), **kw)
    vals, vecs = arnoldi.ResumableArnoldi(lambda x: A @ x, n, v0=np.ones(n), **kw).run()
    assert np.array_equal(vals, ref_vals) and np.array_equal(vecs, ref_vecs)
    assert abs(vals[0] - 1) < 1e-12          # a column-stochastic matrix: dominant eigenvalue 1


@pytest.mark.parametrize("crash_at", [3, 25, 61])
def test_resume_after_a_crash_is_bit_identical(tmp_path, crash_at):
    A = _stochastic()
    n = A.shape[0]
    kw = dict(k=3, ncv=20, tol=1e-12, maxiter=300, fingerprint="case")
    full = arnoldi.ResumableArnoldi(lambda x: A @ x, n, v0=np.ones(n), **kw)
    vals, vecs = full.run()
    ck = tmp_path / "a.npz"
    first = arnoldi.ResumableArnoldi(_crash_after(lambda x: A @ x, crash_at), n, v0=np.ones(n), checkpoint=ck,
                                     checkpoint_seconds=0, **kw)
    with pytest.raises(Crash):
        first.run()
    again = arnoldi.ResumableArnoldi(lambda x: A @ x, n, v0=np.ones(n), checkpoint=ck, checkpoint_seconds=0, **kw)
    v2, w2 = again.run(resume=True)
    assert again.resumed_from == crash_at            # the state after the last completed product was kept
    assert again.applications == full.applications
    assert np.array_equal(v2, vals) and np.array_equal(w2, vecs)


def test_checkpoint_of_another_solve_is_refused(tmp_path):
    A = _stochastic(60)
    ck = tmp_path / "a.npz"
    arnoldi.ResumableArnoldi(lambda x: A @ x, 60, k=2, ncv=10, v0=np.ones(60), tol=1e-10, maxiter=100,
                             checkpoint=ck, fingerprint="one").run()
    other = arnoldi.ResumableArnoldi(lambda x: A @ x, 60, k=2, ncv=10, v0=np.ones(60), tol=1e-10, maxiter=100,
                                     checkpoint=ck, fingerprint="two")
    with pytest.raises(ParamError, match="another solve"):
        other.run(resume=True)


@pytest.mark.parametrize("method,tol", [("arnoldi", 1e-11), ("twolevel", 1e-9)])
def test_stationary_checked_resumes_to_the_same_bits(ti_cpu, tmp_path, monkeypatch, method, tol):
    """``pi --stationary`` as a library call: the fine solve is interrupted, the run is resumed from its
    out_dir, and the saved result equals an uninterrupted run's bit for bit; the solver states are gone after."""
    from taichi_gear.density import aggregation, checked
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.io import read_result
    from taichi_gear.params import preset
    monkeypatch.setattr(arnoldi, "CHECKPOINT_SECONDS", 0.0)
    monkeypatch.setattr(aggregation, "CHECKPOINT_SECONDS", 0.0)
    p = preset("fast-relax")
    kw = dict(shape=(24, 20), theta_range=(0.6e-3, 4.0e-3), phi_range=(-0.025, 0.025), dt=0.25, arnoldi_tol=tol,
              method=method)
    ref = checked.run_stationary_checked(p, out_dir=tmp_path / "ref", **kw)
    assert not (tmp_path / "ref" / checked.CHECKPOINT_DIR).exists()
    periods = PIOperator.periods        # both solvers' applications of P go through it
    calls = [0]

    def crashing(self, x, *a, **k):
        calls[0] += 1
        if calls[0] == 40:
            raise Crash
        return periods(self, x, *a, **k)
    monkeypatch.setattr(PIOperator, "periods", crashing)
    with pytest.raises(Crash):
        checked.run_stationary_checked(p, out_dir=tmp_path / "run", **kw)
    assert any((tmp_path / "run" / checked.CHECKPOINT_DIR).iterdir())
    monkeypatch.setattr(PIOperator, "periods", periods)
    r = checked.run_stationary_checked(p, out_dir=tmp_path / "run", resume=True, **kw)
    assert r.meta["resumed"]
    a_ref, _ = read_result(tmp_path / "ref")
    a_run, _ = read_result(tmp_path / "run")
    for k in ("pdf", "pdf_mean", "phases"):
        assert np.array_equal(a_ref[k], a_run[k]), k
    assert r.meta["status"] == ref.meta["status"]
    assert not (tmp_path / "run" / checked.CHECKPOINT_DIR).exists()
