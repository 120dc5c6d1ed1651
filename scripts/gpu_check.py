#!/usr/bin/env python
"""A GPU ready to measure (issue 31, item 4): the kernel-vs-twin tests on CUDA, then the speed of the PI step
(eqs. 12-18) and of the Monte Carlo kernel (eq. 11), in one summary table and one JSON file.

What it computes, in this order, within ``--budget-s`` seconds (default 280; a size whose predicted time would
overrun its share is skipped and says so):

1. ``tests/test_gpu.py`` (marker ``gpu``, ``TAICHI_GEAR_GPU_TESTS=1``) through pytest in a subprocess: passed,
   failed, errors, skipped (from pytest's JUnit XML).
2. The PI step ``PIOperator.advance(k)`` as ``run_pi`` runs it (Table 1, exact flow, dt = --dt, periodic cache
   'auto', bookkeeping on), bilinear and cubic B-spline, on the grids 256², 512², 1024², 2048², 4096² (every
   kernel compiled beforehand on 32²): the best of REPEATS timings, each at least PI_MIN_SECONDS of steps, as ns
   per node update, node updates/s and achieved bandwidth = bytes_per_step / seconds_per_step. bytes_per_step
   counts the array arguments of the kernels one step launches (``pi_traffic``): every element of an array a
   kernel reads once, of an array it writes once more (of a per-phase array only phase slot k); the stencil
   gathers' re-reads are not counted, so it is a lower bound on the memory traffic. It is set against the card's
   peak bandwidth: 2 x memory clock x bus width from the CUDA driver (cuDeviceGetAttribute), else nvidia-smi's
   clocks.max.memory with the bus width of the card by name, else the card's published peak by name
   (``PEAK_TB_S``); the JSON says which. f32: the PI kernels take f64 arrays only, so "f32: no kernel yet".
   A grid is skipped when ``pathint.check_memory`` (host memory, ``backend.available_memory``) refuses it, or
   when its arrays exceed pathint.MEMORY_FRACTION of the GPU's free memory (nvidia-smi memory.free).
3. ``run_mc`` (table stepper, Fig. 6 start, dt = 0.01, histograms on the 256x128 grid) for 1e6, 1e7, 1e8 paths,
   state f64 and f32, for about MC_PATH_STEPS path-steps (at least one period; fewer periods when the time left
   is short): path-steps/s of the kernel launches after the compiling one (run_mc's meta timings, as
   scripts/bench_mc.py reports them) and of the wall clock. A size is skipped when run_mc's memory rule
   (``montecarlo.max_paths``) would refuse its path chunk.
4. The summary table, and with ``--json FILE`` the whole report: device name, Taichi version, the arch Taichi
   actually used, the peak bandwidth and its source, every row with the fields its figures are computed from.

Exit code: 0 all measured and the tests passed (skipped in --dry-run), 1 a test failed or a size raised, 2 the arch
cannot start (one line: ``gpu_check: ...``).

Run time: at most --budget-s (280 s) plus the start: meant to stay under 5 min on a CUDA machine (not yet run on
one; the GPU tests about 1 min). ``--dry-run`` runs everything on the CPU backend at the smallest sizes (64² grid,
1e4 paths, one repetition, one timed step): 8 CPU-seconds, 17 s wall on 2 shared cores at load 10; it is the smoke
test of tests/test_gpu_check.py.

    python scripts/gpu_check.py [--arch cuda|cpu] [--json outputs/gpu_check.json] [--budget-s 280] [--dt 0.05]
                                [--skip-tests] [--dry-run]
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# ---- tuning constants ----------------------------------------------------------------------------------------
PI_GRIDS = (256, 512, 1024, 2048, 4096)   # square grids n x n
MC_PATHS = (10**6, 10**7, 10**8)
DRY_PI_GRIDS, DRY_MC_PATHS = (64,), (10**4,)
PI_INTERPS = ("bspline", "linear")        # the default interpolation first
PI_MIN_SECONDS = 0.3                      # each timing repetition steps for at least this long
REPEATS = 3                               # timing repetitions per PI case (best taken); 1 in --dry-run
MC_DT = 0.01                              # as scripts/bench_mc.py
MC_PATH_STEPS = 2 * 10**9                 # aim per MC size (periods = this / (paths * steps per period), >= 1)
MC_WARMUP_PATHS = 1000                    # compiling run per precision before the timings
MC_DEVICE_BYTES_PER_PATH = 32             # state + impact/separation counters on the device (montecarlo.BYTES_PER_PATH)
TESTS_TIMEOUT_S = 150                     # the GPU tests: about 1 min; at most this, and at most half the budget
PI_SHARE = 0.55                           # of the budget left after the tests, what PI may plan on (MC gets the rest)
RESERVE_S = 5.0                           # kept back for the summary and the JSON
MC_FILL = 0.5                             # one MC size plans on at most this fraction of its part's time left

# published peak memory bandwidth in TB/s by card (used when the driver cannot be asked); checked in this order
PEAK_TB_S = (("H200", 4.8), ("H100 PCIE", 2.0), ("H100 NVL", 3.9), ("H100", 3.35),   # H100 SXM (HBM3)
             ("A100-SXM4-80GB", 2.039), ("A100 80GB PCIE", 1.935), ("A100", 1.555))  # A100: 1.6-2.0 by model
BUS_WIDTH_BITS = (("H200", 6144), ("H100", 5120), ("A100", 5120))   # for nvidia-smi's clock when the driver is silent
CU_MEMORY_CLOCK_RATE, CU_GLOBAL_MEMORY_BUS_WIDTH = 36, 37           # CUdevice_attribute (kHz, bits)


# ---- the device --------------------------------------------------------------------------------------------------
def peak_from_name(name: str):
    """(TB/s, matched key) of the published peak bandwidth of a card named ``name``, or (None, None)."""
    up = (name or "").upper()
    for key, tb in PEAK_TB_S:
        if key in up:
            return tb, key
    return None, None


def peak_from_clock(clock_mhz: float, bus_bits: int) -> float:
    """Peak bandwidth in bytes/s of a DDR/HBM memory: 2 transfers per clock x bus width."""
    return 2.0 * clock_mhz * 1e6 * bus_bits / 8.0


def query_nvidia_smi() -> dict:
    """GPU 0 from nvidia-smi: name, memory total and free (bytes), max memory clock (MHz); {} without it."""
    fields = ("name", "memory.total", "memory.free", "clocks.max.memory")
    try:
        r = subprocess.run(["nvidia-smi", f"--query-gpu={','.join(fields)}", "--format=csv,noheader,nounits"],
                           capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return {}
    if r.returncode != 0 or not r.stdout.strip():
        return {}
    vals = [v.strip() for v in r.stdout.strip().splitlines()[0].split(",")]
    out = dict(raw=r.stdout.strip().splitlines()[0], name=vals[0])
    for key, v, scale in zip(("memory_total_bytes", "memory_free_bytes", "memory_clock_max_mhz"), vals[1:],
                             (2**20, 2**20, 1)):
        try:
            out[key] = float(v) * scale
        except ValueError:
            pass
    return out


def query_cuda_driver() -> dict:
    """Device 0 from the CUDA driver (libcuda, no context): name, memory clock (MHz), bus width (bits); {} without."""
    try:
        cu = ctypes.CDLL("libcuda.so.1")
        if cu.cuInit(0) != 0:
            return {}
        dev, name, v = ctypes.c_int(), ctypes.create_string_buffer(256), ctypes.c_int()
        if cu.cuDeviceGet(ctypes.byref(dev), 0) != 0 or cu.cuDeviceGetName(name, 256, dev) != 0:
            return {}
        out = dict(name=name.value.decode(errors="replace"))
        for key, attr, scale in (("memory_clock_mhz", CU_MEMORY_CLOCK_RATE, 1e-3),
                                 ("bus_width_bits", CU_GLOBAL_MEMORY_BUS_WIDTH, 1)):
            if cu.cuDeviceGetAttribute(ctypes.byref(v), attr, dev) == 0 and v.value > 0:
                out[key] = v.value * scale
        return out
    except (OSError, AttributeError):
        return {}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def device_info(gpu: bool) -> dict:
    """Name, memory and peak bandwidth (bytes/s, with its source) of the device; the CPU has no peak here."""
    if not gpu:
        return dict(name=_cpu_name(), kind="cpu", peak_bandwidth_Bps=None,
                    peak_source="none: the CPU's memory bandwidth is not looked up")
    smi, drv = query_nvidia_smi(), query_cuda_driver()
    name = drv.get("name") or smi.get("name") or "unknown GPU"
    d = dict(name=name, kind="gpu", nvidia_smi=smi or None, cuda_driver=drv or None,
             memory_total_bytes=smi.get("memory_total_bytes"), memory_free_bytes=smi.get("memory_free_bytes"))
    bus = drv.get("bus_width_bits") or next((b for k, b in BUS_WIDTH_BITS if k in name.upper()), None)
    tb, key = peak_from_name(name)
    if drv.get("memory_clock_mhz") and drv.get("bus_width_bits"):
        d.update(peak_bandwidth_Bps=peak_from_clock(drv["memory_clock_mhz"], drv["bus_width_bits"]),
                 peak_source=f"CUDA driver: 2 x memory clock {drv['memory_clock_mhz']:g} MHz x bus width "
                             f"{drv['bus_width_bits']} bit")
    elif smi.get("memory_clock_max_mhz") and bus:
        d.update(peak_bandwidth_Bps=peak_from_clock(smi["memory_clock_max_mhz"], bus),
                 peak_source=f"nvidia-smi clocks.max.memory {smi['memory_clock_max_mhz']:g} MHz x 2 x bus width "
                             f"{bus} bit (bus width from the table by name)")
    elif tb:
        d.update(peak_bandwidth_Bps=tb * 1e12, peak_source=f"table of published peaks: {key} {tb} TB/s")
    else:
        d.update(peak_bandwidth_Bps=None, peak_source="unknown card: not in the table, driver and nvidia-smi silent")
    if tb and d.get("peak_bandwidth_Bps"):
        d["peak_table_Bps"] = tb * 1e12
    return d


# ---- 1. the GPU tests ---------------------------------------------------------------------------------------------
def run_gpu_tests(enable: bool, timeout_s: float) -> dict:
    """tests/test_gpu.py through pytest in a subprocess (``TAICHI_GEAR_GPU_TESTS=1`` when ``enable``): counts."""
    env = dict(os.environ)
    env.pop("TAICHI_GEAR_GPU_TESTS", None)
    if enable:
        env["TAICHI_GEAR_GPU_TESTS"] = "1"
    out = dict(file="tests/test_gpu.py", enabled=enable, passed=0, failed=0, errors=0, skipped=0, failures=[])
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}", "tests/test_gpu.py"]
        out["command"] = ("TAICHI_GEAR_GPU_TESTS=1 " if enable else "") + "python -m pytest -q tests/test_gpu.py"
        t = time.perf_counter()
        try:
            r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=max(1.0, timeout_s))
        except subprocess.TimeoutExpired:
            out.update(status="timeout", wall_s=time.perf_counter() - t, tail=f"no result within {timeout_s:.0f} s")
            return out
        out.update(wall_s=time.perf_counter() - t, returncode=r.returncode, tail=r.stdout.strip()[-400:])
        if not xml.exists():
            out["status"] = "no result"
            return out
        root = ET.parse(xml).getroot()
        for case in root.iter("testcase"):
            kind = next((c.tag for c in case if c.tag in ("failure", "error", "skipped")), "passed")
            key = {"failure": "failed", "error": "errors"}.get(kind, kind)
            out[key] += 1
            if key in ("failed", "errors"):
                out["failures"].append(case.get("name"))
    bad = out["failed"] + out["errors"]
    out["status"] = "failed" if bad or r.returncode not in (0, 5) else ("ok" if out["passed"] else "skipped")
    return out


# ---- 2. the PI step -----------------------------------------------------------------------------------------------
def pi_traffic(op) -> dict:
    """Bytes one ``op.advance(k)`` moves, by ``kernel.array``: each array argument's elements once if the kernel
    reads it and once more if it writes it (per-phase arrays: the slot k only). Mirrors ``PIOperator.advance``:
    [bspline_prefilter], [flow_nodes without the cache], then on a GPU transport_cached, convolve_phi, row_stats,
    on the CPU (``op.fused_rows``) step_rows, which reads q back from L1 (counted once, as written). The per-row
    bookkeeping (Nθ·NSTAT values) goes to a numpy array, not counted."""
    nth, nph = op.grid.shape
    N, F = nth * nph, 8
    t = {}

    def add(kernel, array, nbytes, mode):
        t[f"{kernel}.{array}"] = int(nbytes) * (("r" in mode) + ("w" in mode))

    if op.interp == "bspline":
        add("bspline_prefilter", "p", N * F, "r")
        add("bspline_prefilter", "c", N * F, "rw")             # the Thomas passes read back what they wrote
        add("bspline_prefilter", "m_th", nth * F, "r")
        add("bspline_prefilter", "m_ph", nph * F, "r")
    if not op.use_cache:
        add("flow_nodes", "ut", N * F, "w")
        add("flow_nodes", "up", N * F, "w")
        add("flow_nodes", "outflag", N, "w")                   # fw_th, fw_ph are not written (store_fw = 0)
    if op.fused_rows:
        add("step_rows", "src", N * F, "r")
        add("step_rows", "q", N * F, "w")
        add("step_rows", "p_new", N * F, "w")
        add("step_rows", "ut", N * F, "r")
        add("step_rows", "up", N * F, "r")
        add("step_rows", "aux", (len(op.noise.weights) + nph) * F, "r")     # noise weights and leak
        add("step_rows", "p_old", N * F, "r")
        add("step_rows", "outflag", N, "r")
        return t                       # rows: a numpy array that the kernel writes in place (Nθ·NSTAT·8 bytes)
    add("transport_cached", "src", N * F, "r")
    add("transport_cached", "q", N * F, "w")
    add("transport_cached", "ut", N * F, "r")
    add("transport_cached", "up", N * F, "r")
    add("convolve_phi", "q", N * F, "r")
    add("convolve_phi", "out", N * F, "w")
    add("convolve_phi", "g", len(op.noise.weights) * F, "r")
    add("row_stats", "p_new", N * F, "rw" if op.clip_negative else "r")
    add("row_stats", "q", N * F, "r")
    add("row_stats", "p_old", N * F, "r")
    add("row_stats", "outflag", N, "r")
    add("row_stats", "leak", nph * F, "r")
    return t                           # rows: a numpy array, as in step_rows


def time_pi_step(op, p0, min_s: float, min_steps: int, repeats: int):
    """(best seconds per step, steps timed in all): ``op.advance`` after one compiling warm-up step."""
    import taichi as ti
    op.load(p0)
    op.advance(0)
    ti.sync()
    best, total, n = math.inf, 0, 1
    for _ in range(repeats):
        m, t0 = 0, time.perf_counter()
        while True:
            op.advance(n % op.K)
            n, m = n + 1, m + 1
            el = time.perf_counter() - t0
            if m >= min_steps and el >= min_s:
                break
        ti.sync()
        best, total = min(best, (time.perf_counter() - t0) / m), total + m
    return best, total


def _gpu_room(need: int, dev: dict):
    """None when ``need`` bytes fit in MEMORY_FRACTION of the GPU's free memory (or it is not known), else why."""
    from taichi_gear.density.pathint import MEMORY_FRACTION
    free = dev.get("memory_free_bytes")
    if free and need > MEMORY_FRACTION * free:
        return (f"needs about {need / 2**30:.1f} GiB; allowed: {MEMORY_FRACTION:.0%} of the GPU's "
                f"{free / 2**30:.1f} GiB free")
    return None


def pi_case(n: int, interp: str, cfg: dict, dev: dict) -> dict:
    """One PI row: grid n x n, ``interp``; timed, or skipped for memory (the reason in the row)."""
    from taichi_gear.density import pathint
    from taichi_gear.grid import default_grid
    from taichi_gear.initial import default_init
    from taichi_gear.params import ParamError, preset
    params = preset("table1")
    grid = default_grid(params, (n, n))
    row = dict(kind="pi", grid=f"{n}x{n}", n_theta=n, n_phi=n, nodes=n * n, interp=interp, dtype="f64",
               flow="exact", dt=cfg["dt"])
    K = round(1 / cfg["dt"])
    cb = pathint.cache_bytes(n * n, K, interp)
    cache = cb if cb <= pathint.CACHE_LIMIT_BYTES else 0
    why = _gpu_room(pathint.FIELD_ARRAYS * 8 * n * n + cache, dev) if cfg["gpu"] else None
    t = time.perf_counter()
    try:
        if why:
            raise ParamError(f"`grid` {n}x{n} {why}")
        op = pathint.PIOperator(params, grid, cfg["dt"], interp, "exact", cache="auto")
    except ParamError as e:
        return dict(row, status="skipped", reason=str(e))
    p0 = default_init(params).pdf(grid)
    s, steps = time_pi_step(op, p0, cfg["pi_min_s"], 1, cfg["repeats"])
    traffic = pi_traffic(op)
    B = sum(traffic.values())
    row.update(status="ok", cache=op.use_cache, repeats=cfg["repeats"], steps_timed=steps, seconds_per_step=s,
               ns_per_node_update=1e9 * s / (n * n), node_updates_per_s=n * n / s, bytes_per_step=B,
               bandwidth_Bps=B / s, traffic=traffic, wall_s=time.perf_counter() - t)
    if op.use_cache:
        row["cache_build_s"] = op.timings["cache_build_s"]
    if dev.get("peak_bandwidth_Bps"):
        row["fraction_of_peak"] = row["bandwidth_Bps"] / dev["peak_bandwidth_Bps"]
    return row


def pi_warmup(dt: float):
    """Compile every PI kernel a sweep may launch (both interpolations, cache on and off) on a 32x32 grid, so that
    the first size's time, from which the next sizes' are predicted, holds no compilation."""
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.grid import default_grid
    from taichi_gear.initial import default_init
    from taichi_gear.params import preset
    params = preset("table1")
    grid = default_grid(params, (32, 32))
    for interp in PI_INTERPS:
        for cache in (True, False):
            op = PIOperator(params, grid, dt, interp, "exact", cache=cache)
            op.load(default_init(params).pdf(grid))
            op.advance(0)


class PIPlan:
    """Predicted wall time of a PI size: per variant of the last measured size, the timing floor (repeats x
    PI_MIN_SECONDS) plus the rest of its wall time scaled by the number of nodes."""

    def __init__(self, floor_s: float):
        self.floor, self.last = floor_s, None

    def predict(self, n: int, left: float) -> float:
        if self.last is None:
            return 0.0
        nodes, walls = self.last
        return sum(self.floor + n * n / nodes * max(0.0, w - self.floor) for w in walls)

    def learn(self, n: int, rows):
        walls = [r["wall_s"] for r in rows if r["status"] == "ok"]
        if walls:
            self.last = (n * n, walls)


# ---- 3. the Monte Carlo kernel ------------------------------------------------------------------------------------
def mc_warmup(precision: str) -> float:
    """A compiling ``run_mc`` (MC_WARMUP_PATHS paths, one period); its kernel rate in path-steps/s: a first guess."""
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.grid import default_grid
    from taichi_gear.params import preset
    p = preset("table1")
    r = run_mc(p, default_grid(p, (256, 128)), dt=MC_DT, periods=1, paths=MC_WARMUP_PATHS, progress=False,
               stepper="table", precision=precision, snapshot_times=[0, 1])
    rate = r.meta["timings"]["path_steps_per_s"]
    if rate > 0 and math.isfinite(rate):
        return rate
    return MC_WARMUP_PATHS / MC_DT / max(r.meta["timings"]["wall_s"], 1e-3)


class MCPlan:
    """Periods and predicted wall time of an MC size from the last measured kernel rate and host time per path:
    about ``path_steps`` path-steps, at least one period, at most what MC_FILL of the time left allows."""

    def __init__(self, rate: float, path_steps: int):
        self.rate, self.host_s_per_path, self.path_steps = rate, 0.0, path_steps

    def periods(self, N: int, left: float) -> int:
        spp = round(1 / MC_DT)
        want = max(1, round(self.path_steps / (N * spp)))
        fit = math.floor((MC_FILL * left - N * self.host_s_per_path) * self.rate / (N * spp))
        return max(1, min(want, fit))

    def predict(self, N: int, left: float) -> float:
        return N * self.host_s_per_path + self.periods(N, left) * N * round(1 / MC_DT) / self.rate

    def learn(self, N: int, rows):
        for r in rows:
            if r["status"] == "ok":
                self.rate, self.host_s_per_path = r["path_steps_per_s"], max(0.0, r["wall_s"] - r["kernel_s"]) / N


def mc_case(N: int, precision: str, periods: int, cfg: dict, dev: dict) -> dict:
    """One MC row: ``run_mc`` with N paths, a ``precision`` state, ``periods``; timed, or skipped for memory."""
    from taichi_gear.ensemble import montecarlo as mc
    from taichi_gear.grid import default_grid
    from taichi_gear.initial import default_init
    from taichi_gear.params import ParamError, preset
    p = preset("table1")
    g = default_grid(p, (256, 128))
    chunk = min(N, mc.DEFAULT_CHUNK_PATHS)
    limit = mc.max_paths(g, mc.DEFAULT_BATCHES, 2)
    row = dict(kind="mc", paths=N, precision=precision, stepper="table", dt=MC_DT, periods=periods,
               chunk_paths=chunk, chunks=-(-N // chunk), max_paths=limit)
    why = _gpu_room(chunk * MC_DEVICE_BYTES_PER_PATH, dev) if cfg["gpu"] else None
    if chunk > limit or why:
        return dict(row, status="skipped", reason=why or (f"a chunk of {chunk} paths exceeds montecarlo.max_paths = "
                                                          f"{limit} (host memory)"))
    t = time.perf_counter()
    try:
        r = mc.run_mc(p, g, dt=MC_DT, periods=periods, paths=N, seed=1, init=default_init(p), progress=False,
                      stepper="table", precision=precision, snapshot_times=[0, periods])
    except ParamError as e:
        return dict(row, status="skipped", reason=str(e))
    wall = time.perf_counter() - t
    tm = r.meta["timings"]
    rate = tm["path_steps_per_s"]
    row.update(path_steps=tm["path_steps"], wall_s=wall, wall_path_steps_per_s=tm["path_steps"] / wall,
               kernel_s=tm["kernel_s"], arch=r.meta["arch"])
    if not (rate > 0 and math.isfinite(rate)):
        return dict(row, status="no timing", reason="no kernel launch after the compiling one")
    return dict(row, status="ok", path_steps_per_s=rate, ns_per_path_step=1e9 / rate)


# ---- the driver -----------------------------------------------------------------------------------------------------
class Budget:
    """Wall-clock budget from the start of the script; ``allows(predicted, until)`` before each new size."""

    def __init__(self, total_s: float):
        self.t0, self.total = time.perf_counter(), float(total_s)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def left(self) -> float:
        return self.total - RESERVE_S - self.elapsed()

    def allows(self, predicted: float, until: float):
        """None when ``predicted`` seconds fit before ``until`` (seconds since the start), else why not."""
        if self.elapsed() + predicted <= until:
            return None
        return f"budget: predicted {predicted:.0f} s, {max(0.0, until - self.elapsed()):.0f} s left of this part"


def sweep(sizes, variants, run, label, plan, budget, until, say):
    """Rows of ``run(size, variant, left)`` for the sizes in order, a size started only when ``plan.predict``
    says it fits before ``until`` (seconds since the start; ``left`` is the time to it), then ``plan.learn``s from
    it; a run that raises is an 'error' row (``label(size, variant)`` and the exception), and the sweep goes on."""
    rows = []
    for size in sizes:
        why = budget.allows(plan.predict(size, until - budget.elapsed()), until)
        done = []
        for v in variants:
            if why:
                done.append(dict(label(size, v), status="skipped", reason=why))
            else:
                try:
                    done.append(run(size, v, until - budget.elapsed()))
                except Exception as e:        # noqa: BLE001  (a Taichi allocation or launch failure: one row)
                    done.append(dict(label(size, v), status="error", reason=f"{type(e).__name__}: {e}"[:300]))
            say(done[-1])
        plan.learn(size, done)
        rows += done
    return rows


def _row_line(r: dict) -> str:
    size = r["grid"] if r["kind"] == "pi" else f"{r['paths']:.0e} paths"
    var = r.get("interp") or r.get("stepper")
    dtype = r.get("dtype") or r.get("precision")
    head = f"{r['kind']:>3} {size:>13} {dtype:>4} {var:>8}"
    if r["status"] != "ok":
        return f"{head}  {r['status']}: {r.get('reason', '')}"
    if r["kind"] == "pi":
        frac = f"{100 * r['fraction_of_peak']:6.1f}" if "fraction_of_peak" in r else "     -"
        return (f"{head}  {r['seconds_per_step'] * 1e3:10.3f} ms/step {r['ns_per_node_update']:9.3f} "
                f"{r['node_updates_per_s']:10.3g} {r['bandwidth_Bps'] / 1e9:8.2f} {frac}  cache "
                f"{'on' if r['cache'] else 'off'}")
    return (f"{head}  {r['kernel_s']:10.3f} s kernel  {r['ns_per_path_step']:9.3f} {r['path_steps_per_s']:10.3g}"
            f"        -      -  {r['periods']} periods, wall {r['wall_path_steps_per_s']:.3g}/s")


def print_summary(rep: dict):
    d, t = rep["device"], rep["tests"]
    peak = d.get("peak_bandwidth_Bps")
    print(f"\n# gpu_check summary: {d['name']}; Taichi {rep['taichi_version']}, arch {rep['arch']} "
          f"(requested {rep['requested_arch']}); peak bandwidth "
          + (f"{peak / 1e12:.3g} TB/s ({d['peak_source']})" if peak else d["peak_source"]))
    print(f"# tests/test_gpu.py: {t['status']}: {t['passed']} passed, {t['failed']} failed, {t['errors']} errors, "
          f"{t['skipped']} skipped" + (f" ({', '.join(t['failures'])})" if t["failures"] else ""))
    print(f"{'':>3} {'size':>13} {'prec':>4} {'variant':>8}  {'time':>18} {'ns/update':>9} {'updates/s':>10} "
          f"{'GB/s':>8} {'%peak':>6}")
    for r in rep["pi"]["f64"] + rep["mc"]["f64"] + rep["mc"]["f32"]:
        print(_row_line(r))
    print(f"pi f32: {rep['pi']['f32']}")
    print(f"# updates: PI node updates or MC path-steps; GB/s: bytes_per_step (the kernels' array arguments, "
          f"pi_traffic) / seconds_per_step; total {rep['elapsed_s']:.0f} s of the {rep['budget_s']:.0f} s budget",
          flush=True)


def _finite(x):
    """The report with every non-finite float replaced by None (the JSON holds finite numbers only)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def measure_pi(grids, cfg: dict, dev: dict, budget: Budget, say) -> list:
    """Step 2: the PI rows, f64 (the kernels' only precision), within PI_SHARE of the budget left."""
    until = budget.elapsed() + PI_SHARE * budget.left()
    pi_warmup(cfg["dt"])

    def label(n, v):
        return dict(kind="pi", grid=f"{n}x{n}", nodes=n * n, interp=v, dtype="f64")
    rows = sweep(grids, PI_INTERPS, lambda n, v, left: pi_case(n, v, cfg, dev), label,
                 PIPlan(cfg["repeats"] * cfg["pi_min_s"]), budget, until, say)
    print("pi f32: no kernel yet", flush=True)
    return rows


def measure_mc(paths, cfg: dict, dev: dict, budget: Budget, say) -> dict:
    """Step 3: the MC rows by state precision, f64 within half the budget left, then f32 within the rest."""
    out = {}
    for prec, share in (("f64", 0.5), ("f32", 1.0)):
        until = budget.elapsed() + share * budget.left()
        plan = MCPlan(mc_warmup(prec), cfg["mc_path_steps"])

        def label(N, v):
            return dict(kind="mc", paths=N, precision=v, stepper="table")
        out[prec] = sweep(paths, (prec,), lambda N, v, left: mc_case(N, v, plan.periods(N, left), cfg, dev), label,
                          plan, budget, until, say)
    return out


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", default="cuda", choices=("cuda", "cpu"), help="backend to measure (default cuda)")
    ap.add_argument("--dry-run", action="store_true", help="CPU backend, smallest sizes, one repetition (seconds)")
    ap.add_argument("--json", default=None, help="write the report here")
    ap.add_argument("--budget-s", type=float, default=280.0, help="total wall-clock budget (default 280)")
    ap.add_argument("--dt", type=float, default=0.05, help="PI step (1/dt an integer; default 0.05)")
    ap.add_argument("--skip-tests", action="store_true", help="leave out tests/test_gpu.py")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    budget = Budget(a.budget_s)
    from taichi_gear import backend
    from taichi_gear.params import ParamError
    arch = "cpu" if a.dry_run else a.arch
    try:
        backend.resolve_arch(arch)
    except ParamError as e:
        print(f"gpu_check: {e}", file=sys.stderr)
        return 2
    gpu = arch != "cpu"
    dev = device_info(gpu)

    def say(row):
        print(_row_line(row), flush=True)
    print(f"# gpu_check: {dev['name']}, arch {arch}{' (dry run)' if a.dry_run else ''}, budget {a.budget_s:.0f} s",
          flush=True)
    if a.skip_tests:
        tests = dict(file="tests/test_gpu.py", status="not run", passed=0, failed=0, errors=0, skipped=0, failures=[])
    else:
        tests = run_gpu_tests(gpu, min(TESTS_TIMEOUT_S, 0.5 * budget.left()))
        print(f"tests/test_gpu.py: {tests['status']}: {tests['passed']} passed, {tests['failed']} failed, "
              f"{tests['errors']} errors, {tests['skipped']} skipped ({tests['wall_s']:.0f} s)", flush=True)
    import taichi as ti
    info = backend.init(arch, "f64", seed=0)
    cfg = dict(gpu=gpu, dt=a.dt, repeats=1 if a.dry_run else REPEATS, pi_min_s=0.0 if a.dry_run else PI_MIN_SECONDS,
               mc_path_steps=0 if a.dry_run else MC_PATH_STEPS)
    pi_rows = measure_pi(DRY_PI_GRIDS if a.dry_run else PI_GRIDS, cfg, dev, budget, say)
    mc_rows = measure_mc(DRY_MC_PATHS if a.dry_run else MC_PATHS, cfg, dev, budget, say)
    rep = dict(script="scripts/gpu_check.py", dry_run=a.dry_run, budget_s=a.budget_s, requested_arch=arch,
               arch=info["arch"], taichi_version=".".join(map(str, ti.__version__)), package_version=_version(),
               device=dev, tests=tests,
               pi=dict(f64=pi_rows, f32="no kernel yet: kernels/pi.py takes f64 arrays only, PIOperator allocates f64"),
               mc=mc_rows, elapsed_s=budget.elapsed())
    print_summary(rep)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(_finite(rep), indent=1, allow_nan=False))
    rows = pi_rows + mc_rows["f64"] + mc_rows["f32"]
    bad_tests = tests["status"] in ("failed", "timeout", "no result") or (gpu and tests["status"] == "skipped")
    return 1 if bad_tests or any(r["status"] == "error" for r in rows) else 0


def _version() -> str:
    from taichi_gear._version import __version__
    return __version__


if __name__ == "__main__":
    sys.exit(main())
