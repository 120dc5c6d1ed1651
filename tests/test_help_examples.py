"""Every example of every command's ``--help`` runs and ends ok or warning (exit code 0, ``io.EXIT_CODES``).

The examples run in the order of ``ORDER`` in one scratch folder (with ``docs/`` linked in), so that an example
reads what an earlier one wrote, as a user following the help would; each step of an ``a && b`` example is one
``taichi-gear`` call. Examples that take longer than about 30 s on 2 cores, and those that read what such an
example wrote, are behind the ``slow`` marker (``SLOW``, with the measured or stated time).
"""
from __future__ import annotations

import importlib.util
import io
import re
import shlex
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from taichi_gear import cli
from taichi_gear.io import EXIT_CODES, Status
from problems import load_script

ROOT = Path(__file__).resolve().parents[1]
OK_CODES = {EXIT_CODES[Status.OK], EXIT_CODES[Status.WARNING]}
# producers before readers: pi and mc write what compare, plot, summary, animate and export read
ORDER = ("orbits", "pi", "mc", "compare", "demo", "animate", "plot", "summary", "export", "figures", "sweep", "paper")

# example -> why it is slow (seconds on 2 cores at load ~3 where measured); a reader of a slow example's output is slow
SLOW = {
    "taichi-gear orbits --preset low-damping --max-period 4 --json outputs/orbits.json": "43 s at load 3",
    "taichi-gear pi --out outputs/pi --periods 40 --dt 0.25 --set lam=1e-4 --keep-checkpoint": "the demo's time stepping, ~25 s",
    "taichi-gear pi --out outputs/pi --periods 60 --dt 0.25 --set lam=1e-4 --resume": "reads outputs/pi",
    "taichi-gear pi --out outputs/stationary --stationary": "Table 1 stationary, ~40 s",
    "taichi-gear pi --out outputs/stationary --stationary --resume": "reads outputs/stationary",
    "taichi-gear pi --out outputs/stationary --stationary --max-nodes 1e6": "a 1e6-node stationary solve, minutes",
    "taichi-gear mc --paths 1e5 --periods 100 --out outputs/mc_demo": "1e9 path-steps, minutes",
    "taichi-gear mc --stationary --set delta=3e-3 --set lam=1e-4 --paths 1e4 --relax 3000 --out outputs/mc_stationary":
        "2000 periods from two starts, minutes",
    "taichi-gear figures --out outputs/deterministic": "the deterministic figures, over 7 min at load 3",
    "taichi-gear demo --out outputs/demo": "~30 s, and more at load",
    "taichi-gear demo --out outputs/demo --keep-checkpoint && taichi-gear demo --out outputs/demo --periods 80 --resume":
        "two demos",
    "taichi-gear animate outputs/demo/pi": "reads outputs/demo",
    "taichi-gear animate outputs/demo/pi --log --cmap jet": "reads outputs/demo",
    "taichi-gear plot outputs/demo/pi": "reads outputs/demo",
    "taichi-gear plot outputs/demo/pi --time 10.5": "reads outputs/demo",
    "taichi-gear plot outputs/demo/stationary --time 0.25": "reads outputs/demo",
    "taichi-gear plot outputs/mc_demo --mean --log --out mc_mean.png": "reads outputs/mc_demo",
    "taichi-gear plot outputs/demo/stationary --exceedance": "reads outputs/demo",
    "taichi-gear summary outputs/stationary": "reads outputs/stationary",
    "taichi-gear summary outputs/stationary --gear docs/examples/gear.toml": "reads outputs/stationary",
    "taichi-gear summary outputs/stationary --json": "reads outputs/stationary",
    "taichi-gear export outputs/demo/pi": "reads outputs/demo",
    "taichi-gear export outputs/mc_demo --to zarr --out mc.zarr": "reads outputs/mc_demo",
    "taichi-gear sweep --vary delta=1e-3,3e-3 --vary eps=1e-4,1e-3 --job stationary --out outputs/sweep-pi "
    "--map mass_upper --map impacts_upper": "4 stationary solves, a minute",
    "taichi-gear paper --quick --out outputs/paper-quick": "minutes",
    "taichi-gear paper": "the paper in full, ~140 min",
    "taichi-gear paper --plot-only": "reads outputs/paper",
}
# examples that show a refusal on purpose: (example, the exit code, a word of the one-line error)
REFUSALS = {
    # after a finished solve there is no solver state: the help shows how to continue an interrupted one
    "taichi-gear pi --out outputs/stationary --stationary --resume": (2, "--resume"),
}
NEEDS = {"--to zarr": "zarr"}   # an optional package an example needs


def examples() -> list:
    dp = load_script("docs_pages")
    out = []
    for name in ORDER:
        out += [e for e in dp.help_examples(name) if e]
    missing = set(cli.COMMANDS) - set(ORDER)
    assert not missing, f"commands not in ORDER: {missing}"
    return out


EXAMPLES = examples()


def _param(ex):
    marks = [pytest.mark.slow] if ex in SLOW else []
    return pytest.param(ex, marks=marks, id=re.sub(r"\W+", "_", ex.replace("taichi-gear ", ""))[:80])


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    d = tmp_path_factory.mktemp("help_examples")
    (d / "docs").symlink_to(ROOT / "docs")
    return d


@pytest.mark.parametrize("example", [_param(e) for e in EXAMPLES])
def test_help_example_runs_ok_or_warning(example, workspace, monkeypatch):
    for word, module in NEEDS.items():
        if word in example and importlib.util.find_spec(module) is None:
            pytest.skip(f"needs the optional package {module}")
    monkeypatch.chdir(workspace)
    steps = [s.strip() for s in example.split("&&")]
    for i, step in enumerate(steps):
        argv = shlex.split(step)
        assert argv[0] == "taichi-gear", step
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            rc = cli.main(argv[1:] + (["--progress", "none"] if _takes_progress(argv[1]) else []))
        lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
        if example in REFUSALS and i == len(steps) - 1:
            code, word = REFUSALS[example]
            msg = err.getvalue().strip().splitlines()
            assert rc == code and len(msg) == 1 and word in msg[0], (step, rc, err.getvalue())
            continue
        assert rc in OK_CODES, f"{step}: exit {rc}\n{err.getvalue()[-2000:]}\n{out.getvalue()[-2000:]}"
        last = lines[-1].split(":")[0].strip() if lines else ""
        assert last not in ("unreliable", "failed"), f"{step}: {lines[-1]}"


def _takes_progress(command: str) -> bool:
    return command in ("pi", "mc", "demo", "sweep", "paper")


def test_every_slow_entry_is_an_example():
    """A renamed example leaves no stale entry behind (it would run, unmarked, in the default suite)."""
    assert not set(SLOW) - set(EXAMPLES), set(SLOW) - set(EXAMPLES)
    assert not set(REFUSALS) - set(EXAMPLES)
