"""The paper end to end (issue 6): every figure of Sects. 3, 6 and 7, the landscape map over (δ, ε), REPORT.md.

Three separate steps, each reading only what the previous one saved under ``out``:

1. ``compute_paper`` writes result directories (``io.save_result`` / sweep point files), reusing every finished one:

   ======================  =====================================================================================
   deterministic/          orbit searches (``orbits.find_orbits``) for Figs. 3-4 (plotted by ``plotting_det``)
   pi_fig6, pi_fig9        PI runs (``pathint.run_pi``, eqs. 12-18) from the Fig. 6 and the Fig. 9 start, snapshots
                           every half period (Figs. 6, 7, 9, animations)
   pi_fig6_long, ..._long  the same starts over ``long_periods`` (Fig. 10), checkpointed and resumable
   mc_fig6                 Monte Carlo (``montecarlo.run_mc``) from the Fig. 6 start on the PI grid (Fig. 8)
   landscape/              a (δ, ε) sweep of the 'stationary' job (``sweep.stationary_job``: dominant eigenvector of
                           the one-period PI operator) through a local Dask cluster; Figs. 11, 12 and the maps
   lambda_bspline/, ...    λ sweeps of the same job with B-spline and bilinear interpolation (the noise check)
   landscape_orbits.json   stable deterministic orbits P(m, n+, n−), m <= ``orbit_max_period``, at every map point
   flux_check.json         impact rates of stationary PDFs (probability flux across ±β, ``analysis.impact_rates``)
                           against crossing counts of Monte Carlo paths sampled from those PDFs
   ======================  =====================================================================================

2. ``plot_paper`` draws the PNG figures (colour bars with values) and the PDF-evolution animations.
3. ``write_report`` writes ``REPORT.md``: each figure beside what the paper says of it, the tables of Figs. 11-12,
   the λ verdict and the δ/ε design-advice test, all numbers read from the saved results.

Configurations (``CONFIGS``): 'full' (256x128 cells, Δt = 0.25, 3000-period runs, a 5x5 map; about 40-60 min on 2
shared CPU cores), 'quick' (96x48, about 90 s on 2 cores; coarse: the numbers are not converged) and 'tiny' (the smoke
test). Δt = 0.25 (K = 4 steps per period) for every PI computation, as measured best for ε > 0 (NUMERICS.md: few
long steps); the flow map is the exact one, the interpolation the cubic B-spline unless stated.
"""
from __future__ import annotations

import json
import math
import shutil
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .params import GearParams, ParamError, preset

__all__ = ["PaperConfig", "CONFIGS", "compute_paper", "unreliable", "plot_paper", "write_report", "make_paper", "curate",
           "mc_crossing_rates", "theta_peaks", "exact_eps0_masses", "sample_pdf", "design_advice", "regime_code", "orbit_labels", "REGIME_CODES",
           "DEFAULT_OUT", "CURATED_DIR"]

# ---- tuning constants ---------------------------------------------------------------------------------------------
DEFAULT_OUT = "outputs/paper"
CURATED_DIR = "outputs/curated/paper"
CURATED_FIGURES = ("fig6_snapshots.png", "fig7_marginals.png", "fig8_mc_vs_pi.png", "fig9_snapshots.png",
                   "fig10_long_runs.png", "fig11_eps.png", "fig12_delta.png", "lambda_check.png",
                   "map_mass_upper.png", "map_impacts_lower.png", "map_regime.png", "map_relaxation_periods.png",
                   "masses_vs_time.png")
CURATED_MAX_BYTES = 300_000      # a curated PNG larger than this is not copied
PEAK_MIN_FRACTION = 0.05         # theta_peaks: a local maximum counts when above this fraction of the maximum ...
PEAK_MIN_PROMINENCE = 0.05       # ... and it rises this fraction of the maximum above the deeper side's minimum
R_NUMERICS = 1.0                 # |r| above this: the interpolation's diffusion exceeds the physical noise
R_SMALL = 0.1                    # |r| below this: numerical diffusion small (diagnostics.R_WARN)
EXACT_QUAD_NODES = 200_001      # exact_eps0_masses: quadrature nodes in Θ
NEG_MASS_FLAG = 0.01             # a stationary PDF with more negative mass than this is flagged under-resolved
FLUX_Z_OK = 4.0                  # flux check passes when |PI − MC| < this × MC standard error ...
FLUX_RTOL = 0.05                 # ... or within this relative difference (PI discretisation error)
LOG_MARGINAL_DECADES = 6         # log rows of the marginal figures show this many decades below the maximum
MAP_FIGSIZE = (12.0, 7.5)        # the map cells of δ = 1.5e-4 / 3e-4 are narrow on the log axis
SNAPSHOT_DPI = 80                # dpi of the multi-panel snapshot figures (keeps the PNGs < 300 KB)
REGIME_CODES = {"permanent contact": 0, "one-sided impacts (upper)": 1, "one-sided impacts (lower)": 2,
                "two-sided impacts": 3}
REGIME_SHORT = {"permanent contact": "contact", "one-sided impacts (upper)": "1-sided up",
                "one-sided impacts (lower)": "1-sided low", "two-sided impacts": "2-sided"}
WELL_BEHAVED = ("permanent contact", "one-sided impacts (upper)")   # Sect. 8: "optimal" and "behaving nicely"


@dataclass(frozen=True)
class PaperConfig:
    """Sizes of one reproduction (see ``CONFIGS``). All PI work uses ``grid`` on the default box, Δt = ``dt``."""

    name: str
    grid: tuple                       # (Nθ, NΦ) of every PI computation (transients, stationary, sweeps)
    dt: float                         # PI step 1/K
    transient_periods: int            # Figs. 6-9 runs (snapshots every half period)
    long_periods: int                 # Fig. 10 runs
    long_snapshot_every: int          # snapshot every this many periods in the long runs
    fig10_times: tuple                # snapshot times of Fig. 10 (periods)
    mc_paths: int                     # Fig. 8
    mc_dt: float
    deltas: tuple                     # map / Fig. 12 values (Fig. 12 at eps = base eps)
    epss: tuple                       # map / Fig. 11 values (Fig. 11 at delta = base delta)
    lams: tuple                       # noise check
    orbit_max_period: int             # deterministic overlay of the map
    orbit_shape: tuple                # find_orbits start grid per map point
    orbit_wall: tuple
    det_quick: bool                   # plotting_det QUICK settings for Figs. 3-4
    flux_points: tuple                # (delta, eps) points of the flux check
    flux_paths: int
    flux_periods: int
    workers: int                      # local Dask workers (processes, one thread each)
    anim_max_frames: int = 60
    checkpoint_every: int = 250
    mc_map_paths: int = 4000          # MC stand-in at map points where the PI solve is unreliable ...
    mc_map_dt: float = 0.5
    mc_map_relax: float = 4.0         # ... burn-in min(mc_map_burn_max, mc_map_relax/δ) periods from the Fig. 6 start ...
    mc_map_burn_max: int = 3000
    mc_map_count: int = 20            # ... then entries and occupation counted over this many periods
    long_mc_paths: int = 2000         # Table 1 MC from the Fig. 6 start far beyond Fig. 10 (does it reach the
    long_mc_periods: int = 20000      # stationary PI PDF?), occupation and entries per chunk of
    long_mc_chunk: int = 500          # this many periods

    def to_dict(self) -> dict:
        return asdict(self)


_FIG_DELTAS = (3e-5, 1.5e-4, 3e-4, 1.5e-3, 3e-3)      # Fig. 12
_FIG_EPSS = (1e-5, 5e-5, 1e-4, 5e-4, 1e-3)            # Fig. 11
_FIG_LAMS = (1e-4, 1e-5, 1e-6)                       # Sect. 6.2, the noise-intensity check
CONFIGS = {
    "full": PaperConfig(name="full", grid=(256, 128), dt=0.25, transient_periods=20, long_periods=3000,
                        long_snapshot_every=100, fig10_times=(1000, 2000, 3000), mc_paths=200_000, mc_dt=0.05,
                        deltas=_FIG_DELTAS, epss=_FIG_EPSS, lams=_FIG_LAMS, orbit_max_period=2, orbit_shape=(64, 96),
                        orbit_wall=(24, 24), det_quick=False,
                        flux_points=((3e-4, 1e-4), (3e-5, 1e-4), (3e-4, 1e-3), (3e-3, 1e-4)),
                        flux_paths=20_000, flux_periods=10, workers=2),
    "quick": PaperConfig(name="quick", grid=(96, 48), dt=0.25, transient_periods=10, long_periods=300,
                         long_snapshot_every=10, fig10_times=(100, 200, 300), mc_paths=20_000, mc_dt=0.05,
                         deltas=(3e-5, 3e-4, 3e-3), epss=(1e-5, 1e-4, 1e-3), lams=_FIG_LAMS, orbit_max_period=1,
                         orbit_shape=(32, 48), orbit_wall=(16, 16), det_quick=True,
                         flux_points=((3e-4, 1e-4),), flux_paths=4000, flux_periods=4, workers=2, anim_max_frames=30,
                         mc_map_paths=1000, mc_map_burn_max=500, mc_map_count=5, long_mc_paths=1000,
                         long_mc_periods=2000, long_mc_chunk=250),
    "tiny": PaperConfig(name="tiny", grid=(40, 24), dt=0.25, transient_periods=3, long_periods=12,
                        long_snapshot_every=4, fig10_times=(4, 8, 12), mc_paths=2000, mc_dt=0.05,
                        deltas=(3e-4, 3e-3), epss=(1e-4, 1e-3), lams=(1e-5, 1e-6), orbit_max_period=1,
                        orbit_shape=(16, 24), orbit_wall=None, det_quick=True, flux_points=((3e-4, 1e-4),),
                        flux_paths=1000, flux_periods=2, workers=2, anim_max_frames=8, checkpoint_every=4,
                        mc_map_paths=500, mc_map_burn_max=50, mc_map_count=2, long_mc_paths=200,
                        long_mc_periods=20, long_mc_chunk=10),
}


def _say_default(s):
    print(f"paper: {s}", file=sys.stderr, flush=True)


def _base() -> GearParams:
    return preset("table1")


def _grid(p: GearParams, cfg: PaperConfig):
    from .grid import default_grid
    return default_grid(p, cfg.grid)


def _json_dump(obj, path: Path):
    from .io import _jsonable
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(obj), indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def _done(d: Path, **expect) -> bool:
    """A finished result directory whose meta has the expected values (grid compared as dict)."""
    if not (d / "result.npz").exists() or not (d / "meta.json").exists():
        return False
    try:
        meta = json.loads((d / "meta.json").read_text())
    except (OSError, ValueError):
        return False
    return all(meta.get(k) == v for k, v in expect.items())


# ================================================================================================================
# analysis helpers (pure numpy; tested)
# ================================================================================================================
def theta_peaks(x, m, *, min_fraction=PEAK_MIN_FRACTION, min_prominence=PEAK_MIN_PROMINENCE) -> list:
    """Positions of the modes of a 1-D density ``m`` on nodes ``x`` (e.g. the Θ marginal; Fig. 7 "two peaks").

    A mode is a local maximum (``scipy.signal.find_peaks``; a plateau counts once, at its middle) higher than
    ``min_fraction`` × max and with a topographic prominence of at least ``min_prominence`` × max. Returns the x of
    the modes, by decreasing height.
    """
    from scipy.signal import find_peaks

    m = np.asarray(m, dtype=float)
    x = np.asarray(x, dtype=float)
    if m.ndim != 1 or m.shape != x.shape or m.size < 3:
        raise ParamError("theta_peaks: x and m must be 1-D arrays of the same length >= 3")
    top = float(np.nanmax(m))
    if not top > 0:
        return []
    # pad with the edge minimum so that a maximum on the first or last node is found too
    lo = min(float(m.min()), 0.0)
    mp = np.concatenate([[lo], m, [lo]])
    idx, props = find_peaks(mp, height=min_fraction * top, prominence=min_prominence * top, plateau_size=1)
    centre = (props["left_edges"] + props["right_edges"]) / 2.0 - 1.0
    xs = np.interp(centre, np.arange(x.size), x)
    order = np.argsort(-props["peak_heights"], kind="stable")
    return [float(xs[k]) for k in order]


def regime_code(regime: str) -> int:
    """Number of a regime string of ``analysis.classify`` (``REGIME_CODES``); −1 for an unknown one."""
    return REGIME_CODES.get(str(regime), -1)


def orbit_labels(orbits, stable_only=True) -> list:
    """Sorted distinct labels P(m,n+,n−) of ``orbits`` (``orbits.Orbit`` or their dicts)."""
    labs = set()
    for o in orbits:
        d = o if isinstance(o, dict) else o.to_dict()
        if stable_only and not d["stable"]:
            continue
        labs.add((d["m"], d["n_plus"], d["n_minus"]))
    return [f"P({m},{a},{b})" for m, a, b in sorted(labs)]


def design_advice(points) -> dict:
    """Test Sect. 8's advice "high δ/ε gives a well-behaved gear" on map points.

    Parameters
    ----------
    points : list of dict with delta, eps, regime, mass_upper, impacts_upper, impacts_lower

    Returns
    -------
    dict
        ratio_threshold: the smallest δ/ε R* such that every point with δ/ε >= R* is well behaved (``WELL_BEHAVED``:
        permanent contact or one-sided upper impacts), None if the point of largest ratio is not; n_above,
        n_below and bad_below (not well-behaved points with δ/ε < R*); good_below; spearman rank correlations
        of log δ/ε with mass_upper and with the two-sidedness impacts_lower/impacts_upper (rho, p); diagonals:
        for every δ/ε shared by >= 2 points, the spread (max − min) of mass_upper and of the two-sidedness and
        whether the regime is the same; spread_all: the same spreads over all points (the diagonal spreads
        being much smaller says that δ/ε alone sets the behaviour, Sect. 7).
    """
    from scipy.stats import spearmanr

    pts = [dict(p, ratio=p["delta"] / p["eps"]) for p in points if p["eps"] > 0 and np.isfinite(p["mass_upper"])]
    if not pts:
        return dict(n=0)
    for p in pts:
        hi = max(p["impacts_upper"], 1e-300)
        p["two_sided"] = float(max(p["impacts_lower"], 0.0) / hi)
        p["good"] = p["regime"] in WELL_BEHAVED
    for p in pts:
        p["rkey"] = round(math.log10(p["ratio"]), 6)     # equal ratios compare equal despite rounding
    pts.sort(key=lambda p: p["rkey"])
    thr = thr_key = None
    for key in sorted({p["rkey"] for p in pts}):
        if all(q["good"] for q in pts if q["rkey"] >= key):
            thr_key = key
            thr = min(p["ratio"] for p in pts if p["rkey"] == key)
            break
    below = [p for p in pts if thr_key is None or p["rkey"] < thr_key]
    out = dict(n=len(pts), ratio_threshold=thr, n_above=len(pts) - len(below), n_below=len(below),
               bad_below=sum(not p["good"] for p in below), good_below=sum(p["good"] for p in below))
    lr = np.log([p["ratio"] for p in pts])
    if len(pts) >= 3:
        for key in ("mass_upper", "two_sided"):
            v = np.array([p[key] for p in pts])
            if np.ptp(v) > 0:
                rho, pv = spearmanr(lr, v)
                out[f"spearman_{key}"] = dict(rho=float(rho), p=float(pv))
    groups = {}
    for p in pts:
        groups.setdefault(p["rkey"], []).append(p)
    diags = []
    for key, g in sorted(groups.items()):
        if len(g) < 2:
            continue
        mu = [q["mass_upper"] for q in g]
        ts = [q["two_sided"] for q in g]
        diags.append(dict(ratio=g[0]["ratio"], points=[(q["delta"], q["eps"]) for q in g],
                          mass_upper=mu, two_sided=ts, regimes=[q["regime"] for q in g],
                          spread_mass_upper=float(np.ptp(mu)), spread_two_sided=float(np.ptp(ts)),
                          same_regime=len({q["regime"] for q in g}) == 1))
    out["diagonals"] = diags
    out["spread_all"] = dict(mass_upper=float(np.ptp([p["mass_upper"] for p in pts])),
                             two_sided=float(np.ptp([p["two_sided"] for p in pts])))
    out["points"] = [dict(delta=p["delta"], eps=p["eps"], ratio=p["ratio"], regime=p["regime"],
                          mass_upper=p["mass_upper"], two_sided=p["two_sided"], good=p["good"]) for p in pts]
    return out


def sample_pdf(pdf, grid, n: int, rng):
    """``n`` states drawn from the node values ``pdf`` (Nθ, NΦ) (negative values clipped): a cell by its mass,
    then uniformly inside the cell. Returns (theta (n,), phi (n,))."""
    w = np.clip(np.asarray(pdf, dtype=float), 0, None).ravel()
    if not w.sum() > 0:
        raise ParamError("sample_pdf: the PDF has no positive mass")
    idx = rng.choice(w.size, size=int(n), p=w / w.sum())
    i, j = np.unravel_index(idx, grid.shape)
    th = grid.theta[i] + (rng.random(n) - 0.5) * grid.dtheta
    ph = grid.phi[j] + (rng.random(n) - 0.5) * grid.dphi
    return th, ph


def mc_crossing_rates(p: GearParams, theta, phi, *, dt: float, periods: int, rng, engine="taichi",
                      burn_in: int = 0) -> dict:
    """Entries per period into Θ > β and Θ < −β of Monte Carlo paths from the given phase-0 states.

    The paths take the exact-flow RKM step of eq. (16) (``flowmap.flow_events``: the deterministic flow over Δt
    with every entry into contact counted) followed by Φ += λ√Δt Z: ``burn_in`` whole periods uncounted, then
    ``periods`` counted. For states sampled from a periodic stationary PDF the expected count per period is the
    probability flux across ±β of that PDF (``analysis.impact_rates`` of its period average), which this measures
    independently.

    Returns dict(upper, lower, upper_se, lower_se (standard errors over paths), mass_upper, mass_lower (fractions
    of the paths in each contact, averaged over the K counted phases of every counted period), paths, periods,
    burn_in, dt, steps, theta_end, phi_end).
    """
    from .flowmap import flow_events
    from .pathint import steps_per_period

    K = steps_per_period(dt)
    dt = 1.0 / K
    th = np.array(theta, dtype=float)
    ph = np.array(phi, dtype=float)
    n = th.size
    cp = np.zeros(n)
    cm = np.zeros(n)
    occ = np.zeros(2)
    sd = p.lam * math.sqrt(dt)
    n0 = int(burn_in) * K
    for s in range(n0 + int(periods) * K):
        th, ph, a, b = flow_events(th, ph, (s % K) * dt, dt, p, engine=engine)
        if s >= n0:
            cp += a
            cm += b
        if sd > 0:
            ph = ph + sd * rng.standard_normal(n)
        if s >= n0:
            occ += (np.mean(th > p.beta), np.mean(th < -p.beta))
    T = float(periods)
    up, lo = cp / T, cm / T
    occ /= max(int(periods) * K, 1)
    return dict(upper=float(up.mean()), lower=float(lo.mean()), upper_se=float(up.std(ddof=1) / math.sqrt(n)),
                lower_se=float(lo.std(ddof=1) / math.sqrt(n)), mass_upper=float(occ[0]), mass_lower=float(occ[1]),
                paths=int(n), periods=int(periods), burn_in=int(burn_in), dt=dt, steps=n0 + int(periods) * K,
                theta_end=th, phi_end=ph)


def unreliable(metrics) -> bool:
    """A stationary PI solve whose metrics are not to be used: negative mass > NEG_MASS_FLAG, a non-finite
    metric, or a solver status other than 'ok' (e.g. a complex dominant eigenvalue)."""
    neg = metrics.get("negative_mass", 0.0)
    vals = [metrics.get(k, 0.0) for k in ("mass_upper", "impacts_upper", "impacts_lower")]
    return bool(not all(np.isfinite(vals)) or (neg is not None and neg > NEG_MASS_FLAG)
                or str(metrics.get("solver_status", "ok")) != "ok")


def _flux_verdict(pi, mc, se):
    d = abs(pi - mc)
    return bool(d <= FLUX_Z_OK * se or d <= FLUX_RTOL * max(abs(pi), abs(mc)) or max(abs(pi), abs(mc)) < 1e-4)


# ================================================================================================================
# compute
# ================================================================================================================
def _stationary_options(cfg: PaperConfig, interp="bspline") -> dict:
    return dict(grid=list(cfg.grid), dt=cfg.dt, interp=interp, keep_phases=True)


def _start_cluster(cfg: PaperConfig, say):
    """(client, cluster) of a local Dask cluster on 127.0.0.1: cfg.workers processes, one thread each."""
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    t = time.perf_counter()
    cluster = LocalCluster(n_workers=cfg.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=":0", silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    say(f"local Dask cluster {cluster.scheduler_address} with {cfg.workers} worker processes "
        f"({time.perf_counter() - t:.1f} s to start)")
    return client, cluster


def _compute_deterministic(out: Path, cfg: PaperConfig, say, timings):
    """Orbit searches of Figs. 3-4 (the ``plotting_det`` runs); the basin maps and stroboscopic clouds of
    ``taichi-gear figures`` are not part of the paper and are left to that command."""
    from .orbits import SEARCH_SHAPE, WALL_SHAPE, find_orbits, orbits_to_json
    from .plotting_det import FULL, QUICK, run_params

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
    from .initial import default_init, fig9_init
    from .pathint import run_pi

    p = _base()
    g = _grid(p, cfg)
    runs = []
    for start, init in (("fig6", default_init(p)), ("fig9", fig9_init(p))):
        runs.append((out / f"pi_{start}", init, cfg.transient_periods, 2, 1))
        runs.append((out / f"pi_{start}_long", init, cfg.long_periods, 1, cfg.long_snapshot_every))
    for d, init, periods, spp, every in runs:
        if _done(d, periods=periods, grid=g.to_dict(), init=init.spec, dt=1.0 / round(1 / cfg.dt),
                 snapshots_per_period=spp, snapshot_every=every):
            continue
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # the diffusion diagnostic is kept in meta
            res = run_pi(p, g, dt=cfg.dt, periods=periods, init=init, snapshots_per_period=spp, snapshot_every=every,
                         out_dir=d, checkpoint_every=min(cfg.checkpoint_every, periods), resume=True,
                         progress=progress, arch=arch)
        timings[d.name] = time.perf_counter() - t
        say(f"{d.name}: {res.message} ({timings[d.name]:.1f} s)")


def _compute_mc(out: Path, cfg: PaperConfig, arch, say, timings, progress):
    from .initial import default_init
    from .montecarlo import run_mc

    p = _base()
    g = _grid(p, cfg)
    d = out / "mc_fig6"
    T = cfg.transient_periods
    if not _done(d, periods=T, paths=cfg.mc_paths, grid=g.to_dict(), dt=cfg.mc_dt):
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
            from .compare import compare_dirs
            c = compare_dirs(d, out / "pi_fig6", field="pdf")
            rec = dict(l1=c.l1, verdict=c.verdict, verdicts=c.verdicts, noise=c.noise, method=c.noise_method,
                       calibration=c.calibration, regridded=c.regridded)
        except Exception as e:  # compare.py belongs to another stage; the figure still has the L1 numbers
            rec = dict(error=f"{type(e).__name__}: {e}")
        _json_dump(rec, cmp_path)


def _copy_point(src_dir: Path, dst_dir: Path, p: GearParams):
    """Seed a sweep directory with a finished point of another sweep (same job and options): the sweep reuses it."""
    from .sweep import POINTS_DIR, point_key
    src = src_dir / POINTS_DIR / f"{point_key(p)}.npz"
    dst = dst_dir / POINTS_DIR / f"{point_key(p)}.npz"
    if src.exists() and not dst.exists():
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)


def _compute_sweeps(out: Path, cfg: PaperConfig, arch, say, timings, scheduler, progress):
    from .sweep import POINTS_DIR, load_point, run_sweep, sweep_points

    base = _base()
    opts = _stationary_options(cfg)
    if arch:
        opts["arch"] = arch
    jobs = [("landscape", {"delta": list(cfg.deltas), "eps": list(cfg.epss)}, opts)]
    for interp in ("bspline", "linear"):
        o = dict(opts, interp=interp)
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
    from .orbits import find_orbits
    from .sweep import point_key

    path = out / "landscape_orbits.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(max_period=cfg.orbit_max_period, shape=list(cfg.orbit_shape),
                    wall=list(cfg.orbit_wall) if cfg.orbit_wall else None)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = _base()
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
            _json_dump(rec, path)
    if n_new:
        timings["landscape_orbits"] = time.perf_counter() - t0
        say(f"deterministic orbits (m <= {cfg.orbit_max_period}) at {n_new} map points "
            f"({timings['landscape_orbits']:.1f} s)")


def _compute_flux(out: Path, cfg: PaperConfig, arch, say, timings):
    from . import backend
    from .analysis import impact_rates
    from .grid import Grid
    from .sweep import POINTS_DIR, load_point, point_key

    path = out / "flux_check.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(paths=cfg.flux_paths, periods=cfg.flux_periods, dt=cfg.mc_dt)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = _base()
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
        g = Grid.from_dict(pt["meta"]["grid"])
        pi = impact_rates(pt["arrays"]["pdf_mean"], g.theta, g.phi, p.beta)
        rng = np.random.default_rng(1000 + i)
        th, ph = sample_pdf(pt["arrays"]["pdf"], g, cfg.flux_paths, rng)
        mc = mc_crossing_rates(p, th, ph, dt=cfg.mc_dt, periods=cfg.flux_periods, rng=rng)
        thp = mc.pop("theta_end")
        mc.pop("phi_end")
        frac = dict(upper=float(np.mean(thp > p.beta)), lower=float(np.mean(thp < -p.beta)))
        r = dict(delta=d, eps=e, pi=pi, mc=mc, mc_mass_end=frac, pi_unreliable=unreliable(pt["metrics"]),
                 pi_mass=dict(upper=pt["metrics"]["mass_upper"],
                 lower=pt["metrics"]["mass_lower"]), source_mtime=f.stat().st_mtime,
                 ok_upper=_flux_verdict(pi["upper"], mc["upper"], mc["upper_se"]),
                 ok_lower=_flux_verdict(pi["lower"], mc["lower"], mc["lower_se"]))
        rec["points"][k] = r
        n_new += 1
        say(f"flux check δ={d:g}, ε={e:g}: upper PI {pi['upper']:.4f} vs MC {mc['upper']:.4f} ± {mc['upper_se']:.4f}, "
            f"lower PI {pi['lower']:.4f} vs MC {mc['lower']:.4f} ± {mc['lower_se']:.4f}")
        _json_dump(rec, path)
    if n_new:
        timings["flux_check"] = time.perf_counter() - t0


def _compute_map_mc(out: Path, cfg: PaperConfig, arch, say, timings):
    """Monte Carlo at the map points whose PI solve is ``unreliable`` (under-resolved on the default box): paths
    from the Fig. 6 start, a burn-in of min(mc_map_burn_max, mc_map_relax/δ) periods, then contact occupation and
    entries counted (``mc_crossing_rates``); ``landscape_mc.json``."""
    from . import backend
    from .analysis import classify
    from .initial import default_init
    from .sweep import POINTS_DIR, load_point, point_key

    path = out / "landscape_mc.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    settings = dict(paths=cfg.mc_map_paths, dt=cfg.mc_map_dt, relax=cfg.mc_map_relax, burn_max=cfg.mc_map_burn_max,
                    count=cfg.mc_map_count)
    if rec.get("settings") != settings:
        rec = dict(settings=settings, points={})
    base = _base()
    t0 = time.perf_counter()
    n_new = 0
    for i, d in enumerate(cfg.deltas):
        for j, e in enumerate(cfg.epss):
            p = base.replace(delta=d, eps=e)
            k = point_key(p)
            f = out / "landscape" / POINTS_DIR / f"{k}.npz"
            if k in rec["points"] or not f.exists() or not unreliable(load_point(f)["metrics"]):
                continue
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
            r.update(delta=d, eps=e, seconds=time.perf_counter() - t)
            rec["points"][k] = r
            n_new += 1
            _json_dump(rec, path)
            say(f"MC stand-in δ={d:g}, ε={e:g} ({burn} + {cfg.mc_map_count} periods): P(Θ>β) {r['mass_upper']:.3f}, "
                f"entries up {r['upper']:.3g}, low {r['lower']:.3g} per period, {r['regime']} ({r['seconds']:.0f} s)")
    if n_new:
        timings["landscape_mc"] = time.perf_counter() - t0


def _compute_long_mc(out: Path, cfg: PaperConfig, arch, say, timings):
    """Table 1 Monte Carlo from the Fig. 6 start over ``long_mc_periods`` (dt = mc_map_dt): contact occupation and
    entries per period in chunks of ``long_mc_chunk`` periods (``long_mc.json``; resumable chunk by chunk)."""
    from . import backend
    from .initial import default_init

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
    p = _base()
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
        _json_dump(rec, path)
    timings["long_mc"] = time.perf_counter() - t0
    say(f"long MC (Table 1, Fig. 6 start, {cfg.long_mc_paths} paths): P(Θ>β) over the chunk ending at "
        f"t = {rec['t'][-1]}: {rec['mass_upper'][-1]:.3f} ({timings['long_mc']:.0f} s)")


def compute_paper(out, cfg: PaperConfig, *, arch=None, progress=_say_default, landscape=True, scheduler=None,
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
    from . import backend

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    timings: dict = {}
    t0 = time.perf_counter()
    backend.ensure(arch)
    _compute_deterministic(out, cfg, say, timings)
    _compute_transients(out, cfg, arch, say, timings, stage_progress)
    _compute_mc(out, cfg, arch, say, timings, stage_progress)
    if landscape:
        _compute_sweeps(out, cfg, arch, say, timings, scheduler, stage_progress)
        _compute_landscape_orbits(out, cfg, say, timings)
        _compute_flux(out, cfg, arch, say, timings)
        _compute_map_mc(out, cfg, arch, say, timings)
        _compute_long_mc(out, cfg, arch, say, timings)
    timings["compute_total"] = time.perf_counter() - t0
    tpath = out / "timings.json"
    old = json.loads(tpath.read_text()) if tpath.exists() else {}
    old.setdefault("runs", []).append(dict(config=cfg.name, finished=time.strftime("%Y-%m-%d %H:%M:%S"), **timings))
    _json_dump(old, tpath)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    return timings


# ================================================================================================================
# plot
# ================================================================================================================
def _plt():
    from .plotting import _mpl
    return _mpl()


def _save(fig, path: Path, dpi=110):
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return path


def _load_run(d: Path):
    from .io import load_result
    return load_result(d)


def _nearest(times, t):
    times = np.asarray(times, dtype=float)
    return int(np.argmin(np.abs(times - t)))


def snapshots_figure(arrays, meta, times, *, title, ncols=4, log=False):
    """Heat maps of the snapshots nearest to ``times`` (Fig. 6 / 9 style), one colour bar with values each."""
    from .plotting import draw_pdf
    plt = _plt()
    beta = float(meta["params"]["beta"])
    idx = [_nearest(arrays["snapshot_times"], t) for t in times]
    nrows = -(-len(idx) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.3 * ncols, 2.6 * nrows), layout="constrained", squeeze=False)
    for ax in axes.ravel()[len(idx):]:
        ax.set_axis_off()
    for ax, i in zip(axes.ravel(), idx):
        draw_pdf(ax, arrays["theta"], arrays["phi"], arrays["snapshots"][i], beta, log=log,
                 title=f"t = {arrays['snapshot_times'][i]:g}")
        ax.tick_params(labelsize=6)
        ax.xaxis.label.set_size(7)
        ax.yaxis.label.set_size(7)
    fig.suptitle(title, fontsize=10)
    return fig


def _marg(pdf, theta, phi):
    from .analysis import marginals, normalise
    return marginals(normalise(pdf, theta, phi), theta, phi)


def _plot_marginal_curves(curves, beta, title, figsize=(10, 6.4), log_row=True):
    """Marginals of Θ and Φ of PDFs on their own grids: ``curves`` = [(label, theta, phi, pdf)] (normalised).
    Top row linear, bottom row (``log_row``) the same on a logarithmic scale, so that tails and small peaks show."""
    plt = _plt()
    nrows = 2 if log_row else 1
    fig, axes = plt.subplots(nrows, 2, figsize=figsize if log_row else (figsize[0], figsize[1] / 2 + 0.6),
                             layout="constrained", squeeze=False)
    styles = ["-.", "--", "-", (0, (3, 1, 1, 1)), ":", (0, (5, 1))]
    for i, (label, th, ph, pdf) in enumerate(curves):
        mt, mp = _marg(pdf, th, ph)
        for r in range(nrows):
            axes[r, 0].plot(th, mt, ls=styles[i % len(styles)], label=label)
            axes[r, 1].plot(ph, mp, ls=styles[i % len(styles)], label=label)
    for r in range(nrows):
        a1, a2 = axes[r]
        for s in (-beta, beta):
            a1.axvline(s, color="k", lw=0.6, ls=":")
        a1.set_ylabel("p(Θ)")
        a2.set_ylabel("p(dΘ/dt)")
        for a in (a1, a2):
            a.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        if r == 1:
            for a in (a1, a2):
                a.set_yscale("log")
                lo, hi = a.get_ylim()
                a.set_ylim(max(lo, hi * 10 ** -LOG_MARGINAL_DECADES), hi)
    axes[-1, 0].set_xlabel("Θ")
    axes[-1, 1].set_xlabel("dΘ/dt")
    axes[0, 1].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


def _sweep_or_none(d: Path):
    from .sweep import load_sweep
    try:
        return load_sweep(d)
    except FileNotFoundError:
        return None


def _point(out: Path, sweep_dir: str, p: GearParams):
    """The sweep point file of ``p`` under ``out/sweep_dir`` as ``sweep.load_point`` (None if missing)."""
    from .sweep import POINTS_DIR, load_point, point_key
    f = out / sweep_dir / POINTS_DIR / f"{point_key(p)}.npz"
    return load_point(f) if f.exists() else None


def _plot_snapshots(out, cfg, say, paths):
    for start, label in (("fig6", "Fig. 6 start (centred, inside the free play)"),
                         ("fig9", "Fig. 9 start (narrow, at the lower contact edge, moving up)")):
        d = out / f"pi_{start}"
        if not (d / "result.npz").exists():
            continue
        a, m = _load_run(d)
        T = m["periods"]
        if start == "fig6":
            times = [0.5 * k for k in range(min(12, 2 * T + 1))]
        else:
            times = [0.5 * k for k in range(min(10, 2 * T + 1))] + [t for t in (10, T) if t <= T][:2]
        fig = snapshots_figure(a, m, times, title=f"{'Fig. 6' if start == 'fig6' else 'Fig. 9'}: PI from the {label}, "
                                                 f"Table 1, {m['grid']['n_theta']}x{m['grid']['n_phi']}, Δt = {m['dt']:g}")
        paths.append(_save(fig, out / f"{start}_snapshots.png", dpi=SNAPSHOT_DPI))


def _stationary_center(out, cfg):
    return _point(out, "landscape", _base())


def _plot_fig7(out, cfg, paths):
    d = out / "pi_fig6"
    curves = []
    beta = _base().beta
    if (d / "result.npz").exists():
        a, m = _load_run(d)
        for t in (m["periods"] - 0.5, m["periods"]):
            i = _nearest(a["snapshot_times"], t)
            curves.append((f"PI run, t = {a['snapshot_times'][i]:g}", a["theta"], a["phi"], a["snapshots"][i]))
    st = _stationary_center(out, cfg)
    if st is not None and "phases" in st["arrays"]:
        ph = st["arrays"]["phases"]
        K = ph.shape[0]
        th, phi = st["coords"]["theta"], st["coords"]["phi"]
        for j, lab in ((K // 2 - 1, "½"), (K - 1, "0")):
            if j >= 0:
                curves.append((f"stationary, phase {lab}", th, phi, ph[j]))
    if curves:
        paths.append(_save(_plot_marginal_curves(curves, beta, "Fig. 7: marginals at two instants (PI run from the "
                                                 "Fig. 6 start, and the stationary periodic PDF)"), out / "fig7_marginals.png"))


def _plot_fig8(out, cfg, paths):
    from .analysis import l1_distance
    from .plotting import draw_pdf
    dm, dp = out / "mc_fig6", out / "pi_fig6"
    if not ((dm / "result.npz").exists() and (dp / "result.npz").exists()):
        return
    am, mm = _load_run(dm)
    ap, mp = _load_run(dp)
    beta = _base().beta
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), layout="constrained")
    T = mm["periods"]
    vmax = float(max(am["pdf"].max(), ap["pdf"].max()))
    draw_pdf(axes[0], am["theta"], am["phi"], am["pdf"], beta, vmax=vmax,
             title=f"Monte Carlo, {mm['paths']} paths, t = {T}")
    draw_pdf(axes[1], ap["theta"], ap["phi"], ap["pdf"], beta, vmax=vmax, title=f"path integration, t = {mp['periods']}")
    d = l1_distance(am["pdf"], ap["pdf"], ap["theta"], ap["phi"])
    mt_m, mp_m = _marg(am["pdf"], am["theta"], am["phi"])
    mt_p, mp_p = _marg(ap["pdf"], ap["theta"], ap["phi"])
    ax = axes[2]
    ax.plot(ap["theta"], mt_m, label="MC p(Θ)")
    ax.plot(ap["theta"], mt_p, "--", label="PI p(Θ)")
    ax.set_xlabel("Θ")
    ax.set_ylabel("p(Θ)")
    ax.legend(fontsize=7)
    ax.set_title(f"L1 joint {d['joint']:.3f}, Θ-marginal {d['theta']:.3f}, Φ-marginal {d['phi']:.3f}", fontsize=8)
    fig.suptitle("Fig. 8: Monte Carlo beside path integration (Fig. 6 start, same grid and time)", fontsize=10)
    paths.append(_save(fig, out / "fig8_mc_vs_pi.png", dpi=SNAPSHOT_DPI))


def _plot_fig10(out, cfg, paths):
    from .analysis import l1_distance
    from .plotting import draw_pdf
    st = _stationary_center(out, cfg)
    runs = [(s, out / f"pi_{s}_long") for s in ("fig6", "fig9")]
    if not all((d / "result.npz").exists() for _, d in runs):
        return
    plt = _plt()
    beta = _base().beta
    ncol = len(cfg.fig10_times) + (1 if st is not None else 0)
    fig, axes = plt.subplots(2, ncol, figsize=(3.4 * ncol, 5.4), layout="constrained", squeeze=False)
    for r, (s, d) in enumerate(runs):
        a, m = _load_run(d)
        for c, t in enumerate(cfg.fig10_times):
            i = _nearest(a["snapshot_times"], t)
            tt = f"{'Fig. 6' if s == 'fig6' else 'Fig. 9'} start, t = {a['snapshot_times'][i]:g}"
            if st is not None:
                l1 = l1_distance(a["snapshots"][i], st["arrays"]["pdf"], a["theta"], a["phi"])["joint"]
                tt += f"\nL1 to stationary {l1:.3f}"
            draw_pdf(axes[r, c], a["theta"], a["phi"], a["snapshots"][i], beta, title=tt, log=True)
        if st is not None:
            draw_pdf(axes[r, -1], st["coords"]["theta"], st["coords"]["phi"], st["arrays"]["pdf"], beta, log=True,
                     title="stationary periodic PDF, phase 0")
    for ax in axes.ravel():
        ax.tick_params(labelsize=6)
    fig.suptitle("Fig. 10: snapshots of the PDF at whole periods for both starts, beside the stationary PDF "
                 "(logarithmic colour scale, 4 decades)", fontsize=10)
    paths.append(_save(fig, out / "fig10_long_runs.png", dpi=SNAPSHOT_DPI))


def _plot_fig11_12(out, cfg, paths):
    base = _base()
    for name, key, vals, other in (("fig11_eps", "eps", cfg.epss, f"δ = {base.delta:g}"),
                                   ("fig12_delta", "delta", cfg.deltas, f"ε = {base.eps:g}")):
        curves = []
        for v in vals:
            pt = _point(out, "landscape", base.replace(**{key: v}))
            if pt is None or unreliable(pt["metrics"]):   # an under-resolved PDF would only hide the others
                continue
            sym = "ε" if key == "eps" else "δ"
            curves.append((f"{sym} = {v:.1e}", pt["coords"]["theta"], pt["coords"]["phi"], pt["arrays"]["pdf_mean"]))
        if curves:
            fig = _plot_marginal_curves(curves, base.beta, f"{'Fig. 11' if key == 'eps' else 'Fig. 12'}: period-averaged "
                                        f"stationary marginals, {other}, Table 1 otherwise "
                                        f"({cfg.grid[0]}x{cfg.grid[1]}, Δt = {cfg.dt:g})")
            paths.append(_save(fig, out / f"{name}.png"))


def _plot_lambda(out, cfg, paths):
    base = _base()
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.6), layout="constrained")
    any_ = False
    for r, interp in enumerate(("bspline", "linear")):
        for lam in cfg.lams:
            pt = _point(out, f"lambda_{interp}", base.replace(lam=lam))
            if pt is None:
                continue
            any_ = True
            th, ph = pt["coords"]["theta"], pt["coords"]["phi"]
            mt, mp = _marg(pt["arrays"]["pdf_mean"], th, ph)
            lab = f"λ = {lam:.0e}, r = {pt['metrics']['diffusion_r']:.3g}"
            axes[r, 0].plot(th, mt, label=lab)
            axes[r, 1].plot(ph, mp, label=lab)
            axes[r, 0].set_yscale("log")
            axes[r, 1].set_yscale("log")
        axes[r, 0].set_title(f"{interp}: p(Θ), period average (log scale)", fontsize=9)
        axes[r, 1].set_title(f"{interp}: p(dΘ/dt), period average (log scale)", fontsize=9)
        for a in axes[r]:
            a.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
            lo, hi = a.get_ylim()
            a.set_ylim(max(lo, hi * 10 ** -LOG_MARGINAL_DECADES), hi)
        axes[r, 1].legend(fontsize=7)
        for s in (-base.beta, base.beta):
            axes[r, 0].axvline(s, color="k", lw=0.6, ls=":")
        axes[r, 0].set_xlabel("Θ")
        axes[r, 1].set_xlabel("dΘ/dt")
    if any_:
        fig.suptitle("Noise-intensity check (Sect. 6.2): stationary marginals for three λ; r = numerical / physical "
                     "diffusion per step", fontsize=10)
        paths.append(_save(fig, out / "lambda_check.png"))
    else:
        plt.close(fig)


def _orbit_overlay(out, ds):
    """(delta, eps) -> compact stable-orbit labels ('110 111' for P(1,1,0), P(1,1,1)) of landscape_orbits.json."""
    path = out / "landscape_orbits.json"
    if not path.exists():
        return {}
    rec = json.loads(path.read_text())["points"]
    ov = {}
    for r in rec.values():
        labs = [s[2:-1].replace(",", "") for s in r["stable"]]
        if any(math.isclose(r["delta"], float(v)) for v in ds["delta"].values) and \
                any(math.isclose(r["eps"], float(v)) for v in ds["eps"].values):
            lines = [" ".join(labs[i:i + 3]) for i in range(0, len(labs), 3)] or ["none"]
            ov[(r["delta"], r["eps"])] = "\n".join(lines)
    return ov


def _map_dataset(out, ds):
    """The landscape dataset with the metrics of ``unreliable`` PI points replaced by their Monte Carlo stand-in
    (``landscape_mc.json``); returns (dataset, {(delta, eps): 'PI' | 'MC' | 'PI (unreliable)'})."""
    from .sweep import point_key
    mc = (_read_json(out / "landscape_mc.json") or {}).get("points", {})
    ds = ds.copy(deep=True)
    src = {}
    base = _base()
    for i, d in enumerate(ds["delta"].values):
        for j, e in enumerate(ds["eps"].values):
            sel = ds.isel(delta=i, eps=j)
            m = {k: sel[k].item() for k in ("mass_upper", "impacts_upper", "impacts_lower", "negative_mass",
                                             "solver_status") if k in sel}
            key = (float(d), float(e))
            if str(sel["status"].item()) != "ok" or not unreliable(m):
                src[key] = "PI"
                continue
            r = mc.get(point_key(base.replace(delta=float(d), eps=float(e))))
            if r is None:
                src[key] = "PI (unreliable)"
                continue
            src[key] = "MC"
            for k, v in (("mass_upper", r["mass_upper"]), ("mass_lower", r["mass_lower"]),
                         ("mass_free", 1 - r["mass_upper"] - r["mass_lower"]), ("impacts_upper", r["upper"]),
                         ("impacts_lower", r["lower"]), ("relaxation_periods", np.nan)):
                if k in ds:
                    ds[k][i, j] = v
            ds["regime"][i, j] = r["regime"]
    return ds, src


def _plot_maps(out, cfg, paths):
    import xarray as xr

    from .sweep import plot_map
    ds = _sweep_or_none(out / "landscape")
    if ds is None or ds.sizes.get("delta", 0) < 2 or ds.sizes.get("eps", 0) < 2:
        return
    ds, src = _map_dataset(out, ds)
    orb = _orbit_overlay(out, ds)
    ov = {k: ("[MC] " if src.get(k) == "MC" else "[?] " if src.get(k) == "PI (unreliable)" else "") + orb.get(k, "")
          for k in set(orb) | set(src)}
    note = (f"\nbelow: stable orbits P(m,n+,n−), m <= {cfg.orbit_max_period}, as 'm n+ n−'; "
            f"[MC]: Monte Carlo stand-in (PI under-resolved)")
    for metric, fmt in (("mass_upper", ".2f"), ("impacts_lower", ".2g"), ("impacts_upper", ".2g"),
                        ("relaxation_periods", ".0f")):
        if metric not in ds:
            continue
        fig = plot_map(ds, x="delta", y="eps", metric=metric, overlay=ov or None, fmt=fmt, figsize=MAP_FIGSIZE,
                       title=f"{metric} of the stationary PDF ({cfg.grid[0]}x{cfg.grid[1]}, Δt = {cfg.dt:g}){note}")
        paths.append(_save(fig, out / f"map_{metric}.png"))
    if "regime" in ds:
        codes = xr.DataArray(np.vectorize(regime_code, otypes=[float])(ds["regime"].values), dims=ds["regime"].dims,
                             coords={k: ds[k] for k in ds["regime"].dims})
        ds2 = ds.assign(regime_code=codes)
        text = {}
        for i, d in enumerate(ds["delta"].values):
            for j, e in enumerate(ds["eps"].values):
                s = REGIME_SHORT.get(str(ds["regime"].values[i, j]), "?")
                o = ov.get((float(d), float(e)))
                text[(float(d), float(e))] = s + (f"\n{o}" if o else "")
        fig = plot_map(ds2, x="delta", y="eps", metric="regime_code", overlay=text, fmt=".0f", cmap="coolwarm",
                       log_color=False, figsize=MAP_FIGSIZE,
                       title="regime: 0 permanent contact, 1 one-sided (upper), 2 one-sided (lower), 3 two-sided" + note)
        fig.axes[0].collections[0].set_clim(-0.5, 3.5)   # the same colours for a regime on every map
        paths.append(_save(fig, out / "map_regime.png"))


def _plot_masses(out, cfg, paths):
    """Region masses against time for both starts (Figs. 9-10: how long the Fig. 9 start stays two-sided)."""
    from .analysis import region_masses
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    any_ = False
    for ax, suffix, xl in ((axes[0], "", "t (periods)"), (axes[1], "_long", "t (periods)")):
        for s, c in (("fig6", "C0"), ("fig9", "C3")):
            d = out / f"pi_{s}{suffix}"
            if not (d / "result.npz").exists():
                continue
            a, m = _load_run(d)
            rm = [region_masses(x, a["theta"], a["phi"], m["params"]["beta"]) for x in a["snapshots"]]
            t = a["snapshot_times"]
            ax.plot(t, [r["upper"] for r in rm], color=c, label=f"{s} start: Θ > β")
            ax.plot(t, [r["lower"] for r in rm], color=c, ls="--", label=f"{s} start: Θ < −β")
            any_ = True
        ax.set_xlabel(xl)
        ax.set_ylabel("probability")
        ax.legend(fontsize=7)
    lm = _read_json(out / "long_mc.json")
    if lm and lm.get("t"):
        t_mid = np.array(lm["t"], float) - 0.5 * lm["settings"]["chunk"]
        axes[1].plot(t_mid, lm["mass_upper"], "o", ms=3, color="C2", label="MC, Fig. 6 start: Θ > β (chunk mean)")
        axes[1].legend(fontsize=7)
        any_ = True
    st = _stationary_center(out, cfg)
    if st is not None:
        for ax in axes:
            ax.axhline(st["metrics"]["mass_upper"], color="k", lw=0.7, ls=":")
    if any_:
        fig.suptitle("Contact masses against time (dotted: stationary P(Θ > β) of PI, period average)", fontsize=10)
        paths.append(_save(fig, out / "masses_vs_time.png"))
    else:
        plt.close(fig)


def plot_paper(out, cfg: PaperConfig, *, progress=_say_default, animations=True) -> list:
    """Draw every figure from what ``compute_paper`` saved under ``out``; returns the paths written."""
    from .plotting_det import plot_deterministic
    out = Path(out)
    say = progress or (lambda s: None)
    paths: list = []
    det = out / "deterministic"
    if (det / "orbits_table1.json").exists() and (det / "orbits_low-damping.json").exists():
        paths += plot_deterministic(det, progress=lambda s: None)
    _plot_snapshots(out, cfg, say, paths)
    _plot_fig7(out, cfg, paths)
    _plot_fig8(out, cfg, paths)
    _plot_fig10(out, cfg, paths)
    _plot_masses(out, cfg, paths)
    _plot_fig11_12(out, cfg, paths)
    _plot_lambda(out, cfg, paths)
    _plot_maps(out, cfg, paths)
    if animations:
        from .animation import animate_result
        for name in ("pi_fig6", "pi_fig9", "pi_fig6_long", "pi_fig9_long"):
            d = out / name
            if not (d / "result.npz").exists():
                continue
            if (d / "pdf.gif").exists() and (d / "pdf.gif").stat().st_mtime >= (d / "result.npz").stat().st_mtime:
                paths += [x for x in (d / "pdf.gif", d / "pdf.mp4") if x.exists()]
                continue
            try:
                paths += animate_result(d, max_frames=cfg.anim_max_frames)
            except Exception as e:  # an mp4 codec missing must not lose the figures
                say(f"animation of {name} failed ({type(e).__name__}: {e}); trying GIF only")
                paths += animate_result(d, max_frames=cfg.anim_max_frames, formats=("gif",))
    say(f"{len(paths)} figures and animations")
    return [Path(p) for p in paths]


# ================================================================================================================
# report
# ================================================================================================================
def _fmt(v, f=".3g"):
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if not np.isfinite(v):
        return "inf" if v > 0 else "nan"
    return format(v, f)


def _table(head, rows):
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _under_resolved(m) -> bool:
    """True when a stationary solve is under-resolved: negative mass > NEG_MASS_FLAG or |r| >= R_NUMERICS."""
    neg = m.get("negative_mass", 0.0)
    r = m.get("diffusion_r", 0.0)
    return bool((neg is not None and neg > NEG_MASS_FLAG) or (r is not None and np.isfinite(r) and abs(r) >= R_NUMERICS))


def _point_row(pt, label):
    from .analysis import moments
    m = pt["metrics"]
    if _under_resolved(m):
        label += " †"
    th, ph = pt["coords"]["theta"], pt["coords"]["phi"]
    mt, _ = _marg(pt["arrays"]["pdf_mean"], th, ph)
    peaks = theta_peaks(th, mt)
    mo = moments(np.clip(pt["arrays"]["pdf_mean"], 0, None), th, ph)
    return [label, _fmt(m["mass_upper"], ".3f"), _fmt(m["mass_lower"], ".3f"), _fmt(m["mass_free"], ".3f"),
            _fmt(m["impacts_upper"], ".3f"), _fmt(m["impacts_lower"], ".3f"), _fmt(m["force_mean"], ".3g"),
            _fmt(m["force_std"], ".3g"), m["regime"], str(len(peaks)), _fmt(mo["std_theta"], ".2e"),
            _fmt(mo["std_phi"], ".2e"), _fmt(m["relaxation_periods"], ".0f"), _fmt(m["residual"], ".1e"),
            _fmt(m["diffusion_r"], ".2g"), _fmt(m.get("negative_mass"), ".1e")]


_POINT_HEAD = ["", "P(Θ>β)", "P(Θ<−β)", "P(free)", "impacts up /period", "impacts low /period", "force mean",
               "force std", "regime", "Θ modes", "std Θ (p>0)", "std Φ (p>0)", "relaxation (periods)", "residual", "r", "neg. mass"]


def exact_eps0_masses(p: GearParams, n: int = EXACT_QUAD_NODES) -> dict:
    """Region masses and std Φ of the exact ε = 0 stationary PDF by 1-D quadrature, independent of any PI grid.

    For ε = 0 the PDF is p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) (``model.potential``): Φ is exactly N(0, λ²/(2δ)) and the
    Θ marginal is ∝ exp(−(2δ/λ²)V(Θ)), integrated here on ``n`` nodes over the default Θ box widened to hold
    THETA_SIGMAS contact standard deviations around the equilibrium.
    """
    from .grid import default_ranges
    from .model import potential
    (a, b), _ = default_ranges(p)
    th_eq = p.beta + p.contact_offset
    a = min(a, -th_eq - 12 * p.sigma_theta)
    b = max(b, th_eq + 12 * p.sigma_theta)
    x = np.linspace(a, b, int(n))
    v = potential(x, p)
    w = np.exp(-(2 * p.delta / p.lam**2) * (v - v.min()))
    w /= w.sum()
    return dict(upper=float(w[x > p.beta].sum()), lower=float(w[x < -p.beta].sum()),
                free=float(w[np.abs(x) <= p.beta].sum()), std_phi=float(p.sigma_phi))


def _exact_reference(p: GearParams, cfg: PaperConfig):
    """The exact ε = 0 stationary PDF (``sweep.exact_job``) on the PI grid of ``cfg``, as a point record."""
    from .sweep import exact_job
    r = exact_job(p, dict(grid=list(cfg.grid)))
    return dict(arrays=r["arrays"], coords=r["coords"], metrics=r["metrics"])


def _exact_row(ref, label):
    from .analysis import moments
    m = ref["metrics"]
    th, ph = ref["coords"]["theta"], ref["coords"]["phi"]
    mt, _ = _marg(ref["arrays"]["pdf_mean"], th, ph)
    mo = moments(ref["arrays"]["pdf_mean"], th, ph)
    return [label, _fmt(m["mass_upper"], ".3f"), _fmt(m["mass_lower"], ".3f"), _fmt(m["mass_free"], ".3f"),
            _fmt(m["impacts_upper"], ".3f"), _fmt(m["impacts_lower"], ".3f"), _fmt(m["force_mean"], ".3g"),
            _fmt(m["force_std"], ".3g"), m["regime"], str(len(theta_peaks(th, mt))), _fmt(mo["std_theta"], ".2e"),
            _fmt(mo["std_phi"], ".2e"), "(exact)", "", "", ""]


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _section_det(out, cfg, lines):
    det = out / "deterministic"
    lines.append("## Figs. 2-4: backlash and deterministic periodic orbits\n")
    for f in ("fig2_backlash.png", "fig3_orbits_table1.png", "fig4_orbits_low_damping.png"):
        if (det / f).exists():
            lines.append(f"![{f}](deterministic/{f})")
    rows = []
    for run in ("table1", "table1-beta8e-4", "low-damping"):
        d = _read_json(det / f"orbits_{run}.json")
        if d is None:
            continue
        st = orbit_labels(d)
        un = sorted(set(orbit_labels(d, stable_only=False)) - set(st))
        rows.append([run, ", ".join(st) or "none", ", ".join(un) or "none", str(max(o["m"] for o in d) if d else 0)])
    if rows:
        lines.append(_table(["run", "stable orbits found", "only unstable", "largest m found"], rows))
    from .plotting_det import FULL, QUICK
    M = (QUICK if cfg.det_quick else FULL)["orbits"]
    t1 = _read_json(det / "orbits_table1.json") or []
    t8 = _read_json(det / "orbits_table1-beta8e-4.json") or []
    ld = _read_json(det / "orbits_low-damping.json") or []
    st1 = orbit_labels(t1)
    p2 = sorted({f"P({o['m']},{o['n_plus']},{o['n_minus']})" for o in t1 if o["m"] == 2})
    p2_8 = orbit_labels([o for o in t8 if o["m"] == 2])
    ld_m = sorted({o["m"] for o in ld if o["stable"] and o["n_plus"] == 1 and o["n_minus"] == 0})
    lines.append(
        "\n*Paper (Fig. 3):* for Table 1 a P(1,1,0) orbit exists, and \"for m > 1 the orbits hit the other boundary\" "
        "(its Fig. 3 shows an m = 2 orbit). *Fig. 4:* lowering δ to 0.5e-4 gives P(m,1,0) orbits for m = 1..4.\n")
    txt = (f"*Ours:* at β = 6e-4 (searched m <= {M.get('table1')}) the stable orbits are {', '.join(st1) or 'none'}"
           f" (P(1,1,0) {'among them' if 'P(1,1,0)' in st1 else '**not** among them'}). ")
    if p2:
        txt += f"Period-2 orbits found: {', '.join(p2)}. "
    else:
        txt += ("**No period-2 orbit, stable or not, was found at β = 6e-4**, unlike the paper's Fig. 3. ")
    if p2_8:
        txt += (f"At β = 8e-4, the upper end of Table 1's range (searched m <= {M.get('table1-beta8e-4')}), the stable "
                f"period-2 orbits {', '.join(p2_8)} exist: probably the β of the paper's Fig. 3. ")
    txt += (f"At δ = 0.5e-4 (searched m <= {M.get('low-damping')}) stable P(m,1,0) orbits exist for m = "
            f"{', '.join(str(m) for m in ld_m) or 'none'}"
            + (", as in Fig. 4." if ld_m == list(range(1, max(ld_m or [0]) + 1)) and len(ld_m) >= 4 else "."))
    lines.append(txt + "\n")


def _section_transients(out, cfg, lines):
    from .analysis import l1_distance, region_masses
    st = _stationary_center(out, cfg)
    lines.append("## Fig. 6: PI from the Fig. 6 start, snapshots every half period\n")
    lines.append("![fig6](fig6_snapshots.png)\n")
    d = out / "pi_fig6"
    if (d / "result.npz").exists():
        a, m = _load_run(d)
        rm = region_masses(a["pdf"], a["theta"], a["phi"], m["params"]["beta"])
        l1 = l1_distance(a["pdf"], st["arrays"]["pdf"], a["theta"], a["phi"])["joint"] if st else None
        bk = m["bookkeeping"]
        lines.append(f"*Paper:* the PDF is drawn towards a PDF mainly inside the free play that resembles the P(m,1,0) "
                     f"solutions.\n\n*Ours:* after {m['periods']} periods P(Θ > β) = {rm['upper']:.3f}, "
                     f"P(Θ < −β) = {rm['lower']:.3f}, free play {rm['free']:.3f}; L1 distance to the stationary "
                     f"PDF (same phase) {_fmt(l1)}. Mass on the grid {bk['mass_initial']:.4f} -> {bk['mass_final']:.4f}; "
                     f"largest negative mass {bk['max_neg_mass']:.2e}. Wall time {m['timings']['wall_s']:.1f} s "
                     f"({m['timings']['ns_per_node_update']:.0f} ns per node update). Animation: `pi_fig6/pdf.gif`.\n")
    lines.append("## Fig. 7: marginals at two instants\n")
    lines.append("![fig7](fig7_marginals.png)\n")
    if st is not None and "phases" in st["arrays"]:
        th, ph = st["coords"]["theta"], st["coords"]["phi"]
        K = st["arrays"]["phases"].shape[0]
        descr = []
        for j, lab in ((K // 2 - 1, "½"), (K - 1, "0")):
            mt, mp = _marg(st["arrays"]["phases"][j], th, ph)
            pk = theta_peaks(th, mt)
            pkp = theta_peaks(ph, mp)
            descr.append(f"phase {lab}: Θ modes at " + ", ".join(f"{x:.2e}" for x in pk)
                         + "; dΘ/dt modes at " + ", ".join(f"{x:.2e}" for x in pkp))
        beta = _base().beta
        tr = ""
        if (out / "pi_fig6" / "result.npz").exists():
            a6, m6 = _load_run(out / "pi_fig6")
            mt6, _ = _marg(a6["pdf"], a6["theta"], a6["phi"])
            tr = (f"*Ours (PI run at t = {m6['periods']}):* Θ modes at "
                  + ", ".join(f"{x:.2e}" for x in theta_peaks(a6["theta"], mt6)) + ". ")
        lines.append("*Paper:* the Θ marginal has two peaks, one in the free play and one in the impact region (low "
                     "velocities); the velocity peaks move periodically.\n\n" + tr + "*Ours (stationary PDF):* "
                     + "; ".join(descr) + f" (β = {beta:g}). \n")
    lines.append("## Fig. 8: Monte Carlo beside PI\n")
    lines.append("![fig8](fig8_mc_vs_pi.png)\n")
    cmp_ = _read_json(out / "fig8_compare.json")
    dm = out / "mc_fig6"
    if (dm / "result.npz").exists() and cmp_ is not None:
        _, mm = _load_run(dm)
        if "error" in cmp_:
            txt = f"compare_dirs failed: {cmp_['error']}"
        else:
            l1 = cmp_["l1"]
            noise = cmp_.get("noise") or {}
            nz = ", ".join(f"{k} {l1[k]:.3f} (MC noise level {noise[k]['mean']:.3f})" for k in ("joint", "theta", "phi")
                           if k in noise)
            txt = f"L1 MC vs PI: {nz or l1}; verdict of `compare`: **{cmp_['verdict']}** ({cmp_['method']})"
        lines.append(f"*Paper:* MC (many initial values) shows a similar structure but is far from smooth.\n\n*Ours:* "
                     f"{mm['paths']} paths, Δt = {mm['dt']:g}, exact-flow RKM, t = {mm['periods']} periods, "
                     f"{mm['timings']['wall_s']:.1f} s; {txt}. The difference measures the PI discretisation error "
                     f"on this grid (numerical diffusion of the interpolation) against the MC sampling noise.\n")
    lines.append("## Fig. 9: the offset start\n")
    lines.append("![fig9](fig9_snapshots.png)\n\n![masses](masses_vs_time.png)\n")
    d9 = out / "pi_fig9"
    if (d9 / "result.npz").exists():
        a, m = _load_run(d9)
        rms = [region_masses(x, a["theta"], a["phi"], m["params"]["beta"]) for x in a["snapshots"]]
        t = a["snapshot_times"]
        lo_max = max(r["lower"] for r in rms[1:]) if len(rms) > 1 else float("nan")
        i10 = _nearest(t, min(10.0, t[-1]))
        lines.append(f"*Paper:* the narrow offset start spends some time around a P(m,1,1) orbit; after ten periods "
                     f"the snapshot still indicates a P(m,1,1)-type solution.\n\n*Ours:* the largest lower-contact "
                     f"mass after t = 0 is {lo_max:.3f}; at t = {t[i10]:g}: P(Θ > β) = {rms[i10]['upper']:.3f}, "
                     f"P(Θ < −β) = {rms[i10]['lower']:.3f}.\n")
    lines.append("## Fig. 10: long runs from both starts beside the stationary PDF\n")
    lines.append("![fig10](fig10_long_runs.png)\n")
    rows = []
    fin, walls = {}, {}
    for s in ("fig6", "fig9"):
        d = out / f"pi_{s}_long"
        if not (d / "result.npz").exists():
            continue
        a, m = _load_run(d)
        fin[s] = a
        for tt in cfg.fig10_times:
            i = _nearest(a["snapshot_times"], tt)
            rm = region_masses(a["snapshots"][i], a["theta"], a["phi"], m["params"]["beta"])
            l1 = l1_distance(a["snapshots"][i], st["arrays"]["pdf"], a["theta"], a["phi"])["joint"] if st else None
            rows.append([s, f"{a['snapshot_times'][i]:g}", f"{rm['upper']:.3f}", f"{rm['lower']:.3f}", _fmt(l1, ".3f")])
        walls[s] = m["timings"]["wall_s"]
    if rows:
        lines.append(_table(["start", "t (periods)", "P(Θ>β)", "P(Θ<−β)", "L1 to stationary (phase 0)"], rows))
        lines.append("\nWall times: " + ", ".join(f"{k} start {v:.0f} s" for k, v in walls.items()) + ".")
    if len(fin) == 2:
        a6, a9 = fin["fig6"], fin["fig9"]
        l1_69 = l1_distance(a6["snapshots"][-1], a9["snapshots"][-1], a6["theta"], a6["phi"])["joint"]
        tau = st["metrics"]["relaxation_periods"] if st else float("nan")
        lines.append(f"\nL1 between the two runs at t = {a6['snapshot_times'][-1]:g}: {l1_69:.3f}. Slowest transient "
                     f"of the operator (stationary solve): 1/e in {_fmt(tau, '.0f')} periods, so after "
                     f"{cfg.long_periods} periods a transient is still exp(−{cfg.long_periods}/{_fmt(tau, '.0f')}) = "
                     f"{_fmt(math.exp(-cfg.long_periods / tau) if tau and np.isfinite(tau) and tau > 0 else float('nan'), '.2f')} "
                     f"of its start.\n")
    lm = _read_json(out / "long_mc.json")
    if lm and lm.get("t") and st is not None:
        T = np.array(lm["t"], float)
        mu = np.array(lm["mass_upper"])
        pick = [int(np.argmin(np.abs(T - x))) for x in sorted({T[0], *[x for x in (1000, 3000, 6000, 12000) if x <= T[-1]],
                                                                 T[-1]})]
        lines.append(f"Independent check, Monte Carlo from the Fig. 6 start ({lm['settings']['paths']} paths, exact-flow "
                     f"RKM step Δt = {lm['settings']['dt']:g}, occupation averaged over chunks of "
                     f"{lm['settings']['chunk']} periods): P(Θ > β) = "
                     + ", ".join(f"{mu[i]:.3f} (chunk ending at t = {T[i]:g})" for i in pick)
                     + f"; entries into the upper contact {lm['upper'][pick[-1]]:.3f} per period in the last chunk. The "
                     f"stationary PI PDF has P(Θ > β) = {st['metrics']['mass_upper']:.3f} and "
                     f"{st['metrics']['impacts_upper']:.3f} entries per period.\n")
    lines.append("*Paper:* both starts approach the same final PDF, and after 3000 periods the system has not reached "
                 "its final state.\n")


def _section_11_12(out, cfg, lines):
    from .sweep import point_key
    base = _base()
    mc = (_read_json(out / "landscape_mc.json") or {}).get("points", {})
    for key, vals, fig, other, paper in (
            ("eps", cfg.epss, "Fig. 11", f"δ = {base.delta:g}",
             "for small ε the solutions are not very different; only a drastic increase changes them. At ε = 1e-3 the "
             "bimodal structure has almost disappeared, and the PDF is not symmetric in Θ (a P(m,1,0) orbit with a "
             "minimum close to the lower boundary)."),
            ("delta", cfg.deltas, "Fig. 12", f"ε = {base.eps:g}",
             "δ sets how effectively the PDF is drawn into the well: small δ gives large tails, large δ distinct "
             "peaks. At the largest δ the PDF has moved across the boundary (for larger δ nearly all mass is in upper "
             "contact); at very low δ it is close to a P(m,1,1) solution with a slight asymmetry in favour of the "
             "upper contact. Large ε or small δ lengthen the time to the stationary state.")):
        lines.append(f"## {fig}: stationary marginals for {len(vals)} values of {'ε' if key == 'eps' else 'δ'} ({other})\n")
        lines.append(f"![{fig}]({'fig11_eps' if key == 'eps' else 'fig12_delta'}.png)\n")
        rows = []
        for v in vals:
            pv = base.replace(**{key: v})
            pt = _point(out, "landscape", pv)
            if pt is not None:
                row = _point_row(pt, f"{'ε' if key == 'eps' else 'δ'} = {v:.1e}")
                row.append(_fmt(exact_eps0_masses(pv.replace(eps=0.0))["upper"], ".3f"))
                rows.append(row)
                r = mc.get(point_key(pv)) if unreliable(pt["metrics"]) else None
                if r is not None:
                    rows.append([f"{'ε' if key == 'eps' else 'δ'} = {v:.1e}, MC stand-in", f"{r['mass_upper']:.3f}",
                                 f"{r['mass_lower']:.3f}", f"{1 - r['mass_upper'] - r['mass_lower']:.3f}",
                                 f"{r['upper']:.3f}", f"{r['lower']:.3f}", "", "", r["regime"], "", "", "",
                                 f"(burn-in {r['burn_in']})", "", "", "", ""])
        if rows:
            if key == "eps":
                rows.append(_exact_row(_exact_reference(base.replace(eps=0.0), cfg), "ε = 0 (exact PDF)") + [""])
            lines.append(_table(_POINT_HEAD + ["P(Θ>β) if ε = 0 (exact)"], rows))
            lines.append(f"\n† under-resolved: negative mass > {NEG_MASS_FLAG:g} or numerical diffusion |r| >= "
                         f"{R_NUMERICS:g} (the metrics of such a point are not reliable). r is measured on one step "
                         f"of the stationary PDF (`diagnostics.numerical_diffusion`); B-splines can give r < 0. A PI point "
                         f"with negative mass > {NEG_MASS_FLAG:g} or a suspect eigenpair is left out of the figure and "
                         f"followed by its Monte Carlo stand-in (paths from the Fig. 6 start, entries counted, "
                         f"`landscape_mc.json`).")
        lines.append(f"\n*Paper:* {paper}\n")


def _lambda_verdict(rows):
    """Text verdict of the λ check from {(interp, lam): metrics+moments}."""
    out = []
    for interp in ("bspline", "linear"):
        rs = sorted([(lam, r) for (i, lam), r in rows.items() if i == interp], reverse=True)
        if len(rs) < 2:
            continue
        resolved = [lam for lam, r in rs if abs(r["diffusion_r"]) < R_NUMERICS]
        dominated = [lam for lam, r in rs if abs(r["diffusion_r"]) >= R_NUMERICS]
        mus = [r["mass_upper"] for _, r in rs]
        sp = [r["std_phi"] for _, r in rs]
        lams = [lam for lam, _ in rs]
        # physical expectation: the spread about the orbit scales with λ
        ratio = sp[0] / sp[-1] if sp[-1] > 0 else float("nan")
        out.append(f"- **{interp}**: P(Θ > β) = " + ", ".join(f"{m:.3f} (λ = {lam:.0e})" for m, lam in zip(mus, lams))
                   + "; std Φ = " + ", ".join(f"{s:.2e}" for s in sp)
                   + f": the spread changes by a factor {ratio:.2f} over a factor {lams[0] / lams[-1]:.0f} in λ. "
                   + (f"Numerical diffusion dominates (|r| >= {R_NUMERICS:g}) at λ = "
                      + ", ".join(f"{lam:.0e}" for lam in dominated) + "; " if dominated else "")
                   + (f"resolved (|r| < {R_NUMERICS:g}) at λ = " + ", ".join(f"{lam:.0e}" for lam in resolved) + "."
                      if resolved else "resolved at no λ."))
    return "\n".join(out)


def _section_lambda(out, cfg, lines):
    from .analysis import moments
    base = _base()
    lines.append("## The noise-intensity check (Sect. 6.2): λ = " + ", ".join(f"{x:.0e}" for x in cfg.lams) + "\n")
    lines.append("![lambda](lambda_check.png)\n")
    rows, table = {}, []
    exact0 = {}
    for lam in cfg.lams:
        e0 = exact_eps0_masses(base.replace(lam=lam, eps=0.0))
        exact0[lam] = f"{e0['upper']:.3f} / {e0['std_phi']:.2e}"
    for interp in ("bspline", "linear"):
        for lam in cfg.lams:
            pt = _point(out, f"lambda_{interp}", base.replace(lam=lam))
            if pt is None:
                continue
            mo = moments(np.clip(pt["arrays"]["pdf_mean"], 0, None), pt["coords"]["theta"], pt["coords"]["phi"])
            r = dict(pt["metrics"], **mo)
            rows[(interp, lam)] = r
            table.append([interp + (" †" if _under_resolved(r) else ""), f"{lam:.0e}", f"{r['mass_upper']:.3f}", f"{r['mass_lower']:.3f}",
                          f"{r['impacts_upper']:.3f}", f"{r['impacts_lower']:.3f}", f"{mo['std_theta']:.2e}",
                          f"{mo['std_phi']:.2e}", _fmt(r["diffusion_r"], ".3g"), r["regime"],
                          _fmt(r["relaxation_periods"], ".0f"), exact0[lam]])
    if table:
        lines.append(_table(["interp", "λ", "P(Θ>β)", "P(Θ<−β)", "impacts up", "impacts low", "std Θ", "std Φ",
                             "r (num./phys. diffusion)", "regime", "relaxation", "ε = 0 exact: P(Θ>β) / std Φ"],
                            table))
        lines.append("\n*Paper:* λ = 1e-4 and 1e-6 instead of 1e-5 \"revealed only a marginal effect\".\n\n*Ours:*\n")
        lines.append(_lambda_verdict(rows) + "\n")
    return rows


def _section_flux(out, lines):
    rec = _read_json(out / "flux_check.json")
    if not rec or not rec.get("points"):
        return
    s = rec["settings"]
    lines.append("## Impact rates: probability flux of the PDF against Monte Carlo crossing counts\n")
    lines.append(f"{s['paths']} paths sampled from the stationary phase-0 PDF, {s['periods']} periods of the exact-flow "
                 f"RKM step (Δt = {s['dt']:g}) with every entry into Θ > β / Θ < −β counted (`flowmap.flow_events`); the "
                 f"PI value is `analysis.impact_rates` of the period-averaged PDF. Pass: within {FLUX_Z_OK:g} standard "
                 f"errors or {100 * FLUX_RTOL:g} %.\n")
    rows = []
    for k, r in rec["points"].items():
        if "pi_unreliable" not in r:          # a record of an older version: judge the point file again
            from .sweep import POINTS_DIR, load_point
            f = out / "landscape" / POINTS_DIR / f"{k}.npz"
            r["pi_unreliable"] = unreliable(load_point(f)["metrics"]) if f.exists() else False
        rows.append([f"{r['delta']:g}", f"{r['eps']:g}", f"{r['pi']['upper']:.4f}",
                     f"{r['mc']['upper']:.4f} ± {r['mc']['upper_se']:.4f}", f"{r['pi']['lower']:.4f}",
                     f"{r['mc']['lower']:.4f} ± {r['mc']['lower_se']:.4f}",
                     "PI unreliable (no test)" if r.get("pi_unreliable") else
                     "pass" if r["ok_upper"] and r["ok_lower"] else "FAIL"])
    lines.append(_table(["δ", "ε", "PI flux up", "MC entries up", "PI flux low", "MC entries low", "check"], rows) + "\n")


def _section_map(out, cfg, lines):
    ds = _sweep_or_none(out / "landscape")
    if ds is None:
        return None
    lines.append(f"## Landscape map over (δ, ε): {ds.sizes['delta']} x {ds.sizes['eps']} stationary solves through a "
                 f"local Dask cluster\n")
    for f in ("map_mass_upper.png", "map_impacts_lower.png", "map_regime.png", "map_relaxation_periods.png"):
        if (out / f).exists():
            lines.append(f"![{f}]({f})")
    ov = _orbit_overlay(out, ds)
    raw = ds
    ds, src = _map_dataset(out, ds)
    pts, rows = [], []
    for i, d in enumerate(ds["delta"].values):
        for j, e in enumerate(ds["eps"].values):
            sel = ds.isel(delta=i, eps=j)
            if str(sel["status"].item()) != "ok":
                rows.append([f"{d:g}", f"{e:g}", "", str(sel["status"].item())] + [""] * 6)
                continue
            rec = {k: (sel[k].item()) for k in ("mass_upper", "mass_lower", "impacts_upper", "impacts_lower",
                                                "regime", "relaxation_periods", "residual", "diffusion_r")}
            source = src.get((float(d), float(e)), "PI")
            if source != "PI (unreliable)":
                pts.append(dict(delta=float(d), eps=float(e), **rec))
            rsel = raw.isel(delta=i, eps=j)
            flag = " †" if source == "PI" and _under_resolved(dict(
                negative_mass=float(rsel["negative_mass"].item()) if "negative_mass" in rsel else 0.0,
                diffusion_r=rec["diffusion_r"])) else ""
            rows.append([f"{d:g}", f"{e:g}", f"{d / e:.3g}", rec["regime"] + flag, f"{rec['mass_upper']:.3f}",
                         f"{rec['mass_lower']:.3f}", f"{rec['impacts_upper']:.3f}", f"{rec['impacts_lower']:.3f}",
                         "—" if source == "MC" else _fmt(rec["relaxation_periods"], ".0f"), source,
                         ov.get((float(d), float(e)), "").replace("\n", " ")])
    wall = np.nansum(ds["wall_s"].values)
    lines.append(f"\nGrid {cfg.grid[0]}x{cfg.grid[1]} on each point's default box, Δt = {cfg.dt:g}, B-spline, exact flow; "
                 f"sum of the job wall times {wall:.0f} s.\n")
    lines.append(_table(["δ", "ε", "δ/ε", "regime", "P(Θ>β)", "P(Θ<−β)", "impacts up", "impacts low", "relaxation",
                         "source", f"stable orbits m<={cfg.orbit_max_period} ('m n+ n−')"], rows))
    n_mc = sum(v == "MC" for v in src.values())
    n_bad = sum(v == "PI (unreliable)" for v in src.values())
    lines.append(f"\nsource: PI = the stationary PI solve; MC = Monte Carlo stand-in where the PI solve is unreliable "
                 f"(negative mass > {NEG_MASS_FLAG:g} or a suspect eigenpair: {n_mc} points); † = PI with |r| >= "
                 f"{R_NUMERICS:g}. " + (f"{n_bad} unreliable points without a stand-in are left out of the advice "
                                        f"test." if n_bad else ""))
    return pts


def _section_advice(adv, lines):
    lines.append("\n## The design advice of Sect. 8 against the map\n")
    lines.append("*Paper:* with permanent contact optimal and one-sided impacts \"behaving nicely\", high δ/ε gives "
                 "well-behaved gears; and it is the relation δ/ε that determines the behaviour (Sect. 7).\n")
    if not adv or not adv.get("n"):
        lines.append("No map points.\n")
        return
    thr = adv["ratio_threshold"]
    txt = (f"*Ours:* of {adv['n']} points, every point with δ/ε >= {_fmt(thr)} ({adv['n_above']} points) is well "
           f"behaved (permanent contact or one-sided upper impacts); below it {adv['bad_below']} of {adv['n_below']} "
           f"points are not." if thr is not None else
           "*Ours:* the point of largest δ/ε is not well behaved; the advice fails on this map.")
    for k, name in (("spearman_mass_upper", "P(Θ > β)"), ("spearman_two_sided", "impacts_lower/impacts_upper")):
        if k in adv:
            txt += f" Rank correlation of log δ/ε with {name}: ρ = {adv[k]['rho']:.2f} (p = {adv[k]['p']:.2g})."
    lines.append(txt + "\n")
    if adv.get("diagonals"):
        rows = []
        for dg in adv["diagonals"]:
            rows.append([_fmt(dg["ratio"]), ", ".join(f"({a:g}, {b:g})" for a, b in dg["points"]),
                         ", ".join(f"{x:.2f}" for x in dg["mass_upper"]), ", ".join(f"{x:.2f}" for x in dg["two_sided"]),
                         "yes" if dg["same_regime"] else "no"])
        lines.append("Points of equal δ/ε (if δ/ε alone set the behaviour, each row would be uniform):\n")
        lines.append(_table(["δ/ε", "(δ, ε)", "P(Θ>β)", "impacts low/up", "same regime"], rows))
        sa = adv["spread_all"]
        sd = np.mean([dg["spread_mass_upper"] for dg in adv["diagonals"]])
        lines.append(f"\nMean spread of P(Θ > β) along equal-δ/ε diagonals {sd:.2f}, against {sa['mass_upper']:.2f} "
                     f"over the whole map.\n")


FULL_COMMENTARY = """
## Summary: where we agree with the paper and where we do not

*Written by the engineer after the full run of 2026-12-13 (256x128, Δt = 0.25, 2 shared CPU cores); the numbers
quoted here are from that run, the tables below are regenerated from the saved results.*

1. **The asymptotic Table 1 state is not a P(m,1,0) orbit in the free play.** The stationary periodic PDF (dominant
   eigenvector of the one-period operator) is a narrow blob resting on the upper contact, P(Θ > β) = 0.63, with
   thermal rattling across Θ = β (1.58 entries per period, penetration ~1e-4): the contact equilibrium P(1,0,0)
   broadened by the noise, close to the exact ε = 0 Boltzmann PDF (0.58, 1.55 entries). Independent evidence:
   Monte Carlo from the Fig. 6 start (no grid) gives P(Θ > β) = 0.216 at t = 3000 (PI run: 0.216), 0.419 at 12000
   (NUMERICS.md: 0.41) and 0.515 at 20000, still rising towards the stationary value; paths sampled from the
   stationary PDF enter the contact at the rate of its probability flux to 0.7 % (flux table). The pictures of
   Figs. 6-10 (the bouncing ring, the bimodal Θ marginal of Fig. 7) are long transients: the slowest mode decays in
   ~2800 periods (operator) or more (MC), so the paper's "after 3000 periods the system has not reached its final
   state" is right, but the final state is a different one from what its Figs. 6-7 suggest.
2. **Fig. 11 (ε):** as in the paper, ε <= 1e-4 changes little (P(Θ > β) 0.66, 0.66, 0.63 for ε = 1e-5, 5e-5, 1e-4,
   against 0.58 at ε = 0) and ε = 1e-3 is qualitatively different: the forcing keeps the gear bouncing through the
   free play (P(Θ > β) = 0.24, broad Θ and Φ marginals, one-sided impacts). The Θ marginal is unimodal at every ε.
3. **Fig. 12 (δ):** the trend of the paper is reproduced (δ = 3e-5 two-sided with "a slight asymmetry in favour of
   the upper contact", 0.096 against 0.077; δ >= 1.5e-3 permanent contact), but the numbers follow the exact ε = 0
   Boltzmann values (0.089, 0.249, 0.581, 1, 1): the δ dependence is mostly the noise temperature λ²/(2δ) and the
   tilt 4πδ of the potential, not the deterministic orbit landscape.
4. **Sect. 8 (δ/ε):** high δ/ε is favourable (every map point with δ/ε >= 6 is well behaved; rank correlation with
   P(Θ > β) ρ = 0.75), but δ/ε does not determine the behaviour: along δ/ε = 3 the map runs from two-sided impacts
   (δ = 3e-5) to permanent contact (δ = 3e-3). δ dominates; ε matters only at ε >= 5e-4.
5. **The λ check is not "only a marginal effect":** with resolved B-splines, λ = 1e-4 against 1e-5 changes
   P(Θ > β) from 0.22 to 0.63 and the regime from two-sided to one-sided (the exact ε = 0 values move the same way:
   0.22, 0.58, 1.00). λ = 1e-6 is not resolvable on this grid (σΦ = 4e-5 is half a cell; r = 86). With bilinear
   interpolation the numerical diffusion replaces the noise (r = 10-5000) and the results for λ = 1e-5 and 1e-6 are
   identical (P(Θ > β) = 0.189 both): the insensitivity to λ the paper reports is what numerical diffusion produces.
6. **Deterministic:** no period-2 orbit exists at β = 6e-4 (m <= 4 searched); at β = 8e-4 P(2,1,0) and P(2,1,1) do.

Accuracy. The stationary Table 1 numbers depend on the grid by about ±0.05: P(Θ > β) = 0.29 on 96x48 and
128x64, 0.58 / 0.56 / 0.55 on 192x96 / 256x128 / 384x192 (with the earlier, 1.4x narrower Φ box), 0.63 on 256x128
with the current box. At δ >= 1.5e-3 the default box (sized for the transients' orbits) leaves ~0.5 cells per σΦ:
those PI solves are garbage (negative mass up to 1e5) and the map uses Monte Carlo stand-ins there. PI and MC from
the Fig. 6 start differ significantly at t = 20 (Fig. 8: joint L1 0.46 against an MC noise level of 0.19): the
interpolation smooths the fine filaments of the transient.
"""


def write_report(out, cfg: PaperConfig, *, commentary: str | None = None) -> Path:
    """``out/REPORT.md`` from the saved results (every number is read back from disk)."""
    out = Path(out)
    lines = [f"# Reproduction of \"Stochastic spur gear dynamics by numerical path integration\" ({cfg.name} run)\n",
             f"Generated by `taichi-gear paper{'' if cfg.name == 'full' else ' --' + cfg.name}` (taichi_gear/paper.py) "
             f"from the results under this directory. Table 1 parameters: β = 6e-4, δ = 3e-4, ε = 1e-4, κ = 110, "
             f"λ = 1e-5. PI: {cfg.grid[0]}x{cfg.grid[1]} cells on the default box (`grid.default_grid`), Δt = {cfg.dt:g} "
             f"(K = {round(1 / cfg.dt)}), exact flow map, prefiltered cubic B-spline interpolation, variance-exact noise "
             f"weights; stationary PDFs are the dominant eigenvector of the one-period operator (Arnoldi). Colour bars "
             f"carry values (the paper omitted them).\n"]
    tim = _read_json(out / "timings.json")
    if tim and tim.get("runs"):
        runs = [r for r in tim["runs"] if r.get("config") == cfg.name]
        stages: dict = {}
        for r in runs:
            for k, v in r.items():
                if isinstance(v, (int, float)) and k != "compute_total":
                    stages[k] = stages.get(k, 0.0) + v
        if runs:
            total = sum(r.get("compute_total", 0.0) for r in runs)
            lines.append(f"Compute wall time, summed over the {len(runs)} invocation(s) that built these results (later "
                         f"ones reuse what exists and add only new stages): {total:.0f} s = {total / 60:.1f} min ("
                         + ", ".join(f"{k} {v:.0f} s" for k, v in sorted(stages.items(), key=lambda kv: -kv[1]))
                         + "). Figures, animations and this report come on top.\n")
    if cfg.name != "full":
        lines.append(f"**This is the '{cfg.name}' configuration: coarse grids and short runs; the numbers are not "
                     f"converged and only show that the pipeline works.**\n")
    if commentary is None and cfg.name == "full":
        commentary = FULL_COMMENTARY
    if commentary:
        lines.append(commentary.strip() + "\n")
    _section_det(out, cfg, lines)
    _section_transients(out, cfg, lines)
    _section_11_12(out, cfg, lines)
    _section_lambda(out, cfg, lines)
    _section_flux(out, lines)
    pts = _section_map(out, cfg, lines)
    adv = design_advice(pts) if pts else None
    _section_advice(adv, lines)
    if adv:
        _json_dump(adv, out / "design_advice.json")
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path


# ================================================================================================================
# orchestration
# ================================================================================================================
def make_paper(out=DEFAULT_OUT, mode: str = "full", *, arch=None, progress=_say_default, plot_only=False,
               landscape=True, scheduler=None, workers=None, animations=True, commentary=None,
               stage_progress=False) -> dict:
    """Compute (unless ``plot_only``), plot and report; returns dict(timings, figures, report, wall_s)."""
    if mode not in CONFIGS:
        raise ParamError(f"paper mode {mode!r}; allowed: {', '.join(CONFIGS)}")
    cfg = CONFIGS[mode]
    if workers is not None:
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ParamError(f"--workers {workers!r}; allowed: integer >= 1 (Dask worker processes)")
        cfg = PaperConfig(**dict(cfg.to_dict(), workers=int(workers)))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParamError(f"--out {str(out)!r} exists and is not a directory")
    if plot_only and not (out / "config.json").exists():
        raise ParamError(f"--plot-only: {out} holds no earlier paper run (config.json missing)")
    t0 = time.perf_counter()
    timings = {} if plot_only else compute_paper(out, cfg, arch=arch, progress=progress, landscape=landscape,
                                                 scheduler=scheduler, stage_progress=stage_progress)
    t1 = time.perf_counter()
    figs = plot_paper(out, cfg, progress=progress, animations=animations)
    t2 = time.perf_counter()
    rep = write_report(out, cfg, commentary=commentary)
    return dict(timings=timings, figures=figs, report=rep, wall_s=time.perf_counter() - t0, plot_s=t2 - t1)


def curate(out=DEFAULT_OUT, dest=CURATED_DIR, max_bytes=CURATED_MAX_BYTES) -> list:
    """Copy REPORT.md and the small key figures of ``out`` into ``dest`` (for the README); returns the copies."""
    out, dest = Path(out), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    done = []
    for name in CURATED_FIGURES + ("REPORT.md",):
        src = out / name
        if src.exists() and (name.endswith(".md") or src.stat().st_size <= max_bytes):
            shutil.copy2(src, dest / name)
            done.append(dest / name)
    for name in ("fig2_backlash.png", "fig3_orbits_table1.png", "fig4_orbits_low_damping.png"):
        src = out / "deterministic" / name
        if src.exists() and src.stat().st_size <= max_bytes:
            (dest / "deterministic").mkdir(exist_ok=True)
            shutil.copy2(src, dest / "deterministic" / name)
            done.append(dest / "deterministic" / name)
    return done
