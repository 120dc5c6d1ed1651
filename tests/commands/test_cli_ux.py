"""The command line as a careful user meets it: GPU arches that cannot start, unwritable outputs, option spellings,
resume messages, --stationary option rules, sweep statuses, `taichi-gear plot`, --version and help texts.

Every error path: exit code 2, one line on stderr naming the option, nothing written, no kernel run.
"""
import subprocess
import sys

import numpy as np
import pytest

from taichi_gear import backend, cli, sweep
from taichi_gear.io import read_result
from taichi_gear.params import preset

TINY = ["--grid", "16x12", "--dt", "0.25", "--quiet", "--set", "lam=1e-4", "--snapshot-every", "1",
        "--accept-unreliable"]   # a 16x12 grid cannot resolve the PDF: these tests are about the command line
UNWRITABLE = "/proc/taichi-gear-test/out"     # cannot be created, even by root


def _one_line_error(capsys, *words):
    err = capsys.readouterr().err
    lines = [s for s in err.splitlines() if s.strip() and not s.startswith("[Taichi]")]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _no_gpu():
    return all(backend.gpu_probe(a) is not None for a in backend.GPU_ARCHES)


# ---- 1. arch ---------------------------------------------------------------------------------------
@pytest.mark.skipif(not _no_gpu(), reason="a GPU starts here")
@pytest.mark.parametrize("arch", [pytest.param(a, id=f"arch-{a}") for a in ("gpu", "cuda", "vulkan")])
def test_gpu_arch_without_gpu_is_exit_2(tmp_path, capsys, no_kernels, arch):
    before = dict(backend.info())
    assert cli.main(["pi", "--out", str(tmp_path / "o"), "--arch", arch] + TINY) == 2
    _one_line_error(capsys, f"--arch {arch}", "no usable GPU", "allowed")
    assert backend.info() == before and not (tmp_path / "o").exists()


@pytest.mark.skipif(not _no_gpu(), reason="a GPU starts here")
def test_gpu_arch_in_a_fresh_process_does_not_crash(tmp_path):
    """Taichi's own ti.gpu fallback segfaults on a machine without a GPU; the CLI must exit 2 first."""
    r = subprocess.run([sys.executable, "-m", "taichi_gear.cli", "pi", "--out", str(tmp_path / "o"),
                        "--arch", "gpu"] + TINY, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "no usable GPU" in r.stderr


@pytest.mark.skipif(not _no_gpu(), reason="a GPU starts here")
def test_env_arch_checked_too(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(backend.ENV_ARCH, "tpu")
    assert cli.main(["pi", "--out", str(tmp_path / "o")] + TINY) == 2
    _one_line_error(capsys, "$TAICHI_GEAR_ARCH", "'tpu'")


@pytest.mark.skipif(not _no_gpu(), reason="a GPU starts here")
def test_auto_falls_back_to_cpu_and_says_so_once(tmp_path, capsys, monkeypatch, ti_cpu):
    monkeypatch.setattr(backend, "_resolved", {})
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--periods", "1", "--arch", "auto"] + TINY) == 0
    err = capsys.readouterr().err
    assert err.count("--arch auto: no usable GPU") == 1 and "running on the CPU" in err
    _, meta = read_result(out)
    assert meta["arch"]["arch"] == "x64"


def test_probe_reports_a_gpu_that_falls_back(monkeypatch):
    """A driver library that loads but a Taichi that ends on the CPU is not a usable GPU."""
    monkeypatch.setattr(backend, "_probe_cache", {})
    monkeypatch.setattr(backend, "_driver_loads", lambda arch: None)

    class R:
        returncode, stdout, stderr = 0, "ARCH=x64\n", ""
    monkeypatch.setattr(backend.subprocess, "run", lambda *a, **k: R())
    assert "fell back to x64" in backend.gpu_probe("cuda")
    monkeypatch.setattr(backend, "_resolved", {})
    with pytest.raises(backend.ParamError, match="arch = cuda"):
        backend.resolve_arch("cuda")


# ---- 2. unwritable outputs ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv, option", [
    (["pi", "--out", UNWRITABLE] + TINY, "--out"),
    (["pi", "--out", UNWRITABLE, "--stationary", "--grid", "16x12", "--set", "lam=1e-4"], "--out"),
    (["mc", "--out", UNWRITABLE, "--paths", "100", "--grid", "16x12"], "--out"),
    (["demo", "--out", UNWRITABLE, "--quick"], "--out"),
    (["orbits", "--json", UNWRITABLE + ".json", "--max-period", "1"], "--json"),
    (["sweep", "--preset", "unforced", "--vary", "lam=1e-5,2e-5", "--out", UNWRITABLE], "--out"),
    (["figures", "--out", UNWRITABLE], "--out"),
    (["paper", "--out", UNWRITABLE], "--out"),
])
def test_unwritable_output_is_one_line_before_any_kernel(capsys, no_kernels, argv, option):
    before = dict(backend.info())
    assert cli.main(argv) == 2
    _one_line_error(capsys, option, UNWRITABLE)
    assert backend.info() == before


def test_output_below_a_file_and_plot_paths(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["pi", "--out", str(f / "sub")] + TINY) == 2
    _one_line_error(capsys, "--out", "is a file")
    assert cli.main(["compare", str(tmp_path), str(tmp_path), "--plot", str(f / "m.png")]) == 2
    _one_line_error(capsys, "--plot")


# ---- 3. option spellings -------------------------------------------------------------------------------
def test_negative_range_in_space_form(tmp_path, capsys, ti_cpu):
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--periods", "1", "--theta-range", "-1e-3,1e-3",
                     "--phi-range", "-.02,.02"] + TINY) == 0
    _, meta = read_result(out)
    assert meta["grid"]["theta_min"] == -1e-3 and meta["grid"]["phi_min"] == -0.02


def test_join_negative_values_leaves_other_tokens():
    from taichi_gear.cli import join_negative_values
    assert join_negative_values(["--a", "-1,2", "--b", "x", "--c=-3", "-q", "--d", "--e"]) == \
        ["--a=-1,2", "--b", "x", "--c=-3", "-q", "--d", "--e"]


@pytest.mark.parametrize("text, value", [("1e4", 10000), ("2e5", 200000), ("300", 300), ("1000.0", 1000)])
def test_integer_options_take_float_spelling(text, value):
    args = cli.build_parser().parse_args(["mc", "--out", "x", "--paths", text, "--periods", text])
    assert args.paths == value and args.periods == value


@pytest.mark.parametrize("text", ["1.5", "1e-1", "many", "inf"])
def test_non_integer_paths_is_exit_2(capsys, text):
    assert cli.main(["mc", "--out", "x", "--paths", text]) == 2
    _one_line_error(capsys, "--paths")


@pytest.mark.parametrize("command, rest", [("pi", ["--out", "x"]), ("mc", ["--out", "x"]), ("demo", []),
                                           ("orbits", []), ("sweep", ["--out", "x", "--vary", "eps=0"])])
def test_preset_and_set_on_every_parameter_command(command, rest):
    args = cli.build_parser().parse_args([command, "--preset", "low-damping", "--set", "lam=2e-5"] + rest)
    p = cli.resolve_params(args)
    assert p.delta == preset("low-damping").delta and p.lam == 2e-5


@pytest.mark.parametrize("command", ["figures", "paper", "compare", "animate", "plot"])
def test_preset_on_fixed_parameter_commands_says_why(capsys, command):
    assert cli.main([command, "--preset", "low-damping"]) == 2
    _one_line_error(capsys, "--preset does not apply", "pi, mc, demo")


# ---- 4. resume -------------------------------------------------------------------------------------------
def test_resume_mismatch_names_the_setting(tmp_path, capsys, ti_cpu):
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--periods", "1", "--checkpoint-every", "1", "--keep-checkpoint"] + TINY) == 0
    capsys.readouterr()
    assert cli.main(["pi", "--out", str(out), "--periods", "2", "--resume", "--interp", "linear"] + TINY) == 2
    line = _one_line_error(capsys, "--resume", "--interp 'bspline' in the checkpoint, 'linear' now")
    assert "{" not in line


def test_resume_without_checkpoint_fails_at_once(tmp_path, capsys):
    before = dict(backend.info())
    for cmd in (["pi"] + TINY, ["mc", "--paths", "100", "--grid", "16x12"], ["demo", "--quick"]):
        out = tmp_path / cmd[0]
        assert cli.main(cmd + ["--out", str(out), "--resume"]) == 2
        _one_line_error(capsys, "--resume", "no ")
        assert not out.exists()
    assert backend.info() == before


def test_resume_without_periods_continues_to_the_requested_periods(tmp_path, capsys, ti_cpu, monkeypatch):
    from taichi_gear.density import pathint
    out = tmp_path / "o"
    calls = {"n": 0}
    real = pathint.PIOperator.advance

    def interrupted(self, k):
        calls["n"] += 1
        if calls["n"] > 9:          # after the period-2 checkpoint (8 steps of 4 per period)
            raise KeyboardInterrupt
        return real(self, k)
    monkeypatch.setattr(pathint.PIOperator, "advance", interrupted)
    assert cli.main(["pi", "--out", str(out), "--periods", "3", "--checkpoint-every", "1"] + TINY) == 130
    monkeypatch.setattr(pathint.PIOperator, "advance", real)
    capsys.readouterr()
    assert cli.main(["pi", "--out", str(out), "--resume"] + TINY) == 0
    assert "continuing to the 3 periods" in capsys.readouterr().err
    _, meta = read_result(out)
    assert meta["periods"] == 3 and meta["resumed_from_step"] == 8


def test_demo_rerun_with_other_set_is_fresh_and_resume_explains(tmp_path, capsys, ti_cpu):
    out = tmp_path / "d"
    base = ["demo", "--out", str(out), "--grid", "24x16", "--periods", "1", "--no-stationary", "--quiet",
            "--accept-unreliable", "--keep-checkpoint"]
    assert cli.main(base) == 0
    capsys.readouterr()
    assert cli.main(base + ["--set", "lam=2e-5"]) == 0
    assert "starting fresh" in capsys.readouterr().err
    _, meta = read_result(out / "pi")
    assert meta["params"]["lam"] == 2e-5
    assert cli.main(base + ["--set", "lam=3e-5", "--resume", "--periods", "2"]) == 2
    _one_line_error(capsys, "--resume", "lam 2e-05 in the checkpoint, 3e-05 now")
    assert cli.main(base + ["--set", "lam=2e-5", "--resume", "--periods", "2"]) == 0
    _, meta = read_result(out / "pi")
    assert meta["periods"] == 2 and meta["resumed_from_step"] == 4


# ---- 5. --stationary options ------------------------------------------------------------------------------
@pytest.mark.parametrize("extra, word", [(["--periods", "5"], "--periods"),
                                          (["--checkpoint-every", "3"], "--checkpoint-every"),
                                          (["--clip-negative"], "--clip-negative")])
def test_stationary_rejects_stepping_options(tmp_path, capsys, extra, word):
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--stationary", "--grid", "16x12"] + extra) == 2
    _one_line_error(capsys, word, "does not apply to --stationary")
    assert not out.exists()


def test_stationary_resume_without_state_fails_at_once(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--stationary", "--grid", "16x12", "--resume"]) == 2
    _one_line_error(capsys, "--resume", "no stationary solver state")


def test_stationary_default_dt_and_each_warning_once(tmp_path, capsys, ti_cpu):
    out = tmp_path / "s"
    rc = cli.main(["pi", "--out", str(out), "--stationary", "--preset", "fast-relax", "--grid", "16x16", "--quiet"])
    cap = capsys.readouterr()
    _, meta = read_result(out)
    assert meta["dt"] == 0.25                      # the README's stationary step
    assert rc == (0 if meta["status"] in ("ok", "warning") else 3)   # exit 3: unreliable (trust.exit_code)
    assert "RuntimeWarning" not in cap.err and "UserWarning" not in cap.err
    text = cap.out + cap.err
    for line in cap.out.splitlines():              # no line said twice
        assert text.count(line) == 1, line
    assert "negative values: min" in cap.out
    # the metrics line says they are period means and gives P(theta > beta) of the phase-0 PDF beside them
    from taichi_gear.metrics import region_masses
    arrays, _ = read_result(out)
    up0 = region_masses(arrays["pdf"], arrays["theta"], arrays["phi"], meta["params"]["beta"])["upper"]
    assert abs(meta["masses_phase0"]["upper"] - up0) < 1e-12
    assert "period means: P(theta > beta) = " in cap.out and f"(at phase 0: P(theta > beta) = {up0:.4f})" in cap.out
    # taichi-gear plot on a stationary result: the phase of the period
    assert cli.main(["plot", str(out), "--time", "0.5"]) == 0
    assert "phase 0.5 of the period" in capsys.readouterr().out and (out / "plot_t0.5.png").exists()


# ---- 6. sweep -----------------------------------------------------------------------------------------------
def unreliable_at_high_lam(params, options):
    res = sweep.exact_job(params, options)
    res["meta"] = dict(res.get("meta") or {})
    if params.lam > 1.5e-5:
        res["meta"].update(status="unreliable", message="test: pretend the solve is suspect")
    return res


def test_sweep_map_names_checked_before_any_point(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["sweep", "--preset", "unforced", "--vary", "lam=1e-5,2e-5", "--out", str(out),
                     "--map", "bogus"]) == 2
    _one_line_error(capsys, "--map 'bogus'", "mass_upper")
    assert not out.exists()


def test_sweep_status_in_progress_dataset_map_and_exit_code(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sweep.JOBS, "exact", unreliable_at_high_lam)
    out = tmp_path / "o"
    argv = ["sweep", "--preset", "unforced", "--vary", "lam=1e-5,2e-5", "--grid", "32x16", "--workers", "0",
            "--out", str(out), "--map", "mass_upper"]
    assert cli.main(argv) == 3
    cap = capsys.readouterr()
    assert "lam=2e-05: unreliable (test: pretend the solve is suspect)" in cap.err
    assert "lam=1e-05: ok" in cap.err
    assert "1 point(s) unreliable" in cap.out
    ds = sweep.load_sweep(out)
    assert list(ds["result_status"].values) == ["ok", "unreliable"]
    assert (out / "map_mass_upper.png").read_bytes()[:4] == b"\x89PNG"     # one --vary: a line plot
    rows = [ln for ln in cap.out.splitlines() if ln.strip().startswith(("1e-05", "2e-05"))]
    assert rows[0].rstrip().endswith("ok") and rows[1].rstrip().endswith("unreliable")
    assert cli.main(argv + ["--accept-unreliable", "--quiet"]) == 0        # reused points keep their status
    assert "1 point(s) unreliable" in capsys.readouterr().out


def test_map_marks_unreliable_points(tmp_path, monkeypatch):
    monkeypatch.setitem(sweep.JOBS, "exact", unreliable_at_high_lam)
    ds = sweep.run_sweep(preset("unforced"), {"delta": [1e-4, 3e-4], "lam": [1e-5, 2e-5]}, job="exact",
                         options={"grid": (32, 16)}, out_dir=tmp_path / "o", workers=0, progress=False)
    fig = sweep.plot_map(ds, x="delta", y="lam", metric="mass_upper")
    ax = fig.axes[0]
    assert ax.get_xlabel().startswith("δ") and ax.get_ylabel().startswith("λ")
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == 2                       # the two lam = 2e-5 points
    legend = [t.get_text() for lg in fig.legends for t in lg.get_texts()]   # one legend below the axes names them
    assert any("unreliable" in t for t in legend), legend


# ---- 7. plot --------------------------------------------------------------------------------------------------
def test_plot_pi_result_at_a_time(tmp_path, capsys, ti_cpu):
    out = tmp_path / "o"
    assert cli.main(["pi", "--out", str(out), "--periods", "2"] + TINY) == 0
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--time", "1"]) == 0
    text = capsys.readouterr().out
    assert (out / "plot_t1.png").exists()
    assert "t = 1 periods" in text and "negative mass" in text and "% of the peak" in text
    a, _ = read_result(out)
    h = (a["theta"][1] - a["theta"][0]) * (a["phi"][1] - a["phi"][0])
    i = int(np.argmin(np.abs(a["snapshot_times"] - 1)))
    assert f"mass on grid {a['snapshots'][i].sum() * h:.6f}" in text
    assert cli.main(["plot", str(out), "--time", "9"]) == 2
    _one_line_error(capsys, "--time 9", "0..2")
    assert cli.main(["plot", str(out), "--snapshot", "99"]) == 2
    _one_line_error(capsys, "--snapshot 99")
    assert cli.main(["plot", str(tmp_path)]) == 2
    _one_line_error(capsys, "no result.npz")
    assert cli.main(["plot", str(out), "--out", UNWRITABLE + ".png"]) == 2
    _one_line_error(capsys, "--out")


def test_negative_values_are_marked_in_figures():
    from taichi_gear.viz.pdf import NEGATIVE_COLOUR, pdf_image
    th, ph = np.linspace(-1, 1, 10), np.linspace(-1, 1, 8)
    z = np.ones((10, 8))
    z[2, 3] = -0.2
    fig = pdf_image(th, ph, z, 0.5)
    ax = fig.axes[0]
    assert len(ax.images) == 2                     # the PDF and the red layer of its negative cells
    assert "p <" in fig.axes[1].get_ylabel() and "-20.0% of peak" in fig.axes[1].get_ylabel()
    assert NEGATIVE_COLOUR == "red"
    assert len(pdf_image(th, ph, np.abs(z), 0.5).axes[0].images) == 1   # none negative: no layer


# ---- 8. version and help --------------------------------------------------------------------------------------
def test_version(capsys):
    from taichi_gear import __version__
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"taichi-gear {__version__}"


def _help(argv, capsys):
    with pytest.raises(SystemExit):
        cli.main(argv + ["--help"])
    return capsys.readouterr().out


def test_help_texts(capsys):
    top = _help([], capsys)
    for sym, default in (("β", "0.0006"), ("δ", "0.0003"), ("ε", "0.0001"), ("κ", "110"), ("λ", "1e-05")):
        assert sym in top and default in top
    for name in cli.COMMANDS:
        text = _help([name], capsys)
        assert "``" not in text and "::" not in text and "issue" not in text.lower(), name
    assert "mass_upper" in _help(["sweep"], capsys) and "relaxation_periods" in _help(["sweep"], capsys)
    mc = _help(["mc"], capsys)
    assert "\n  taichi-gear mc --paths 1e5" in mc          # examples on their own lines


def test_plot_mc_result(tmp_path, capsys, ti_cpu):
    out = tmp_path / "mc"
    assert cli.main(["mc", "--out", str(out), "--paths", "2e3", "--periods", "2", "--grid", "16x12", "--dt", "0.05",
                     "--batches", "4", "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--mean"]) == 0
    text = capsys.readouterr().out
    assert "period average" in text and "status ok" in text and (out / "plot_mean.png").exists()


# ---- 9. demo and timing claims ---------------------------------------------------------------------------------------
def test_timing_claims_have_one_source():
    """The README and the help texts quote taichi_gear/timings.py (written by scripts/time_demo.py)."""
    from pathlib import Path
    from taichi_gear import timings
    from taichi_gear.commands import demo
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    for name in ("demo", "demo --quick"):
        c = timings.claim(name)
        assert c in readme, (name, c)
    # the README quotes the demo's measured CPU time: it is measured, and within the demo's budget
    cpu = timings.MEASURED["demo"]["cpu_s"]
    assert cpu is not None and cpu <= timings.DEMO_CPU_BUDGET_S, cpu
    assert f"{demo.DEMO_PERIODS} periods of path integration" in readme
    assert demo.DEMO_GRID == "auto"
    assert f"Δt = {demo.DEMO_DT}, on the box and cells that" in readme
    assert timings.MEASURED["demo"].get("status") == "ok"     # the demo's promise, as scripts/time_demo.py found it
    assert demo.STATIONARY_GRID == "auto" and "by the rules of `pi --stationary`" in readme
    assert demo.STATIONARY_METHOD == "twolevel" and "with the two-level solver" in readme


def test_demo_quick_smoke(tmp_path, capsys, ti_cpu, monkeypatch):
    from taichi_gear.commands import demo
    monkeypatch.setitem(demo.QUICK, "grid", "32x16")
    monkeypatch.setitem(demo.QUICK, "periods", 1)
    out = tmp_path / "q"
    assert cli.main(["demo", "--quick", "--out", str(out), "--quiet", "--accept-unreliable"]) == 0
    text = capsys.readouterr().out
    assert (out / "summary.png").exists() and (out / "pi" / "pdf.gif").exists() and not (out / "stationary").exists()
    assert " demo done in " in text and "time stepping" in text


def test_top_level_help_lists_every_parameter_with_its_range(capsys):
    """`taichi-gear --help` names every --set parameter (the stiffness modulation too) with its allowed range."""
    from taichi_gear.params import PARAM_NAMES, PARAM_RULES
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.startswith("  ") and ln.split()}
    for k in PARAM_NAMES:
        assert k in lines and f"allowed: {PARAM_RULES[k][1]}" in lines[k], k
