"""`taichi-gear pi`: bad input is one line on stderr and exit code 2 before any kernel runs; a tiny run
writes a loadable result; --resume continues a run."""
import numpy as np
import pytest

from taichi_gear import backend
from taichi_gear.cli import main
from taichi_gear.io import read_result

TINY = ["--grid", "16x12", "--dt", "0.25", "--quiet", "--set", "lam=1e-4", "--snapshot-every", "1",
        "--accept-unreliable"]   # a 16x12 grid cannot resolve the PDF: these tests are about the command line


@pytest.mark.parametrize("argv, word", [
    (["--dt", "0.03"], "--dt"),
    (["--dt", "-0.1"], "--dt"),
    (["--dt", "0"], "--dt"),
    (["--periods", "-2"], "--periods"),
    (["--periods", "0"], "--periods"),
    (["--periods", "two"], "--periods"),
    (["--grid", "4x4"], "--grid"),
    (["--grid", "abc"], "--grid"),
    (["--theta-range", "1e-3,-1e-3"], "--theta-range"),
    (["--phi-range", "0,0"], "--phi-range"),
    (["--phi-range", "1"], "--phi-range"),
    (["--theta-range", "-1e-3,1e-3", "--init", "gauss:0.5,0,1e-4,1e-4"], "--init"),
    (["--init", "nonsense"], "--init"),
    (["--interp", "cubic"], "--interp"),
    (["--flow", "euler"], "--flow"),
    (["--snapshots-per-period", "-1"], "--snapshots-per-period"),
    (["--snapshot-every", "0"], "--snapshot-every"),
    (["--dt", "0.25", "--snapshots-per-period", "5"], "--snapshots-per-period"),
    (["--set", "lam=-1"], "lam"),
    (["--preset", "nope"], "preset"),
    (["--max-nodes", "100"], "--max-nodes"),
    (["--max-nodes", "1234.5"], "--max-nodes"),
    (["--grid", "32x32", "--max-nodes", "5000"], "--max-nodes"),
    (["--stationary", "--max-nodes", "1e9"], "--max-nodes"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, no_kernels, argv, word):
    before = dict(backend.info())
    rc = main(["pi", "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err
    assert rc == 2
    lines = [s for s in err.splitlines() if s.strip()]
    assert len(lines) == 1 and word in lines[0], err
    assert backend.info() == before                 # no kernel ran (Taichi not even initialised anew)
    assert not (tmp_path / "o").exists()


def test_missing_out_is_an_error(capsys):
    assert main(["pi"] + TINY) == 2
    assert "--out" in capsys.readouterr().err


def test_tiny_run_writes_a_result_and_resumes(tmp_path, capsys, ti_cpu):
    out = tmp_path / "run"
    assert main(["pi", "--out", str(out), "--periods", "2", "--checkpoint-every", "1", "--keep-checkpoint"] + TINY) == 0
    text = capsys.readouterr().out
    assert "wrote" in text
    arrays, meta = read_result(out)
    for k in ("theta", "phi", "pdf", "pdf_mean", "mass", "snapshots", "snapshot_times", "marg_theta", "marg_phi"):
        assert k in arrays, k
    assert arrays["pdf"].shape == (16, 12) and arrays["mass"].shape == (8,)
    assert arrays["snapshots"].shape == (5, 16, 12) and np.allclose(arrays["snapshot_times"], [0, .5, 1, 1.5, 2])
    assert meta["params"]["lam"] == 1e-4 and meta["dt"] == 0.25 and meta["periods"] == 2
    assert meta["interp"] == "bspline" and meta["flow"] == "exact" and meta["arch"]["arch"]
    assert (out / "checkpoint.npz").exists()
    assert meta["gear"]["window"] == [1.0, 2.0] and meta["gear"]["phases"] == 4    # the last period, every step
    # continue to 3 periods: same as a straight 3-period run
    assert main(["pi", "--out", str(out), "--periods", "3", "--resume"] + TINY) == 0
    straight = tmp_path / "straight"
    assert main(["pi", "--out", str(straight), "--periods", "3"] + TINY) == 0
    a, ma = read_result(out)
    b, mb = read_result(straight)
    assert np.array_equal(a["pdf"], b["pdf"]) and np.array_equal(a["pdf_mean"], b["pdf_mean"])
    assert ma["gear"] == mb["gear"] and ma["gear"]["window"] == [2.0, 3.0]
    assert np.array_equal(a["mass"], b["mass"])


def test_resume_with_other_settings_is_refused(tmp_path, capsys, ti_cpu):
    out = tmp_path / "run"
    assert main(["pi", "--out", str(out), "--periods", "1", "--checkpoint-every", "1", "--keep-checkpoint"] + TINY) == 0
    capsys.readouterr()
    rc = main(["pi", "--out", str(out), "--periods", "2", "--resume", "--interp", "linear"] + TINY)
    assert rc == 2 and "--resume" in capsys.readouterr().err


def test_the_no_kernel_guard_catches_a_kernel_path(tmp_path, no_kernels):
    """The guard of the error-path tests is real: a valid run, which must set up Taichi, trips it."""
    import pytest
    with pytest.raises(AssertionError, match="kernel path was entered"):
        main(["pi", "--out", str(tmp_path / "o")] + TINY)


@pytest.mark.parametrize("stationary", [False, True])
def test_max_nodes_caps_the_automatic_grid(tmp_path, capsys, ti_cpu, stationary):
    """--max-nodes bounds the automatic grid (a refinement's included) and is recorded with the choice."""
    out = tmp_path / "o"
    argv = ["pi", "--preset", "fast-relax", "--max-nodes", "2000", "--quiet", "--accept-unreliable",
            "--error-estimate", "off", "--out", str(out)]
    argv += ["--stationary"] if stationary else ["--periods", "1", "--dt", "0.25"]
    assert main(argv) == 0                      # --accept-unreliable: exit 0 whatever the status (trust.exit_code)
    _, m = read_result(out)
    g = m["grid"]
    assert g["n_theta"] * g["n_phi"] <= 2000
    assert m["choice"]["max_nodes"] == 2000


def test_a_resume_earns_the_status_of_an_uninterrupted_run(tmp_path, capsys, ti_cpu):
    """The error estimate is made again on --resume (it used to be skipped, and a run that ended unreliable
    resumed to 'ok'); a run without an estimate is at best 'warning'."""
    import json
    out = tmp_path / "run"
    args = ["pi", "--out", str(out), "--periods", "2", "--checkpoint-every", "1", "--tol", "1e-6", "--keep-checkpoint"] + TINY
    main(args)
    first = json.loads((out / "meta.json").read_text())
    assert first["status"] == "unreliable" and first["error_estimate"] is not None
    main(args + ["--resume"])
    again = json.loads((out / "meta.json").read_text())
    assert again["status"] == first["status"] and again["reasons"] == first["reasons"]
    assert again["error_estimate"]["l1"] == first["error_estimate"]["l1"]
    off = tmp_path / "off"
    main(["pi", "--out", str(off), "--periods", "1", "--error-estimate", "off"] + TINY)
    meta = json.loads((off / "meta.json").read_text())
    assert meta["error_estimate"] is None and meta["status"] != "ok" and "no error estimate" in meta["reasons"]
    capsys.readouterr()


def test_a_grid_beyond_the_machines_memory_is_one_line(tmp_path, capsys, ti_cpu):
    """The PI arrays are sized before they are allocated: a grid that cannot fit names its figure and the
    machine's memory (it used to end in a Taichi RuntimeError or the OOM killer)."""
    assert main(["pi", "--out", str(tmp_path / "o"), "--grid", "11000x11000", "--periods", "1"]) == 2
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip() and not s.startswith("[Taichi]")]
    assert len(err) == 1 and "--grid 11000x11000 needs about" in err[0] and "GiB" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_finished_run_removes_its_checkpoint_unless_kept(tmp_path, capsys, ti_cpu):
    """The checkpoint is as large as the result: a finished run removes it and says so; --keep-checkpoint keeps
    it, and a --resume of a finished run without it names the option."""
    out = tmp_path / "run"
    assert main(["pi", "--out", str(out), "--periods", "1", "--checkpoint-every", "1"] + TINY) == 0
    assert not (out / "checkpoint.npz").exists() and (out / "result.npz").exists()
    assert "removed checkpoint.npz" in capsys.readouterr().out
    assert main(["pi", "--out", str(out), "--periods", "2", "--resume"] + TINY) == 2
    assert "--keep-checkpoint" in capsys.readouterr().err
    kept = tmp_path / "kept"
    assert main(["pi", "--out", str(kept), "--periods", "1", "--keep-checkpoint"] + TINY) == 0
    assert (kept / "checkpoint.npz").exists()
