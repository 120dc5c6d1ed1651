"""Stationary Monte Carlo (ensemble/stationary.py): the independent long-run check of stationary PI.

Against the exact stationary PDF of the unforced gear (ε = 0, p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ)))): its upper
contact mass P(Θ > β) is a closed-form integral (``autogrid.exact_theta_support``). CPU backend.
"""
import numpy as np
import pytest

from taichi_gear.density.autogrid import exact_theta_support
from taichi_gear.ensemble.stationary import run_mc_stationary, stationary_mc_grid
from taichi_gear.io import load_result
from taichi_gear.params import GearParams, ParamError, preset

FAST = GearParams(eps=0.0, delta=0.1, lam=0.05)      # relaxes in 10 periods; P(Θ > β) = 0.761, many crossings


def test_grid_puts_beta_on_a_cell_edge():
    for p in (FAST, preset("table1"), preset("mesh-stiffness")):
        g = stationary_mc_grid(p)
        edge = (p.beta - g.theta_min) / g.dtheta
        assert abs(edge - round(edge)) < 1e-9 and g.theta_min < p.beta < g.theta_max


def test_stationary_mc_matches_the_exact_contact_mass(ti_cpu):
    """Both starts (Fig. 6 in free play, the contact blob) relax to the exact P(Θ > β); they agree, status ok."""
    exact = exact_theta_support(FAST)[2]
    r = run_mc_stationary(FAST, paths=2000, seed=3, progress=False)
    s = r.meta["stationary_mc"]
    print(f"\nstationary MC P(Θ>β) {s['p_upper']:.4f} ± {s['p_upper_bound']:.4f} (starts "
          f"{[round(q['p_upper'], 4) for q in s['per_start']]}), exact {exact:.4f}")
    assert s["relax_periods"] == 45 and s["window_periods"] == 15 and s["relax_residual"] < 0.012
    assert len(s["per_start"]) == 2 and s["per_start"][1]["start"].startswith("gauss:")
    assert s["p_upper_se"] < 0.01 and abs(s["p_upper"] - exact) < 4 * s["p_upper_se"] + 1e-3
    assert r.status == "ok" and s["outside"] < 1e-3 and r.meta["mean_phases"] == 1 and "(phase 0)" in r.message


def test_starts_that_disagree_are_unreliable(ti_cpu):
    """Too short a relaxation: the two starts still remember where they came from, and the status says so."""
    r = run_mc_stationary(FAST, paths=1000, relax_periods=0, window_periods=2, progress=False)
    s = r.meta["stationary_mc"]
    assert s["spread"] > 0.05 and r.status == "unreliable" and "not yet stationary" in r.message
    assert r.status_line == f"unreliable: {r.message}" and r.message.startswith("stationary MC")  # status once
    one = run_mc_stationary(FAST, paths=1000, relax_periods=40, window_periods=5, starts=("contact",), progress=False)
    assert one.status == "warning" and "no bracket" in one.message


@pytest.mark.parametrize("bad, match", [(dict(batches=2), "^batches = 2"), (dict(window_periods=0), "window")])
def test_bad_arguments_are_named(bad, match):
    with pytest.raises(ParamError, match=match):
        run_mc_stationary(FAST, paths=10, progress=False, **bad)
    with pytest.raises(ParamError, match="delta"):
        run_mc_stationary(FAST.replace(delta=0.0), paths=10, progress=False)


def test_cli_mc_stationary(ti_cpu, tmp_path, capsys):
    """``taichi-gear mc --stationary``: both starts written, the bracket's status in the last line and the exit code;
    options that do not apply are refused before any kernel runs."""
    from taichi_gear import cli
    base = ["mc", "--set", "eps=0", "--set", "delta=0.1", "--set", "lam=0.05", "--paths", "1000", "--quiet",
            "--grid", "64x48"]
    assert cli.main(base + ["--stationary", "--out", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith("mc: ok: stationary MC P(Θ>β) (phase 0)") and "start 1 (gauss:" in out[-3]
    assert out[-2] == f"mc: both starts: wrote {tmp_path / 's'}/result.npz"
    assert (tmp_path / "s" / "0" / "meta.json").exists() and (tmp_path / "s" / "1" / "result.npz").exists()
    both, one = load_result(tmp_path / "s"), load_result(tmp_path / "s" / "1")      # the combined result, start 1's own
    assert both.status == "ok" and "stationary_mc" in both.meta and "stationary_mc" not in one.meta
    assert np.allclose(both.arrays["pdf_mean"], both.arrays["pdf_mean_starts"].mean(axis=0))
    assert not np.allclose(both.arrays["pdf_mean"], one.arrays["pdf_mean"])
    assert cli.main(base + ["--stationary", "--periods", "5", "--out", str(tmp_path / "t")]) == 2
    assert "--periods does not apply to --stationary" in capsys.readouterr().err
    assert cli.main(base + ["--relax", "5", "--out", str(tmp_path / "u")]) == 2
    assert "--relax applies to --stationary only" in capsys.readouterr().err


def test_stationary_mc_resume_is_identical(ti_cpu, tmp_path, monkeypatch):
    """Killed in the second start after two of its checkpoints, the run resumes (the finished first start is only
    read back) to the same numbers, bit for bit, as the straight run."""
    from taichi_gear.ensemble import montecarlo as M
    kw = dict(paths=500, relax_periods=20, window_periods=10, progress=False, checkpoint_every=5)
    straight = run_mc_stationary(FAST, out_dir=tmp_path / "a", **kw)
    real, saves = M.save_checkpoint, []

    def crash(path, *a, **k):
        real(path, *a, **k)
        saves.append(str(path))
        if sum("/1/" in x for x in saves) == 2:
            raise KeyboardInterrupt
    monkeypatch.setattr(M, "save_checkpoint", crash)
    with pytest.raises(KeyboardInterrupt):
        run_mc_stationary(FAST, out_dir=tmp_path / "b", **kw)
    monkeypatch.setattr(M, "save_checkpoint", real)
    resumed = run_mc_stationary(FAST, out_dir=tmp_path / "b", resume=True, **kw)
    a, b = straight.meta["stationary_mc"], resumed.meta["stationary_mc"]
    assert "resumed from period 10" in b["run_messages"][1] and "resumed from period 30" in b["run_messages"][0]
    assert a["p_upper"] == b["p_upper"] and a["per_start"] == b["per_start"]
    assert np.array_equal(straight.arrays["pdf_mean"], resumed.arrays["pdf_mean"])


def test_cli_mc_stationary_takes_the_normal_generator(ti_cpu, tmp_path, capsys):
    """``mc --stationary --normal icdf|ziggurat``: every start's run uses and records the generator asked for, and
    both runs bracket the stationary value (status ok: their starts agree)."""
    import json
    from taichi_gear import cli
    base = ["mc", "--set", "eps=0", "--set", "delta=0.1", "--set", "lam=0.05", "--paths", "1000", "--quiet",
            "--grid", "64x48", "--stationary"]
    vals = {}
    for normal in ("icdf", "ziggurat"):
        out = tmp_path / normal
        assert cli.main(base + ["--normal", normal, "--out", str(out)]) == 0
        for i in (0, 1):
            assert json.loads((out / str(i) / "meta.json").read_text())["normal"] == normal
        vals[normal] = capsys.readouterr().out
    assert all("mc: ok: stationary MC" in v for v in vals.values())


def test_the_relaxation_follows_the_mixing_time_and_a_shorter_run_says_so(ti_cpu):
    """A slow mixing time (−1/ln|μ₂| of a PI result: coexisting attractors switch rarely) lengthens the default
    relaxation to MIXING_FOLDS of it; a relaxation given shorter than that is at best a warning, since two starts
    that have not mixed can still agree."""
    from taichi_gear.ensemble.stationary import MIXING_FOLDS
    r = run_mc_stationary(FAST, paths=500, window_periods=3, mixing_periods=20.0, progress=False)
    assert r.meta["stationary_mc"]["relax_periods"] == int(MIXING_FOLDS * 20)      # longer than 4.5/δ = 45
    short = run_mc_stationary(FAST, paths=500, relax_periods=45, window_periods=3, mixing_periods=20.0,
                              progress=False)
    assert short.status == "warning" and "shorter than" in short.message and "mixing time 20" in short.message
    fast = run_mc_stationary(FAST, paths=500, relax_periods=45, window_periods=3, mixing_periods=5.0, progress=False)
    assert "mixing time" not in fast.message
