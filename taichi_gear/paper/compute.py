"""Compute stage of the paper reproduction: every run of Sects. 3-7 (orbits, transients of Figs. 6-9,
Monte Carlo, the (δ, ε) landscape, impact-rate fluxes, the long Monte Carlo run), written to disk with
``compute_paper``; the figures and the report read only what this stage saved.
"""
from __future__ import annotations

import json
import logging
import math
import shutil
import time
import warnings
from pathlib import Path

import numpy as np

from taichi_gear import CheckpointOptions, SaveOptions, backend, run_pi
from taichi_gear.analysis.compare import compare_dirs
from taichi_gear.dynamics.orbits import SEARCH_SHAPE, WALL_SHAPE, find_orbits, orbits_to_json
from taichi_gear.dynamics.study import FULL, QUICK, run_params
from taichi_gear.ensemble.crossings import mc_crossing_rates, sample_pdf
from taichi_gear.ensemble.montecarlo import run_mc
from taichi_gear.grid import Grid
from taichi_gear.initial import default_init, fig9_init
from taichi_gear.metrics import classify, impact_rates
from taichi_gear.paper.config import (FLUX_RTOL, FLUX_Z_OK, PaperConfig, table1_params, result_done, paper_grid,
                                      json_dump, say_default)
from taichi_gear.paper.data import unreliable
from taichi_gear.paper.landscape import orbit_labels
from taichi_gear.params import GearParams
from taichi_gear.sweep import POINTS_DIR, load_point, point_key, run_sweep, sweep_points


def _flux_verdict(pi, mc, se):
    d = abs(pi - mc)
    return bool(d <= FLUX_Z_OK * se or d <= FLUX_RTOL * max(abs(pi), abs(mc)) or max(abs(pi), abs(mc)) < 1e-4)


# ================================================================================================================
# compute
# ================================================================================================================
def _stationary_options(cfg: PaperConfig, interp="bspline") -> dict:
    # Every map point on the rules of pi --stationary: its own box, cells, step, refinement, error estimate and
    # earned status (``sweep.jobs.stationary_job``); the configuration only caps the nodes
    o = dict(interp=interp, keep_phases=True, standin=cfg.map_standin)
    if cfg.stationary_max_nodes is not None:
        o["max_nodes"] = int(cfg.stationary_max_nodes)
    return o


def _start_cluster(cfg: PaperConfig, say):
    """(client, cluster) of a local Dask cluster on 127.0.0.1: cfg.workers processes, one thread each."""
    from distributed import Client, LocalCluster  # lazy: Dask (~0.7 s), with a scheduler only

    logging.getLogger("distributed").setLevel(logging.ERROR)
    t = time.perf_counter()
    cluster = LocalCluster(n_workers=cfg.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=":0", silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    say(f"local Dask cluster {cluster.scheduler_address} with {cfg.workers} worker processes "
        f"({time.perf_counter() - t:.1f} s to start)")
    return client, cluster


def _compute_deterministic(out: Path, cfg: PaperConfig, say, timings):
    """Orbit searches of Figs. 3-4 (the ``dynamics.study`` runs); the basin maps and stroboscopic clouds of
    ``taichi-gear figures`` are not part of the paper and are left to that command."""

    det_cfg = QUICK if cfg.det_quick else FULL
    d = out / "deterministic"
    d.mkdir(parents=True, exist_ok=True)
    for run, M in det_cfg["orbits"].items():
        path = d / f"orbits_{run}.json"
        if path.exists():
            continue
        t = time.perf_counter()
        res = find_orbits(run_params(run), M, shape=det_cfg["search"] or SEARCH_SHAPE,
                          wall_shape=det_cfg["wall"] or WALL_SHAPE)
        orbits_to_json(res.orbits, path, full=True)
        timings[f"orbits_{run}"] = time.perf_counter() - t
        say(f"orbits {run} (m <= {M}): {res.message} ({timings[f'orbits_{run}']:.1f} s)")


def _compute_transients(out: Path, cfg: PaperConfig, arch, say, timings, progress):

    p = table1_params()
    g = paper_grid(p, cfg)
    runs = []
    for start, init in (("fig6", default_init(p)), ("fig9", fig9_init(p))):
        runs.append((out / f"pi_{start}", init, cfg.transient_periods, 2, 1))
        runs.append((out / f"pi_{start}_long", init, cfg.long_periods, 1, cfg.long_snapshot_every))
    for d, init, periods, spp, every in runs:
        if result_done(d, periods=periods, grid=g.to_dict(), init=init.spec, dt=1.0 / round(1 / cfg.dt),
                 snapshots_per_period=spp, snapshot_every=every):
            continue
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # the diffusion diagnostic is kept in meta
            res = run_pi(p, g, dt=cfg.dt, periods=periods, init=init,
                         save=SaveOptions(out_dir=d, snapshots_per_period=spp, snapshot_every=every),
                         checkpoint=CheckpointOptions(every=min(cfg.checkpoint_every, periods), resume=True),
                         progress=progress, arch=arch)
        timings[d.name] = time.perf_counter() - t
        say(f"{d.name}: {res.message} ({timings[d.name]:.1f} s)")


def _compute_mc(out: Path, cfg: PaperConfig, arch, say, timings, progress):

    p = table1_params()
    g = paper_grid(p, cfg)
    d = out / "mc_fig6"
    T = cfg.transient_periods
    if not result_done(d, periods=T, paths=cfg.mc_paths, grid=g.to_dict(), dt=cfg.mc_dt):
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = run_mc(p, g, dt=cfg.mc_dt, periods=T, paths=cfg.mc_paths, seed=6, init=default_init(p),
                         snapshot_times=[0.0, float(T)], out_dir=d, checkpoint_every=max(1, T // 2), resume=True,
                         progress=progress, arch=arch)
        timings["mc_fig6"] = time.perf_counter() - t
        say(f"mc_fig6: {res.message}")
    cmp_path = out / "fig8_compare.json"
    if not cmp_path.exists() or cmp_path.stat().st_mtime < (d / "result.npz").stat().st_mtime:
        try:
            c = compare_dirs(d, out / "pi_fig6", field="pdf")
            rec = dict(l1=c.l1, verdict=c.verdict, verdicts=c.verdicts, noise=c.noise, method=c.noise_method,
                       calibration=c.calibration, regridded=c.regridded)
        except Exception as e:  # compare.py belongs to another stage; the figure still has the L1 numbers
            rec = dict(error=f"{type(e).__name__}: {e}")
        json_dump(rec, cmp_path)


def _copy_point(src_dir: Path, dst_dir: Path, p: GearParams):
    """Seed a sweep directory with a finished point of another sweep (same job and options): the sweep reuses it."""
    src = src_dir / POINTS_DIR / f"{point_key(p)}.npz"
    dst = dst_dir / POINTS_DIR / f"{point_key(p)}.npz"
    if src.exists() and not dst.exists():
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)


def _compute_sweeps(out: Path, cfg: PaperConfig, arch, say, timings, scheduler, progress):

    base = table1_params()
    opts = _stationary_options(cfg)
    if arch:
        opts["arch"] = arch
    jobs = [("landscape", {"delta": list(cfg.deltas), "eps": list(cfg.epss)}, opts)]
    for interp in ("bspline", "linear"):
        # linear: no stand-in, the λ check shows what that interpolation does itself (bspline: the map's options,
        # so that the map's centre point is reused)
        o = dict(opts, interp=interp) if interp == "bspline" else dict(opts, interp=interp, standin="none")
        jobs.append((f"lambda_{interp}", {"lam": list(cfg.lams)}, o))

    def missing(name, vary, o):
        d = out / name
        for pt in sweep_points(base, vary):
            f = d / POINTS_DIR / f"{pt.key}.npz"
            if not f.exists():
                return True
            try:
                rec = load_point(f)
            except Exception:
                return True
            if rec["options"] != json.loads(json.dumps(o)):
                return True
        return not (d / "sweep.nc").exists()

    todo = [j for j in jobs if missing(*j)]
    if not todo:
        return
    client = cluster = None
    try:
        if scheduler is None:
            client, cluster = _start_cluster(cfg, say)
            sched = client
        else:
            sched = scheduler
        for name, vary, o in todo:
            if name == "lambda_bspline":
                _copy_point(out / "landscape", out / name, base)   # λ = base λ with B-splines is the map's centre
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                ds = run_sweep(base, vary, job="stationary", options=o, out_dir=out / name, scheduler=sched,
                               progress=progress)
            timings[name] = time.perf_counter() - t
            say(f"{name}: {ds.attrs['n_points']} points ({ds.attrs['n_computed']} computed, {ds.attrs['n_reused']} "
                f"reused, {ds.attrs['n_failed']} failed) in {timings[name]:.1f} s")
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _compute_landscape_orbits(out: Path, cfg: PaperConfig, say, timings):

    path = out / "landscape_orbits.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(max_period=cfg.orbit_max_period, shape=list(cfg.orbit_shape),
                    wall=list(cfg.orbit_wall) if cfg.orbit_wall else None)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = table1_params()
    t0 = time.perf_counter()
    n_new = 0
    for d in cfg.deltas:
        for e in cfg.epss:
            p = base.replace(delta=d, eps=e)
            k = point_key(p)
            if k in rec["points"]:
                continue
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                res = find_orbits(p, cfg.orbit_max_period, shape=cfg.orbit_shape, wall_shape=cfg.orbit_wall)
            rec["points"][k] = dict(delta=d, eps=e, stable=orbit_labels(res.orbits),
                                    all=orbit_labels(res.orbits, stable_only=False),
                                    orbits=[o.to_dict() for o in res.orbits], seconds=time.perf_counter() - t)
            n_new += 1
            json_dump(rec, path)
    if n_new:
        timings["landscape_orbits"] = time.perf_counter() - t0
        say(f"deterministic orbits (m <= {cfg.orbit_max_period}) at {n_new} map points "
            f"({timings['landscape_orbits']:.1f} s)")


def _compute_flux(out: Path, cfg: PaperConfig, arch, say, timings):

    path = out / "flux_check.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(paths=cfg.flux_paths, periods=cfg.flux_periods, dt=cfg.mc_dt)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = table1_params()
    backend.ensure(arch)
    t0 = time.perf_counter()
    n_new = 0
    for i, (d, e) in enumerate(cfg.flux_points):
        p = base.replace(delta=d, eps=e)
        k = point_key(p)
        f = out / "landscape" / POINTS_DIR / f"{k}.npz"
        if k in rec["points"] and rec["points"][k].get("source_mtime") == (f.stat().st_mtime if f.exists() else None):
            continue
        if not f.exists():
            continue
        pt = load_point(f)
        if pt["metrics"].get("method") == "MC":     # a stand-in's arrays are its histogram: no PI flux to check
            rec["points"][k] = dict(delta=d, eps=e, standin=True, source_mtime=f.stat().st_mtime)
            say(f"flux check δ={d:g}, ε={e:g}: the map shows a Monte Carlo stand-in there (no PI PDF to check)")
            json_dump(rec, path)
            continue
        g = Grid.from_dict(pt["meta"]["grid"])
        pi = impact_rates(pt["arrays"]["pdf_mean"], g.theta, g.phi, p.beta)
        rng = np.random.default_rng(1000 + i)
        th, ph = sample_pdf(pt["arrays"]["pdf"], g, cfg.flux_paths, rng)
        mc = mc_crossing_rates(p, th, ph, dt=cfg.mc_dt, periods=cfg.flux_periods, rng=rng)
        thp = mc.pop("theta_end")
        mc.pop("phi_end")
        frac = dict(upper=float(np.mean(thp > p.beta)), lower=float(np.mean(thp < -p.beta)))
        r = dict(delta=d, eps=e, pi=pi, mc=mc, mc_mass_end=frac, pi_unreliable=unreliable(pt["metrics"], pt["meta"].get("status")),
                 pi_mass=dict(upper=pt["metrics"]["mass_upper"],
                 lower=pt["metrics"]["mass_lower"]), source_mtime=f.stat().st_mtime,
                 ok_upper=_flux_verdict(pi["upper"], mc["upper"], mc["upper_se"]),
                 ok_lower=_flux_verdict(pi["lower"], mc["lower"], mc["lower_se"]))
        rec["points"][k] = r
        n_new += 1
        say(f"flux check δ={d:g}, ε={e:g}: upper PI {pi['upper']:.4f} vs MC {mc['upper']:.4f} ± {mc['upper_se']:.4f}, "
            f"lower PI {pi['lower']:.4f} vs MC {mc['lower']:.4f} ± {mc['lower_se']:.4f}")
        json_dump(rec, path)
    if n_new:
        timings["flux_check"] = time.perf_counter() - t0


MC_STAND_IN_OK_RELAX = 10.0      # a Monte Carlo stand-in is ok after a burn-in of this many 1/δ (5 × the 2/δ of the
MC_STAND_IN_WARN_RELAX = 2.0     # phase transients), a warning after this many, unreliable before: not relaxed


def _stand_in_status(burn: int, delta: float) -> dict:
    """The status of a Monte Carlo stand-in from its burn-in against the relaxation time 1/δ."""
    need = dict(ok=MC_STAND_IN_OK_RELAX / delta, warning=MC_STAND_IN_WARN_RELAX / delta)
    if burn >= need["ok"]:
        return dict(status="ok", message="all checks passed")
    st = "warning" if burn >= need["warning"] else "unreliable"
    return dict(status=st, message=f"burn-in {burn} periods < {need['ok']:.0f} ({MC_STAND_IN_OK_RELAX:g}/delta): "
                                   f"the ensemble may not have relaxed from the Fig. 6 start")


def _compute_map_mc(out: Path, cfg: PaperConfig, arch, say, timings):
    """Monte Carlo at the map points whose PI solve is ``unreliable`` (under-resolved on the default box): paths
    from the Fig. 6 start, a burn-in of min(mc_map_burn_max, mc_map_relax/δ) periods, then contact occupation and
    entries counted (``mc_crossing_rates``); ``landscape_mc.json``."""

    path = out / "landscape_mc.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(paths=cfg.mc_map_paths, dt=cfg.mc_map_dt, relax=cfg.mc_map_relax, burn_max=cfg.mc_map_burn_max,
                    count=cfg.mc_map_count)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = table1_params()
    t0 = time.perf_counter()
    n_new = 0
    for i, d in enumerate(cfg.deltas):
        for j, e in enumerate(cfg.epss):
            p = base.replace(delta=d, eps=e)
            k = point_key(p)
            f = out / "landscape" / POINTS_DIR / f"{k}.npz"
            if k in rec["points"] or not f.exists():
                continue
            pt = load_point(f)
            if pt["metrics"].get("method") == "MC" or not unreliable(pt["metrics"], pt["meta"].get("status")):
                continue        # the sweep's own stand-in (two starts, its own status) or a trusted PI point
            backend.ensure(arch)
            rng = np.random.default_rng(5000 + 100 * i + j)
            th, ph = default_init(p).sample(cfg.mc_map_paths, rng)
            burn = int(min(cfg.mc_map_burn_max, math.ceil(cfg.mc_map_relax / d)))
            t = time.perf_counter()
            r = mc_crossing_rates(p, th, ph, dt=cfg.mc_map_dt, periods=cfg.mc_map_count, rng=rng, burn_in=burn)
            r.pop("theta_end")
            r.pop("phi_end")
            masses = dict(upper=r["mass_upper"], lower=r["mass_lower"], free=1 - r["mass_upper"] - r["mass_lower"])
            r["regime"] = classify(masses, dict(upper=r["upper"], lower=r["lower"]))
            r.update(delta=d, eps=e, seconds=time.perf_counter() - t, **_stand_in_status(burn, d))
            rec["points"][k] = r
            n_new += 1
            json_dump(rec, path)
            say(f"MC stand-in δ={d:g}, ε={e:g} ({burn} + {cfg.mc_map_count} periods): P(Θ>β) {r['mass_upper']:.3f}, "
                f"entries up {r['upper']:.3g}, low {r['lower']:.3g} per period, {r['regime']} ({r['seconds']:.0f} s); "
                f"{r['status']}")
    if n_new:
        timings["landscape_mc"] = time.perf_counter() - t0


def _compute_long_mc(out: Path, cfg: PaperConfig, arch, say, timings):
    """Table 1 Monte Carlo from the Fig. 6 start over ``long_mc_periods`` (dt = mc_map_dt): contact occupation and
    entries per period in chunks of ``long_mc_chunk`` periods (``long_mc.json``; resumable chunk by chunk)."""

    path = out / "long_mc.json"
    settings = dict(paths=cfg.long_mc_paths, periods=cfg.long_mc_periods, chunk=cfg.long_mc_chunk, dt=cfg.mc_map_dt)
    rec = json.loads(path.read_text()) if path.exists() else {}
    state = out / "long_mc_state.npz"
    if rec.get("settings") != settings:
        rec = dict(settings=settings, t=[], mass_upper=[], mass_lower=[], upper=[], lower=[])
        state.unlink(missing_ok=True)
    done = int(rec["t"][-1]) if rec["t"] else 0
    if done >= cfg.long_mc_periods:
        return
    p = table1_params()
    backend.ensure(arch)
    rng = np.random.default_rng(777 + done)
    if done and state.exists():
        with np.load(state) as f:
            th, ph = f["theta"], f["phi"]
    else:
        done = 0
        rec.update(t=[], mass_upper=[], mass_lower=[], upper=[], lower=[])
        th, ph = default_init(p).sample(cfg.long_mc_paths, rng)
    t0 = time.perf_counter()
    while done < cfg.long_mc_periods:
        n = min(cfg.long_mc_chunk, cfg.long_mc_periods - done)
        r = mc_crossing_rates(p, th, ph, dt=cfg.mc_map_dt, periods=n, rng=rng)
        th, ph = r["theta_end"], r["phi_end"]
        done += n
        for k in ("mass_upper", "mass_lower", "upper", "lower"):
            rec[k].append(r[k])
        rec["t"].append(done)
        np.savez(state, theta=th, phi=ph)
        json_dump(rec, path)
    timings["long_mc"] = time.perf_counter() - t0
    say(f"long MC (Table 1, Fig. 6 start, {cfg.long_mc_paths} paths): P(Θ>β) over the chunk ending at "
        f"t = {rec['t'][-1]}: {rec['mass_upper'][-1]:.3f} ({timings['long_mc']:.0f} s)")


def compute_paper(out, cfg: PaperConfig, *, arch=None, progress=say_default, landscape=True, scheduler=None,
                  stage_progress=False) -> dict:
    """Compute every result of the paper under ``out`` (see the module docstring); finished results are reused.

    Parameters
    ----------
    out : path
    cfg : PaperConfig
    arch : str or None, Taichi arch
    progress : callable(str) for one line per stage
    landscape : bool
        Also the sweeps through Dask (map, Figs. 11-12, λ check), the map orbits and the flux check.
    scheduler : str or distributed.Client or None
        Dask scheduler for the sweeps; None starts a local cluster on 127.0.0.1 (``cfg.workers`` processes).
    stage_progress : bool
        Progress lines of the runs themselves (run_pi, run_mc, run_sweep) on stderr.

    Returns
    -------
    dict stage -> wall seconds of what was computed now (``timings.json`` accumulates them).
    """

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    timings: dict = {}
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    backend.ensure(arch)
    stages = [lambda: _compute_deterministic(out, cfg, say, timings),
              lambda: _compute_transients(out, cfg, arch, say, timings, stage_progress),
              lambda: _compute_mc(out, cfg, arch, say, timings, stage_progress)]
    if landscape:
        stages += [lambda: _compute_sweeps(out, cfg, arch, say, timings, scheduler, stage_progress),
                   lambda: _compute_landscape_orbits(out, cfg, say, timings),
                   lambda: _compute_flux(out, cfg, arch, say, timings),
                   lambda: _compute_map_mc(out, cfg, arch, say, timings),
                   lambda: _compute_long_mc(out, cfg, arch, say, timings)]
    for stage in stages:
        stage()
        # after every stage: what an interrupted run computed keeps its times
        _record_timings(out, cfg, started, dict(timings, compute_total=time.perf_counter() - t0), finished=False)
    timings["compute_total"] = time.perf_counter() - t0
    _record_timings(out, cfg, started, timings, finished=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    return timings


def _record_timings(out: Path, cfg: PaperConfig, started: str, timings: dict, *, finished: bool) -> None:
    """This invocation's entry of ``timings.json`` (one per invocation, keyed by its start), written anew after
    each stage; ``finished`` is the time it ended, or None while it runs (or when it was interrupted)."""
    tpath = out / "timings.json"
    rec = json.loads(tpath.read_text()) if tpath.exists() else {}
    runs = [r for r in rec.get("runs", []) if r.get("started") != started]
    runs.append(dict(config=cfg.name, started=started,
                     finished=time.strftime("%Y-%m-%d %H:%M:%S") if finished else None, **timings))
    rec["runs"] = runs
    json_dump(rec, tpath)
