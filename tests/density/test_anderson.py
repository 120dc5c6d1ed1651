"""Anderson mixing of the two-level cycle (anderson.Anderson): the textbook type-II step, and a resumed ring
that has wrapped gives the same bits as the uninterrupted one."""
import numpy as np

from taichi_gear.density.anderson import Anderson


def _affine_map(n, rng):
    """g(x) = M x + b with a nonnormal contraction M (spectral radius 0.95), fixed point (I − M)⁻¹ b."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    M = Q @ np.diag(np.linspace(-0.95, 0.95, n)) @ Q.T + 0.05 * np.triu(rng.standard_normal((n, n)), 1)
    b = rng.standard_normal(n)
    return (lambda x: M @ x + b), np.linalg.solve(np.eye(n) - M, b)


def test_step_is_the_least_squares_mixing(rng):
    """x' = x + f − (ΔX + ΔF)γ, γ = argmin ‖f − ΔF γ‖ over the last m differences (dense lstsq as reference)."""
    g, _ = _affine_map(40, rng)
    acc, m = Anderson(5), 5
    xs, fs, x = [], [], rng.standard_normal(40)
    for it in range(12):                                # the ring of 5 rows wraps twice
        gx = g(x)
        xs.append(x.copy())
        fs.append(gx - x)
        out = acc(x, gx)
        if it >= 1:
            X, F = np.array(xs[-(m + 1):]), np.array(fs[-(m + 1):])
            dX, dF = np.diff(X, axis=0).T, np.diff(F, axis=0).T
            gam = np.linalg.lstsq(dF, fs[-1], rcond=None)[0]
            want = x + fs[-1] - (dX + dF) @ gam
            assert np.abs(out - want).max() < 1e-9 * np.abs(want).max(), it
        x = out


def test_mixing_converges_faster_than_plain_iteration(rng):
    g, xstar = _affine_map(60, rng)
    acc, x, y = Anderson(20), np.zeros(60), np.zeros(60)
    for _ in range(40):
        x = acc(x, g(x))
        y = g(y)
    ex, ey = np.abs(x - xstar).max(), np.abs(y - xstar).max()
    assert ex < 1e-3 * np.abs(xstar).max() and ex < 1e-2 * ey          # seeds 0-2: 1e-4 to 5e-7, 2e-4 to 2e-5 of ey


def test_resumed_wrapped_ring_has_the_same_bits(rng):
    """The checkpoint keeps X, F and the ring's row order; the rows and the Gram matrix rebuilt from them equal the
    uninterrupted ones bit for bit, and so do the mixed vectors after."""
    g, _ = _affine_map(200, rng)
    a = Anderson(6)
    x = rng.standard_normal(200)
    for _ in range(10):                                 # rows reused: the ring's storage order is rotated
        x = a(x, g(x))
    assert a._slot != sorted(a._slot)                   # (rebuilt in logical order instead, the bits differ here)
    b = Anderson(6)
    b.X, b.F = [v.copy() for v in a.X], [v.copy() for v in a.F]
    b._sync(list(a._slot))
    assert np.array_equal(b._G, a._G)
    assert np.array_equal(b._DXF[b._slot], a._DXF[a._slot])
    xa = xb = x
    for _ in range(6):
        xa, xb = a(xa, g(xa)), b(xb, g(xb))
        assert np.array_equal(xa, xb)
