"""Smoke test of scripts/bench_mc.py (--quick): it runs, prints the ratios (table/numpy, table/direct,
table/table-icdf) and the table and direct steppers agree on the final states of the same seed."""
from problems import load_script, stationary_masses_eps0


def test_bench_mc_quick(ti_cpu, capsys):
    mod = load_script("bench_mc")
    assert mod.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "ratio table/numpy" in out and "ratio table/direct" in out and "path-steps/s" in out
    assert "ziggurat normals" in out and "ratio table/table-icdf" in out
    line = [l for l in out.splitlines() if "table vs direct" in l][0]
    d_theta = float(line.split("max |dΘ|")[1].split("(")[0])
    d_phi = float(line.split("max |dΦ|")[1].split(";")[0])
    assert d_theta < 1e-15 and d_phi < 1e-13          # β = 6e-4, |Φ| ~ 1e-3: round-off
    assert "histograms equal: True" in line


def test_mc_stationary_check_agrees_on_the_exact_case(ti_cpu, tmp_path, capsys):
    """scripts/mc_stationary_check.py on a fast-relaxing ε = 0 point: the PI solve and the two-start MC agree on
    P(Θ > β) at phase 0, and check.json holds both with the command that made it."""
    import json
    mod = load_script("mc_stationary_check")
    rc = mod.main(["--out", str(tmp_path), "--set", "eps=0", "--set", "delta=0.1", "--set", "lam=0.05",
                   "--paths", "1000"])
    rec = json.loads((tmp_path / "check.json").read_text())
    assert rc == 0 and rec["agree"] and rec["mc_status"] == "ok" and len(rec["mc"]["per_start"]) == 2
    # each against the exact ε = 0 value (closed form of the Boltzmann PDF, 0.7609), not only against each other:
    # PI within its own error estimate, MC within 4.5 standard errors plus half the spread of its two starts
    from taichi_gear.params import GearParams
    exact = stationary_masses_eps0(GearParams(**rec["params"]))["upper"]
    assert abs(rec["pi_p_upper"] - exact) <= rec["pi_pm"], (rec["pi_p_upper"], rec["pi_pm"], exact)
    mc = rec["mc"]
    assert abs(mc["p_upper"] - exact) <= 4.5 * mc["p_upper_se"] + 0.5 * mc["spread"], (mc["p_upper"], exact)
    assert "agree" in capsys.readouterr().out.splitlines()[-1] and "mc_stationary_check.py" in rec["command"]
