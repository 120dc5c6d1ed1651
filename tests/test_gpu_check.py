"""scripts/gpu_check.py, the GPU readiness check (issue 31, item 4), on the CPU: its ``--dry-run`` end to end in a
subprocess (the JSON's structure, every measured number positive and finite, each derived figure equal to the
formula the script states, recomputed from the JSON's own fields), the one-line refusal of ``--arch cuda`` where
CUDA cannot start, the peak-bandwidth table, and the byte count of a PI step against the array arguments of the
kernels that ``PIOperator.advance`` really launches.

Run time: about 20-30 s (the dry run: Taichi start, PI and MC kernels on the CPU, the skipped GPU tests).
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from problems import load_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "gpu_check.py"
REL = 1e-12


def _numbers(x, path=""):
    """(path, value) of every number (not bool) in a JSON value."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, x


@pytest.fixture(scope="module")
def dry_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gpu_check") / "report.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--dry-run", "--json", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return json.loads(out.read_text()), r.stdout


def test_dry_run_report_structure(dry_run):
    rep, stdout = dry_run
    assert rep["dry_run"] is True and rep["requested_arch"] == "cpu" and rep["arch"] in ("x64", "arm64")
    assert rep["taichi_version"].count(".") == 2 and isinstance(rep["device"]["name"], str) and rep["device"]["name"]
    assert "peak_bandwidth_Bps" in rep["device"] and rep["device"]["peak_source"]
    t = rep["tests"]                                        # not enabled on the CPU: collected and skipped
    assert t["status"] == "skipped" and t["enabled"] is False and t["skipped"] >= 1
    assert t["passed"] == t["failed"] == t["errors"] == 0 and t["failures"] == []
    assert rep["pi"]["f32"].startswith("no kernel yet")
    assert [(r["grid"], r["interp"], r["status"]) for r in rep["pi"]["f64"]] == [("64x64", "bspline", "ok"),
                                                                               ("64x64", "linear", "ok")]
    assert [(r["paths"], r["status"]) for r in rep["mc"]["f64"] + rep["mc"]["f32"]] == [(10**4, "ok")] * 2
    assert "gpu_check summary" in stdout and "no kernel yet" in stdout
    for kind in ("pi", "mc"):
        for path, v in _numbers(rep[kind]):
            assert math.isfinite(v) and v > 0, (kind + path, v)
    for path, v in _numbers(rep["device"]):
        assert math.isfinite(v) and v > 0, ("device" + path, v)
    assert 0 < rep["elapsed_s"] <= rep["budget_s"]


def test_dry_run_figures_follow_their_definitions(dry_run):
    """bandwidth = bytes_per_step / seconds_per_step, bytes_per_step = Σ traffic, and the rates, from the JSON."""
    rep, _ = dry_run
    for r in rep["pi"]["f64"]:
        s, nodes = r["seconds_per_step"], r["nodes"]
        assert nodes == r["n_theta"] * r["n_phi"]
        assert r["bytes_per_step"] == sum(r["traffic"].values())
        assert r["bandwidth_Bps"] == pytest.approx(r["bytes_per_step"] / s, rel=REL)
        assert r["ns_per_node_update"] == pytest.approx(1e9 * s / nodes, rel=REL)
        assert r["node_updates_per_s"] == pytest.approx(nodes / s, rel=REL)
        if rep["device"]["peak_bandwidth_Bps"]:
            assert r["fraction_of_peak"] == pytest.approx(r["bandwidth_Bps"] / rep["device"]["peak_bandwidth_Bps"])
        else:
            assert "fraction_of_peak" not in r
    for r in rep["mc"]["f64"] + rep["mc"]["f32"]:
        assert r["ns_per_path_step"] == pytest.approx(1e9 / r["path_steps_per_s"], rel=REL)
        assert r["wall_path_steps_per_s"] == pytest.approx(r["path_steps"] / r["wall_s"], rel=REL)
        assert r["path_steps"] == r["paths"] * r["periods"] * round(1 / r["dt"])


def test_refuses_cuda_in_one_line_without_it():
    from taichi_gear import backend
    if backend.gpu_probe("cuda") is None:
        pytest.skip("CUDA starts here: the refusal is not reachable")
    r = subprocess.run([sys.executable, str(SCRIPT), "--arch", "cuda"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpu_check: ") and "cuda" in lines[0], r.stderr


def test_peak_bandwidth_by_name_and_by_clock():
    gc = load_script("gpu_check")
    assert gc.peak_from_name("NVIDIA H100 80GB HBM3")[0] == 3.35          # the SXM card's name
    assert gc.peak_from_name("NVIDIA H100 PCIe")[0] == 2.0
    assert gc.peak_from_name("NVIDIA H200")[0] == 4.8
    assert 1.5 <= gc.peak_from_name("NVIDIA A100-SXM4-80GB")[0] <= 2.05
    assert 1.5 <= gc.peak_from_name("NVIDIA A100-PCIE-40GB")[0] <= 2.05
    assert gc.peak_from_name("Some Other Card") == (None, None)
    assert gc.peak_from_clock(2619, 5120) == pytest.approx(3.35e12, rel=0.01)   # H100 SXM: HBM3 2619 MHz, 5120 bit
    assert gc.peak_from_clock(1593, 5120) == pytest.approx(2.0e12, rel=0.03)    # H100 PCIe: HBM2e 1593 MHz


class _Recorder:
    """Stands in for ``kernels.pi`` inside a PIOperator: every kernel call is recorded as (name, {array argument:
    (shape, itemsize)}) before it runs."""

    def __init__(self, mod):
        self._mod, self.calls = mod, []

    def __getattr__(self, name):
        import inspect
        f = getattr(self._mod, name)
        if not callable(f) or name.isupper():
            return f
        names = list(inspect.signature(f).parameters)

        def call(*args):
            arrays = {n: (tuple(a.shape), a.to_numpy().dtype.itemsize) for n, a in zip(names, args)
                      if hasattr(a, "shape") and hasattr(a, "to_numpy")}
            self.calls.append((name, arrays))
            return f(*args)
        return call


@pytest.mark.parametrize("interp, cache, clip", [("bspline", True, False), ("linear", False, False),
                                                 ("bspline", False, True)])
@pytest.mark.parametrize("fused", [True, False])           # the CPU's one-pass step, the GPU's three kernels
def test_traffic_counts_the_arguments_of_the_launched_kernels(ti_cpu, interp, cache, clip, fused):
    """``pi_traffic`` names exactly the kernels one ``advance`` launches and, for each, array arguments of it with
    their size once (read or written) or twice (both): per-phase arrays (3 or more dimensions) by one phase slot."""
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.grid import Grid
    from taichi_gear.params import GearParams
    gc = load_script("gpu_check")
    grid = Grid(theta_min=-1.1e-3, theta_max=1.1e-3, n_theta=12, phi_min=-6e-3, phi_max=6e-3, n_phi=10)
    op = PIOperator(GearParams(lam=3e-4), grid, 0.1, interp, "exact", cache=cache, clip_negative=clip)
    op.fused_rows = fused
    op.load(np.ones(grid.shape))
    rec = _Recorder(op._k)
    op._k = rec
    op.advance(3)
    traffic = gc.pi_traffic(op)
    called = {name: arrays for name, arrays in rec.calls}
    assert len(called) == len(rec.calls)                                  # each kernel once per step
    assert {k.split(".")[0] for k in traffic} == set(called)
    for key, nbytes in traffic.items():
        kernel, arg = key.split(".")
        shape, item = called[kernel][arg]
        one = int(np.prod(shape[1:] if len(shape) >= 3 else shape)) * item
        assert nbytes in (one, 2 * one), (key, nbytes, one)
    counted = {tuple(k.split(".")) for k in traffic}
    left_out = {(k, a) for k, arrays in called.items() for a in arrays} - counted
    assert left_out <= {("flow_nodes", "fw_th"), ("flow_nodes", "fw_ph")}, left_out   # written only with store_fw
    p_new = "step_rows.p_new" if fused else "row_stats.p_new"
    assert traffic[p_new] == (1 if fused else 2 if clip else 1) * grid.n_theta * grid.n_phi * 8
