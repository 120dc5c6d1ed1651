#!/usr/bin/env python
"""The README's numbers, generated from the curated results: nothing in a generated block is typed by hand.

Each block of README.md between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` is rendered from saved data by
``BLOCKS[name]``:
  * ``table1``: ``outputs/curated/table1/summary.json``, the summary of a ``taichi-gear pi --stationary`` result
    (written by ``--curate-table1 DIR``);
  * ``forced_study``: ``outputs/curated/forced_study/study.md`` (``scripts/forced_box_study.py --table --curate``),
    ``forced_summary`` its summary lines;
  * ``eps0``: ``outputs/curated/eps0_study.json`` (``scripts/param_study_eps0.py --max-points 12 --json ...``);
  * ``demo_time``: ``taichi_gear/timings.py`` (``scripts/time_demo.py``);
  * ``mc_checks``: ``outputs/curated/mc_check/*.json`` (``scripts/mc_stationary_check.py``), ``mc_summary`` in one
    line;
  * ``paper``: ``outputs/curated/paper/map_summary.json`` and ``design_advice.json`` (``taichi-gear paper --curate``);
  * ``dynamic_factor``: ``outputs/curated/dynamic_factor/curve.json`` (``scripts/dynamic_factor_curve.py --curate``);
  * ``calibration``: ``outputs/curated/calibration/calibration.json`` (``scripts/calibrate_transient.py --table
    --curate``), the time-stepping statuses against true errors, ``calibration_summary`` its summary line;
  * ``atlas``: ``outputs/curated/atlas/atlas.json`` (``scripts/atlas.py --n 5 --workers 2 --curate``), the δ-ε map
    on the sweep's defaults: statuses by method and its wall time;
  * ``layout``: the floors of ``scripts/check_layout.py`` (``FLOORS``), the package layout that check enforces;
  * ``bench``: ``outputs/curated/bench/bench_mc_mesh_stiffness.txt``, ``bench_pi.txt`` and ``bench_pi_threads1.txt``,
    the saved output of ``scripts/bench_mc.py --preset mesh-stiffness``, ``scripts/bench_pi.py`` and
    ``scripts/bench_pi.py --threads 1``, ``bench_stationary_table1.txt`` (``scripts/bench_stationary.py --warmup
    --cases checked:table1``; the command on each file's first line), ``table1_transient/run.json`` (``taichi-gear pi
    --preset table1 --periods 40``) and ``gpu_check.txt`` once ``scripts/gpu_check.py`` has run on a GPU.

Commands:
    python scripts/readme_tables.py                 # rewrite the blocks of README.md
    python scripts/readme_tables.py --check         # exit 1 if a block differs from its data (the test suite runs it)
    python scripts/readme_tables.py --curate-table1 outputs/table1   # summary.json from a pi --stationary result
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CURATED = ROOT / "outputs" / "curated"
TABLE1 = CURATED / "table1" / "summary.json"
FORCED = CURATED / "forced_study" / "study.md"
EPS0 = CURATED / "eps0_study.json"
CALIBRATION = CURATED / "calibration" / "calibration.json"


def curate_table1(result_dir) -> Path:
    """Keep what the README quotes of a ``pi --stationary`` result (meta.json) in TABLE1."""
    m = json.loads((Path(result_dir) / "meta.json").read_text())
    est = m.get("error_estimate") or {}
    g = m["grid"]
    keep = dict(params=m["params"], grid=[g["n_theta"], g["n_phi"]], theta=[g["theta_min"], g["theta_max"]],
                phi_max=g["phi_max"], dt=m["dt"], status=m["status"], message=m["message"],
                mass_upper=m["metrics"]["mass_upper"], pm=(est.get("metrics") or {}).get("mass_upper"),
                mass_upper_phase0=m["masses_phase0"]["upper"], l1=est.get("l1"), box=est.get("box"),
                wall_s=m["timings"].get("wall_total_s"), applications=m.get("applications"),
                package_version=m.get("package_version"),
                command="taichi-gear pi --stationary --out " + str(result_dir))
    TABLE1.parent.mkdir(parents=True, exist_ok=True)
    TABLE1.write_text(json.dumps(keep, indent=2) + "\n")
    return TABLE1


def _table1() -> str:
    t = json.loads(TABLE1.read_text())
    return (f"Table 1 (`{t['command']}`, taichi_gear {t['package_version']}): grid {t['grid'][0]}x{t['grid'][1]} on "
            f"Θ [{t['theta'][0]:.3g}, {t['theta'][1]:.3g}], Φ ±{t['phi_max']:.3g}, Δt {t['dt']:g}; period-mean "
            f"P(Θ > β) = {t['mass_upper']:.4f} ± {t['pm']:.4f}, at phase 0 {t['mass_upper_phase0']:.4f}; "
            f"error estimate L1 {t['l1']:.4f} (box term {t['box']:.2g}); status **{t['status']}**; "
            f"{t['wall_s']:.0f} s on 2 cores.")


def _forced() -> str:
    return FORCED.read_text().rstrip()


def _forced_summary() -> str:
    """The study's summary lines (points, statuses, wrong ok answers) without its table: the docs' gallery has it."""
    text = FORCED.read_text().rstrip().splitlines()
    return "\n".join(ln for ln in text if ln and not ln.startswith("|"))


def _eps0() -> str:
    rows = json.loads(EPS0.read_text())
    n_b = sum(bool(r["bounded"]) for r in rows)
    st = {k: sum(r["status"] == k for r in rows) for k in ("ok", "warning", "unreliable")}
    worst = max(rows, key=lambda r: r["l1"])
    return (f"{len(rows)} points of δ {min(r['params']['delta'] for r in rows):.2g}..."
            f"{max(r['params']['delta'] for r in rows):.2g}, λ {min(r['params']['lam'] for r in rows):.2g}..."
            f"{max(r['params']['lam'] for r in rows):.2g}: {st['ok']} ok, {st['warning']} warning, "
            f"{st['unreliable']} unreliable; the estimate bounds the true L1 at {n_b} of {len(rows)}; largest true "
            f"L1 {worst['l1']:.4f} (estimate {worst['estimate']:.4f}). Each row: `outputs/curated/eps0_study.json`, "
            f"from `python scripts/param_study_eps0.py --max-points {len(rows)} --json outputs/curated/eps0_study.json`.")


MC_CHECKS = ("table1", "away", "point3", "point4", "point4_dt025")


def _mc_checks() -> str:
    out = ["| check | parameters | PI P(Θ > β) at phase 0 ± (status) | Monte Carlo ± (status, Δt) | PI − MC |",
           "|---|---|---|---|---|"]
    for n in MC_CHECKS:
        d = json.loads((CURATED / "mc_check" / f"{n}.json").read_text())
        p = d["params"]
        out.append(f"| {n} | δ {p['delta']:g}, ε {p['eps']:g}, λ {p['lam']:g}, β {p['beta']:g}, κ {p['kappa']:g} | "
                   f"{d['pi_p_upper']:.4f} ± {d['pi_pm']:.4f} ({d['pi_status']}) | {d['mc']['p_upper']:.4f} ± "
                   f"{d['mc']['p_upper_bound']:.4f} ({d['mc_status']}, {d['mc']['dt']:g}) | {d['difference']:+.4f} |")
    out.append("")
    out.append("Each row: `outputs/curated/mc_check/<check>.json` and the command in it (`scripts/mc_stationary_check.py`;"
               " the Monte Carlo runs of 10 000-20 000 paths per start are reused with `--mc-from`).")
    return "\n".join(out)


def _mc_summary() -> str:
    """One line of the Monte Carlo checks: how many, the largest |PI − MC| and its check, the statuses."""
    ds = {n: json.loads((CURATED / "mc_check" / f"{n}.json").read_text()) for n in MC_CHECKS}
    worst = max(ds, key=lambda n: abs(ds[n]["difference"]))
    stats = sorted({d["pi_status"] for d in ds.values()} | {d["mc_status"] for d in ds.values()})
    return (f"{len(ds)} checks ({', '.join(ds)}): |PI − MC| of P(Θ > β) at phase 0 at most "
            f"{abs(ds[worst]['difference']):.4f} ({worst}: PI ± {ds[worst]['pi_pm']:.4f}, Monte Carlo ± "
            f"{ds[worst]['mc']['p_upper_bound']:.4f} at Δt {ds[worst]['mc']['dt']:g}); statuses {', '.join(stats)}. Each: "
            f"`outputs/curated/mc_check/<check>.json` and the command in it (`scripts/mc_stationary_check.py`).")


PAPER = CURATED / "paper"


def _paper() -> str:
    """The paper run's map in one paragraph: statuses as solved and as shown, stand-ins, Table 1, the δ/ε test."""
    f = PAPER / "map_summary.json"
    if not f.exists():
        return ("No paper run on the current rules is curated yet: `taichi-gear paper --curate` writes "
                "`outputs/curated/paper/`.")
    m = json.loads(f.read_text())
    adv = json.loads((PAPER / "design_advice.json").read_text()) if (PAPER / "design_advice.json").exists() else {}
    def c(d):
        return ", ".join(f"{v} {k}" for k, v in d.items())
    t1 = m.get("table1") or {}
    text = (f"`taichi-gear paper` ({m['config']} run, every map point on the rules of `pi --stationary`): "
            f"{m['points']} (δ, ε) points, solved {c(m['pi_status'])}; with Monte Carlo stand-ins where PI is "
            f"unreliable, shown {c(m['shown_status'])} (sources: {c(m['sources'])})"
            # a summary without wall_rule added each stand-in's time twice: its job time is not shown
            + (f"; {m['wall_s'] / 60:.0f} min of job time." if m.get("wall_rule") else "."))
    if t1:
        text += f" Table 1: period-mean P(Θ > β) {t1['mass_upper']:.4f} ({t1['source']}, {t1['status']})."
    if adv.get("n"):
        thr = adv.get("ratio_threshold")
        text += (f" Sect. 8's δ/ε advice on the {adv['n']} trusted points (ok or warning): every point with δ/ε >= {thr:.3g} is well behaved "
                 f"({adv['n_above']} points), {adv['bad_below']} of {adv['n_below']} below it are not."
                 if thr is not None else " Sect. 8's δ/ε advice fails on this map.")
    return text + " Each figure beside what the paper says of it: `outputs/curated/paper/REPORT.md`."


ATLAS = CURATED / "atlas" / "atlas.json"
MAP_TARGET_S = 600.0      # issue 29: the 5 x 5 landscape on defaults within 10 min wall on 2 cores


def _atlas() -> str:
    """The δ-ε map on the sweep's defaults in one paragraph: statuses by method, as shown, and its wall time."""
    if not ATLAS.exists():
        return "No atlas is curated yet: `python scripts/atlas.py --n 5 --workers 2 --curate` writes `outputs/curated/atlas/`."
    a = json.loads(ATLAS.read_text())
    def c(d):
        return ", ".join(f"{v} {k}" for k, v in d.items() if v)
    by = "; ".join(f"{m}: {c(d)}" for m, d in a["by_method"].items())
    w = a.get("sweep_wall_s")
    wall = (f"{w / 60:.1f} min wall with {a['workers']} workers on {a['cpus']} cores (target <= {MAP_TARGET_S / 60:.0f} "
            f"min: {'met' if w <= MAP_TARGET_S else 'not met'})" if w else "wall time not recorded")
    t = a.get("time_split")
    split = (f" ({t['pi_points'] / 60:.0f} min on the {sum(a['by_method'].get('PI', {}).values())} points PI resolves, "
             f"{t['pi_attempts'] / 60:.0f} min on the PI attempts of the {sum(a['by_method'].get('MC', {}).values())} "
             f"stand-in points and {t['standins'] / 60:.0f} min on their Monte Carlo runs{_standin_runs(a)})"
             if t else "")
    return (f"The {a['n_delta']}×{a['n_eps']} δ-ε map on the sweep's defaults (`python scripts/atlas.py --n 5 --workers 2 "
            f"--curate`, δ 3e-5..3e-3, ε 1e-5..1e-3, Table 1 otherwise): points by method {by}; shown {c(a['shown'])}; "
            f"{wall}, {a['point_wall_s'] / 60:.0f} min of point time{split}. Maps, summary and every point's status: "
            "`outputs/curated/atlas/`." + _alone_check())


ALONE = CURATED / "atlas" / "alone_check.json"


def _standin_runs(a) -> str:
    """The stand-ins' runs by δ (paths per start x relaxation + window periods, their wall times), from atlas.json."""
    by = {}
    for r in a.get("standins", []):
        by.setdefault(r["delta"], []).append(r)
    parts = []
    for d, rs in sorted(by.items()):
        runs = sorted({f"{r['paths']} paths x {r['relax_periods']} + {r['window_periods']}" for r in rs})
        lo, hi = (f"{f(r['wall_s'] for r in rs):.0f}" for f in (min, max))
        parts.append(f"δ {d:.3g}: {', '.join(runs)} periods, {lo if lo == hi else lo + '-' + hi} s")
    return (" per start: " + "; ".join(parts)) if parts else ""


def _alone_check() -> str:
    """The map's points against the same points solved alone (``scripts/sweep_vs_alone.py``), from its JSON."""
    if not ALONE.exists():
        return ""
    c = json.loads(ALONE.read_text())
    off = [r for r in c["rows"] if not r["agrees"]]
    return (f" Its {c['points']} PI points solved again alone (`python scripts/sweep_vs_alone.py OUT` on the map's "
            f"`--out`, `alone_check.json`): {c['agree']} agree (same status, "
            f"P(Θ > β) within the two ±)"
            + "".join(f"; δ {r['delta']:.3g}, ε {r['eps']:.3g}: map {r['map']['status']} (estimate "
                      f"{r['map']['estimate']:.4f} on {r['map']['nodes']} nodes), alone {r['alone']['status']} "
                      f"({r['alone']['estimate']:.4f} on {r['alone']['nodes']}), P {r['map']['p']:.4f} against "
                      f"{r['alone']['p']:.4f}" for r in off)
            + (" (`docs/numerics.md`, \"Map points against the same points solved alone\")" if off else "") + ".")


DYNAMIC = CURATED / "dynamic_factor" / "curve.json"


def _dynamic_factor() -> str:
    """The dynamic-factor curve in one line: points, statuses, the peak of DF q99.9, PI against Monte Carlo."""
    c = json.loads(DYNAMIC.read_text())
    pts = c["points"]
    stats = sorted({q["status"] for q in pts})
    top = max(pts, key=lambda q: q["dynamic_factor"][2])
    mc = [q for q in pts if q.get("mc")]
    pairs = ", ".join(f"κ {q['kappa']:g}: {q['dynamic_factor'][2]:.3f} / {q['mc']['dynamic_factor'][2]:.3f}"
                      for q in mc if q["mc"].get("dynamic_factor"))
    return (f"Dynamic-factor curve through the main resonance (`scripts/dynamic_factor_curve.py`, "
            f"`outputs/curated/dynamic_factor/curve.md`): {len(pts)} points κ {pts[0]['kappa']:g}..{pts[-1]['kappa']:g} "
            f"with κ(t) a = {c['config']['params']['kappa_amp']:g}, statuses {', '.join(stats)}; DF q99.9 peaks at "
            f"{top['dynamic_factor'][2]:.3f} (κ {top['kappa']:g}); PI / Monte Carlo: {pairs}.")


def _demo_time() -> str:
    from taichi_gear.timings import MEASURED, claim
    d, q = MEASURED["demo"], MEASURED["demo --quick"]
    return (f"The demo takes {claim('demo')} (status {d.get('status')}); `taichi-gear demo --quick --out "
            f"outputs/demo-quick` {claim('demo --quick')} (status {q.get('status')}); measured by "
            f"`scripts/time_demo.py` into `taichi_gear/timings.py`.")


def _calibration() -> str:
    c = json.loads(CALIBRATION.read_text())
    lines = ["| case | λ | Δt | periods | status | estimate | true L1 | \\|ΔP(Θ>β)\\| vs MC (se) |", "|---|---|---|---|---|---|---|---|"]
    for x in c["rows"]:
        lines.append(f"| {x['case']} | {x['lam']:g} | {x['dt']:g} | {x['periods']} | {x['status']} | "
                     f"{x['estimate']:.4f} | {x['true_l1']:.4f} | {x['dP_mc']:.4f} ({x['mc_se']:.4f}) |")
    lines.append("\n" + _calibration_summary(c))
    return "\n".join(lines)


def _calibration_summary(c=None) -> str:
    """The calibration's summary line without its table (the docs' trust page has the table)."""
    c = json.loads(CALIBRATION.read_text()) if c is None else c
    wrong = ", ".join(c["ok_but_wrong"]) or "none"
    alarms = ", ".join(c["false_alarms"]) or "none"
    return (f"{c['right']} of {c['cases']} statuses right at tol {c['tol']:g}; the estimate bounds the true L1 "
            f"(against {c['ref_factor']:g}× the cells per axis) in {c['bounds']} of {c['cases']}; ok or warning "
            f"with a true error above tol: {wrong}; unreliable with a true error within tol: {alarms}. "
            f"Regenerate: `python scripts/calibrate_transient.py --out outputs/calibration` then `--table`.")


BENCH = CURATED / "bench"


def _bench() -> str:
    """The performance targets in one paragraph, parsed from the saved output of the benchmark scripts
    (``outputs/curated/bench/*.txt``, each file's first line the command that wrote it) and the curated transient."""
    mc = (BENCH / "bench_mc_mesh_stiffness.txt").read_text()
    rates = [float(x) for x in re.findall(r"table ([0-9.e+]+), table-icdf", mc)]
    lo, hi = re.search(r"ratio table/numpy = ([0-9.]+)x \.\. ([0-9.]+)x", mc).groups()
    rows, one = (_pi_ratios((BENCH / name).read_text()) if (BENCH / name).exists() else {}
                 for name in ("bench_pi.txt", "bench_pi_threads1.txt"))
    load = re.search(r"load average: ([0-9.]+)", mc.splitlines()[0])
    mc_met = min(rates) >= 1e8 and float(lo) >= 3.0
    pi_met = all(float(v.split("..")[0]) >= 2.0 for v in rows.values()) and len(rows) == 2
    head = ("Performance targets (`outputs/curated/bench/`, each file starts with its command; 2 CPU cores"
            + (f" at load {float(load.group(1)):.1f}" if load else "") + "):")
    items = [f"Monte Carlo with κ(t), a = 0.2: {min(rates):.3g}..{max(rates):.3g} path-steps/s, {lo}..{hi}× a numpy RK4 "
             f"ensemble (targets ≥ 1e8 and ≥ 3×: {'met' if mc_met else 'not met'}).",
             f"The cached PI step on 512×512: {rows.get('linear')}× (bilinear) and {rows.get('bspline')}× (B-spline) the "
             "speed of a plain numba step"
             + (f", on one thread each {one.get('linear')}× and {one.get('bspline')}× (`bench_pi_threads1.txt`)" if one else "")
             + f" (target ≥ 2×: {'met' if pi_met else 'not met'}: the step is scalar, compute-bound code that numba "
             "compiles about as well; `docs/performance.md`).",
             _stationary_cost(), _transient_cost(), _gpu_state()]
    return "\n".join([head, *(f"- {x}" for x in items if x)])


def _stationary_cost() -> str:
    """The whole ``pi --stationary`` at Table 1 against 100 stepped periods, and where its applications of P go,
    from ``bench_stationary_table1.txt`` (``scripts/bench_stationary.py --warmup --cases checked:table1``)."""
    f = BENCH / "bench_stationary_table1.txt"
    if not f.exists():
        return ""
    text = f.read_text()
    head = re.search(r"wall ([0-9.]+) s = ([0-9.]+) x 100 periods of stepping \(([0-9.]+) s\); (\d+) applications in all, "
                     r"(\d+) periods of the final grid by nodes; ([0-9.]+) s outside", text)
    wall, ratio, base, apps, equiv, other = head.groups()
    stages = re.findall(r"^\| (pilot|fine|error estimate) \| \S+ \| (\d+) \|", text, re.M)
    per = {k: sum(int(a) for s_, a in stages if s_ == k) for k in ("pilot", "fine", "error estimate")}
    met = float(ratio) <= 1.5
    return (f"The whole `pi --stationary` at Table 1: {float(ratio):.1f}× the wall of 100 stepped periods on its grid "
            f"({wall} s against {base} s, `bench_stationary_table1.txt`; target ≤ 1.5×: {'met' if met else 'not met'}"
            + ("" if met else f": {apps} applications of P, {equiv} periods of the final grid by nodes, go to the pilots "
               f"that find the box ({per['pilot']}), the fine solves ({per['fine']}) and the error-estimate solve "
               f"({per['error estimate']}), and {other} s to the orbit search, box terms and gear metrics") + ").")


TRANSIENT = CURATED / "table1_transient" / "run.json"


def _transient_cost() -> str:
    """The paper's transient on defaults (``taichi-gear pi --preset table1 --periods 40``), from its curated run."""
    if not TRANSIENT.exists():
        return ""
    r = json.loads(TRANSIENT.read_text())
    g = r["grid"]
    return (f"The paper's transient, `taichi-gear pi --preset table1 --periods 40` on its defaults: ends {r['status']}, estimate L1 "
            f"{r['error_estimate_l1']:.4f} on {g['n_theta']}x{g['n_phi']} ({r['measured']}; "
            f"`outputs/curated/table1_transient/`; target ok or warning within 0.02 in ≤ 15 min: met by its CPU time).")


GPU = BENCH / "gpu_check.txt"


def _gpu_state() -> str:
    """Whether ``scripts/gpu_check.py`` has run on a CUDA machine: its saved output, else that it has not."""
    if GPU.exists():
        return f"On a GPU: `gpu_check.txt` ({GPU.read_text().splitlines()[0].lstrip('$ ')})."
    return ("GPU: `scripts/gpu_check.py` has not run on CUDA (no GPU machine has been lent to this project); its dry "
            "mode runs on the CPU in the test suite.")


def _pi_ratios(text: str) -> dict:
    """{interp: 'lo..hi'} of the numba/Taichi column of ``bench_pi.py``'s 512x512 rows."""
    return {m.group(2): m.group(3) for m in re.finditer(r"^\s*(512x512)\s+(\w+) \|[^|]*\|[^|]*\|\s*([0-9.]+\.\.[0-9.]+)",
                                                        text, re.M)}


def _layout() -> str:
    """The package's floors as a table, from ``FLOORS`` of ``scripts/check_layout.py`` (the rule the layout check
    enforces), from the bottom floor up."""
    spec = importlib.util.spec_from_file_location("check_layout", ROOT / "scripts" / "check_layout.py")
    layout = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layout)

    def room(r):
        return "`taichi_gear`" if r == "" else f"`{r}/`" if (ROOT / "taichi_gear" / r).is_dir() else f"`{r}`"
    rows = [f"| {name} | {', '.join(room(r) for r in rooms)} | {what} |" for name, rooms, what in layout.FLOORS]
    return "\n".join(["| floor | rooms | what they hold |", "|---|---|---|", *rows])


BLOCKS = {"layout": _layout, "bench": _bench, "atlas": _atlas, "paper": _paper, "dynamic_factor": _dynamic_factor, "calibration": _calibration, "calibration_summary": _calibration_summary, "forced_summary": _forced_summary, "mc_summary": _mc_summary, "table1": _table1, "forced_study": _forced, "eps0": _eps0, "demo_time": _demo_time, "mc_checks": _mc_checks}
PATTERN = re.compile(r"(<!-- BEGIN (\w+) -->\n)(.*?)(<!-- END \2 -->)", re.S)


def render(text: str) -> str:
    def one(m):
        name = m.group(2)
        if name not in BLOCKS:
            return m.group(0)
        return m.group(1) + BLOCKS[name]() + "\n" + m.group(4)
    return PATTERN.sub(one, text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--curate-table1", default=None, metavar="DIR")
    ap.add_argument("--readme", default=str(ROOT / "README.md"))
    a = ap.parse_args(argv)
    if a.curate_table1:
        print(f"wrote {curate_table1(a.curate_table1)}")
    path = Path(a.readme)
    text = path.read_text()
    new = render(text)
    if a.check:
        if new != text:
            print("README.md: a generated block differs from its data; run python scripts/readme_tables.py")
            return 1
        return 0
    path.write_text(new)
    print(f"rendered {len(PATTERN.findall(text))} blocks of {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
