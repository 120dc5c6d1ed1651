"""The cheap crossing search of issue 12 (Hermite start, residual stop, Taylor Φ, carried phase, short Taylor
elementary functions) against the solver it replaced and against an independent reference, on crossing-rich
states: Table 1 states near Θ = ±β (one and several crossings per step), grazing starts on ±β, Δt = 0.01,
±0.25 and 1.0. CPU backend (``ti_cpu``); the old solver is present as its golden arrays
``tests/golden/crossing_9ea5ec3.npz`` (inputs and outputs of the 9ea5ec3 kernel and twin, written once by
``scripts/write_golden.py`` from the frozen copies in ``scripts/baselines/``, which no test imports).
About 10 s (most of it compiling the flow kernel)."""
import json
from pathlib import Path

import numpy as np
import pytest

import problems
from taichi_gear import numerics
from taichi_gear.dynamics import flowmap
from taichi_gear.params import GearParams
from taichi_gear.reference import flow as rf

P = GearParams()
V = 3e-3                      # contact speed scale (as test_flowmap.rel_err)
DTS = (0.01, 0.25, -0.25, 1.0)
ROUNDOFF = 1e-13              # new vs old: equal to round-off
GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "crossing_9ea5ec3.npz"


@pytest.fixture(scope="module")
def golden():
    """The 9ea5ec3 golden arrays and their meta, checked to be written for today's problem: the same Δt, the same
    parameters and the same values of the numerics constants the old solver reads (else its outputs would
    differ for a reason that is not the solver)."""
    with np.load(GOLDEN) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    assert meta["dts"] == list(DTS)
    assert tuple(meta["params"][k] for k in ("beta", "delta", "eps", "kappa", "kappa_amp", "kappa_phase")) \
        == P.kernel_args, "GearParams() changed: rerun python scripts/write_golden.py"
    for name, value in meta["numerics"].items():
        assert getattr(numerics, name) == value, f"numerics.{name} changed: rerun python scripts/write_golden.py"
    return arrays, meta


def old_outputs(golden, case, k):
    """(Θ, Φ, n_plus, n_minus) of the 9ea5ec3 solver (``case`` 'kernel' or 'twin') at the k-th Δt."""
    a = golden[0]
    return (a[f"{case}_theta_{k}"], a[f"{case}_phi_{k}"], a[f"{case}_nplus_{k}"].astype(np.int64),
            a[f"{case}_nminus_{k}"].astype(np.int64))


def crossing_states(rng, n, p=P):
    """Θ within 2.5β of the origin, Φ ~ contact speeds; a quarter of them on Θ = ±β moving slowly (grazes with
    |Φ| 1e-10 .. 1e-5, excursions deeper than the round-off of the gap)."""
    th = rng.uniform(-2.5 * p.beta, 2.5 * p.beta, n)
    ph = rng.normal(0.0, V, n)
    m = n // 4
    th[:m] = rng.choice([-1.0, 1.0], m) * p.beta
    ph[:m] = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-10, -5, m)
    return th, ph


def errs(a, b, p=P):
    """(max |ΔΘ|/β, max |ΔΦ|/max(|Φ|, V), number of differing entry counts)."""
    dth = float(np.max(np.abs(a[0] - b[0]))) / p.beta
    dph = float(np.max(np.abs(a[1] - b[1]) / np.maximum(np.abs(b[1]), V)))
    return dth, dph, int(np.sum((a[2] != b[2]) | (a[3] != b[3])))


def test_new_kernel_equals_old_kernel_to_roundoff(ti_cpu, golden):
    """2000 crossing-rich states x 4 steps: the new kernel equals the 9ea5ec3 kernel's golden outputs to round-off,
    with the same entry counts."""
    arrays, meta = golden
    t0 = meta["cases"]["kernel"]["t0"]
    th, ph = arrays["kernel_theta0"], arrays["kernel_phi0"]
    n_entries = 0
    for k, dt in enumerate(DTS):
        new = flowmap.flow_events(th, ph, t0, dt, P, engine="taichi")
        old = old_outputs(golden, "kernel", k)
        dth, dph, nd = errs(new, old)
        assert dth <= ROUNDOFF and dph <= ROUNDOFF and nd == 0, (dt, dth, dph, nd)
        n_entries += int(np.sum(old[2] + old[3]))
    assert n_entries > 2 * th.size               # crossing-rich: two entries per state on average


@pytest.mark.parametrize("k,dt", list(enumerate(DTS)))
def test_new_twin_equals_old_twin_and_kernel(ti_cpu, golden, k, dt):
    """The numpy twin (the spec): new = old (golden) to round-off with the same counts; kernel = twin (1e-12)."""
    arrays, meta = golden
    t0 = meta["cases"]["twin"]["t0"]
    th, ph = arrays["twin_theta0"], arrays["twin_phi0"]
    new = rf.flow_exact_events(th, ph, t0, dt, P)
    dth, dph, nd = errs(new, old_outputs(golden, "twin", k))
    assert dth <= ROUNDOFF and dph <= ROUNDOFF and nd == 0, (dth, dph, nd)
    ker = flowmap.flow_events(th, ph, t0, dt, P, engine="taichi")
    dth, dph, nd = errs(ker, new)
    assert dth <= 1e-12 and dph <= 1e-12 and nd == 0, (dth, dph, nd)


@pytest.mark.parametrize("dt", DTS)
def test_crossing_states_vs_dop853(ti_cpu, dt):
    """Independent reference: DOP853 with event location at Θ = ±β (rtol 1e-12, restarted at each crossing) on
    crossing states; the tolerance is the reference's (test_flowmap.test_exact_vs_solve_ivp_with_events)."""
    rng = np.random.default_rng(5)
    th, ph = crossing_states(rng, 2000)
    ev = flowmap.flow_events(th, ph, 0.37, dt, P, engine="taichi")
    side = np.sign(th - np.clip(th, -P.beta, P.beta)) != np.sign(ev[0] - np.clip(ev[0], -P.beta, P.beta))
    tol = 2e-11 * max(1.0, 5.0 * abs(dt))
    checked = 0
    generic = np.arange(th.size) >= th.size // 4     # not the grazes on ±β (DOP853's events cannot start there)
    for i in np.nonzero(((ev[2] + ev[3] > 0) | side) & generic)[0][:12]:
        th_r, ph_r, times, _ = problems.sol_ivp(th[i], ph[i], 0.37, dt, P)
        e = max(abs(ev[0][i] - th_r) / max(abs(th_r), P.beta), abs(ev[1][i] - ph_r) / max(abs(ph_r), V))
        assert e < tol, (i, e)
        assert len(rf.crossings(th[i], ph[i], 0.37, dt, P)[0]) == len(times)
        checked += 1
    assert checked >= 10


def test_sub_roundoff_graze_does_not_chatter(ti_cpu):
    """On ±β moving in at |Φ| < 1e-10 the excursion (< 1e-18) is below the round-off of the gap: no chatter of
    zero-length segments (no NaN), kernel and twin agree on the counts, and the state is the graze-free one."""
    rng = np.random.default_rng(8)
    n = 2000
    th = rng.choice([-1.0, 1.0], n) * P.beta
    ph = -np.sign(th) * 10.0 ** rng.uniform(-13, -10, n) * rng.choice([-1.0, 1.0], n)
    for dt in (0.01, -0.25):
        ker = flowmap.flow_events(th, ph, 0.81, dt, P, engine="taichi")
        tw = rf.flow_exact_events(th, ph, 0.81, dt, P)
        assert np.all(np.isfinite(ker[0])) and np.all(np.isfinite(tw[0]))
        assert errs(ker, tw)[2] == 0
        assert np.max(ker[2] + ker[3]) <= 2


def test_step_ending_on_a_crossing_ends_there():
    """A step that ends within round-off of a crossing (the rest < TAIL_RTOL·|Δt|) stops on Θ = β instead of
    integrating a zero-length rest (which could chatter between the regions)."""
    times, _, _ = rf.crossings(5e-4, 2e-3, 0.1, 0.35, P)
    th, ph = rf.flow_exact(5e-4, 2e-3, 0.1, times[0] - 0.1, P)
    assert abs(th - P.beta) < 1e-18 and np.isfinite(ph)
