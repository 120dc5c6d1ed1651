"""taichi_gear.progress and --progress: the lines mode prints what the runs always printed, 'none' is silent, 'bar'
writes a tqdm bar with the same quantities (period, mass, ETA); the default follows the terminal, a worker gets
lines; pi, mc, sweep and the stationary solve take the modes."""
import io
import re
import sys
import time

import pytest

from taichi_gear import progress as prog
from taichi_gear.cli import main
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit
from taichi_gear.params import GearParams, ParamError
from taichi_gear.runs import Progress

pytest.importorskip("tqdm")

GRID = Grid(theta_min=-1.2e-3, theta_max=1.2e-3, n_theta=24, phi_min=-6e-3, phi_max=6e-3, n_phi=20)
P, INIT = GearParams(lam=3e-4), GaussInit(mt=0.0, mp=0.0, st=2e-4, sp=1e-3)
# the line of runs.Progress, unchanged since before the modes existed
LINE = re.compile(r"^pi: period [0-9.]+/2 \(\d+%\), mass \d\.\d{6}, elapsed \d+m\d\ds, ETA (\d+m\d\ds|\?)$")


class _Tty(io.StringIO):
    def isatty(self):
        return True


class _Clock:
    """A perf_counter that advances 3 s a call: the lines are due every other call and the text is reproducible."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 3.0
        return self.t


def _run_pi(mode):
    from taichi_gear.density.pathint import run_pi
    return run_pi(P, GRID, dt=0.25, periods=2, init=INIT, progress=mode, diagnostics=False)


def _feed(reporter, total=40, spp=4):
    for done in range(1, total + 1):
        reporter.update(done, f"mass {1 - done * 1e-6:.6f}")
    reporter.update(total, f"mass {1 - total * 1e-6:.6f}", force=True)


# ---- the three modes on a tiny PI run ----------------------------------------------------------------------------
def test_lines_mode_prints_the_lines_of_before(ti_cpu, capsys):
    _run_pi("lines")
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines and all(LINE.match(s) for s in lines), lines
    assert lines[-1].startswith("pi: period 2/2 (100%), mass ")
    _run_pi(True)                      # the old default (progress=True) on a stream that is no terminal: the same
    again = capsys.readouterr().err.strip().splitlines()
    assert again and all(LINE.match(s) for s in again), again


def test_lines_mode_is_runs_progress_character_for_character(monkeypatch):
    a, b = io.StringIO(), io.StringIO()
    monkeypatch.setattr(time, "perf_counter", _Clock())
    _feed(Progress("pi", 40, 4, enabled=True, start=0, stream=a))
    monkeypatch.setattr(time, "perf_counter", _Clock())
    r = prog.period_progress("pi", 40, 4, mode="lines", stream=b)
    assert isinstance(r, Progress)
    _feed(r)
    assert b.getvalue() == a.getvalue() and a.getvalue().count("\n") > 5


def test_none_mode_is_silent(ti_cpu, capsys):
    res = _run_pi("none")
    assert res.arrays["pdf"].shape == (24, 20)
    assert capsys.readouterr().err == ""
    _run_pi(False)
    assert capsys.readouterr().err == ""


def test_bar_mode_writes_a_tqdm_bar_to_a_stringio(ti_cpu, monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    _run_pi("bar")
    text = buf.getvalue()
    assert "\r" in text and "|" in text                                # a redrawn bar, not lines
    last = text.split("\r")[-1].strip()
    assert re.match(r"^pi: 100%\|.*\| period 2/2, mass \d\.\d{6}, elapsed \d\d:\d\d, ETA \d\d:\d\d$", last), last
    assert not LINE.search(text)


def test_bar_has_the_quantities_of_the_lines_and_closes():
    buf = io.StringIO()
    r = prog.period_progress("mc", 40, 4, mode="bar", start=8, stream=buf)
    assert isinstance(r, prog.PeriodBar)
    _feed(r)
    last = buf.getvalue().split("\r")[-1]
    assert "mc: 100%" in last and "period 10/10" in last and "mass 0.999960" in last and "ETA" in last
    assert r.bar is None and not r.update(40, "x", force=True)          # closed at the end; later updates ignored
    assert buf.getvalue().endswith("\n")


# ---- choosing the mode ----------------------------------------------------------------------------------------------
def test_resolve_modes(monkeypatch):
    assert prog.resolve("lines") == "lines" and prog.resolve("none") == "none" and prog.resolve("bar") == "bar"
    assert prog.resolve(False) == "none" and prog.resolve(None) == "none"
    assert prog.resolve(True, io.StringIO()) == "lines" and prog.resolve("auto", io.StringIO()) == "lines"
    assert prog.resolve(True, _Tty()) == "bar"
    monkeypatch.setattr(prog, "in_worker", lambda: True)     # a Dask worker or a worker process: lines
    assert prog.resolve(True, _Tty()) == "lines" and prog.resolve("bar") == "lines"
    with pytest.raises(ParamError, match="progress"):
        prog.resolve("fancy")


def test_in_worker_is_false_here():
    assert prog.in_worker() is False


def test_without_tqdm_a_bar_is_lines(monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)             # import fails as if not installed
    buf = io.StringIO()
    with pytest.warns(RuntimeWarning, match="tqdm"):
        r = prog.period_progress("pi", 4, 4, mode="bar", stream=buf)
    assert isinstance(r, Progress)


# ---- items (sweep points) and stages (the stationary solve) ---------------------------------------------------------
def test_item_progress_modes():
    a = io.StringIO()
    it = prog.ItemProgress("sweep", 2, "lines", stream=a)
    it.say("2 points")
    it.item("delta=1: ok (0.10 s)")
    it.item("delta=2: ok (0.20 s)")
    assert a.getvalue() == "sweep: 2 points\nsweep: [1/2] delta=1: ok (0.10 s)\nsweep: [2/2] delta=2: ok (0.20 s)\n"
    b = io.StringIO()
    it = prog.ItemProgress("sweep", 2, "none", stream=b)
    it.say("x")
    it.item("y")
    assert b.getvalue() == ""
    c = io.StringIO()
    it = prog.ItemProgress("sweep", 2, "bar", stream=c)
    it.item("delta=1: ok (0.10 s)")
    it.say("a note")
    it.item("delta=2: warning (0.20 s)")
    text = c.getvalue()
    assert "sweep: a note\n" in text and "sweep: 100%" in text and "2/2, delta=2: warning (0.20 s)" in text
    assert it.bar is None


def test_stage_reporter_modes():
    seen = []
    assert prog.stage_reporter(seen.append, "stationary")("a") is None and seen == ["a"]
    a = io.StringIO()
    say = prog.stage_reporter("lines", "stationary", stream=a)
    say("solving on 24x16, dt 0.25")
    say.close()
    assert a.getvalue() == "stationary: solving on 24x16, dt 0.25\n"
    b = io.StringIO()
    say = prog.stage_reporter("none", "stationary", stream=b)
    say("x")
    assert b.getvalue() == ""
    c = io.StringIO()
    say = prog.stage_reporter("bar", "stationary", stream=c)
    assert prog.stage_reporter(say, "other") is say                   # a reporter passes through unchanged
    say("solving on 24x16")
    say("error estimate: second solve on 18x12")
    say.close()
    last = c.getvalue().split("\r")[-1]
    assert last.startswith("stationary: error estimate: second solve on 18x12 (stage 2,") and last.endswith("\n")
    lines = []
    prog.stage_reporter("lines", "stationary", lines=lines.append)("mine")
    assert lines == ["mine"]


def test_stationary_solve_takes_the_modes(ti_cpu, capsys, monkeypatch):
    from taichi_gear.density.checked import run_stationary_checked
    p = GearParams(lam=1e-3, delta=3e-2, eps=0.0)
    kw = dict(shape=(24, 16), estimate=False)
    run_stationary_checked(p, progress="lines", **kw)
    err = capsys.readouterr().err
    assert "stationary: solving on 24x16, dt " in err
    run_stationary_checked(p, progress="none", **kw)
    assert "stationary:" not in capsys.readouterr().err
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    run_stationary_checked(p, progress="bar", **kw)
    assert "\rstationary: solving on 24x16" in buf.getvalue() and buf.getvalue().endswith("\n")


def test_run_stationary_takes_the_modes(ti_cpu, capsys):
    from taichi_gear.density.stationary import run_stationary
    p = GearParams(lam=1e-3, delta=3e-2, eps=0.0)
    g = Grid(theta_min=1e-3, theta_max=3.8e-3, n_theta=24, phi_min=-0.0183, phi_max=0.0183, n_phi=16)  # its support
    run_stationary(p, g, dt=0.25, progress="lines")
    assert "stationary: two-level cycle" in capsys.readouterr().err      # the line of the converged cycle
    run_stationary(p, g, dt=0.25, progress="none")
    assert capsys.readouterr().err == ""
    with pytest.raises(ParamError, match="progress"):
        run_stationary(p, g, dt=0.25, progress="fancy")


def test_sweep_takes_the_modes(tmp_path, capsys):
    from taichi_gear.params import preset
    from taichi_gear.sweep import run_sweep
    kw = dict(job="exact", options={"grid": (24, 12)}, workers=0)
    vary = {"delta": [3e-4, 1e-3]}
    run_sweep(preset("unforced"), vary, out_dir=tmp_path / "l", progress="lines", **kw)
    err = capsys.readouterr().err
    assert re.search(r"^sweep: \[1/2\] delta=0.0003: ok \(\d+\.\d\d s\)$", err, re.M), err
    assert re.search(r"^sweep: \[2/2\] ", err, re.M)
    run_sweep(preset("unforced"), vary, out_dir=tmp_path / "n", progress="none", **kw)
    assert capsys.readouterr().err == ""


# ---- the option ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["pi", "mc", "demo", "sweep", "paper"])
def test_every_long_command_has_the_option(command):
    from taichi_gear import cli
    extra = {"pi": ["--out", "x"], "mc": ["--out", "x"], "sweep": ["--out", "x", "--vary", "eps=0"]}
    args = cli.build_parser().parse_args([command, "--progress", "bar"] + extra.get(command, []))
    assert args.progress == "bar"
    with pytest.raises(ParamError, match="--progress"):
        cli.build_parser().parse_args([command, "--progress", "fancy"] + extra.get(command, []))


def test_progress_mode_of_the_options():
    from argparse import Namespace
    from taichi_gear.commands.common import progress_mode
    assert progress_mode(Namespace(progress="bar", quiet=True)) == "none"
    assert progress_mode(Namespace(progress="lines", quiet=False)) == "lines"
    assert progress_mode(Namespace(progress=None, quiet=False)) == prog.default_mode()


@pytest.mark.parametrize("mode", ["lines", "none", "bar"])
def test_pi_command_progress(ti_cpu, tmp_path, capsys, mode):
    argv = ["pi", "--grid", "24x16", "--dt", "0.25", "--periods", "2", "--set", "lam=1e-4", "--accept-unreliable",
            "--error-estimate", "off", "--out", str(tmp_path / "o"), "--progress", mode]
    assert main(argv) == 0
    err = capsys.readouterr().err
    periods = [s for s in err.replace("\r", "\n").splitlines() if s.startswith("pi: ")]
    if mode == "lines":
        assert periods and all(LINE.match(s) for s in periods), err
    elif mode == "none":
        assert periods == []
    else:
        assert "\r" in err and any(s.startswith("pi: 100%|") and "period 2/2" in s for s in periods), err
