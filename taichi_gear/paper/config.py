"""Configuration of the paper reproduction: output locations, tuning constants, the quick and full
PaperConfig and the small helpers every stage of ``taichi_gear.paper`` shares.
"""
from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from taichi_gear.grid import default_grid
from taichi_gear.io import atomic_write_text, jsonable
from taichi_gear.params import GearParams, preset

# ---- tuning constants ---------------------------------------------------------------------------------------------
DEFAULT_OUT = "outputs/paper"


CURATED_DIR = "outputs/curated/paper"


CURATED_FIGURES = ("fig6_snapshots.png", "fig7_marginals.png", "fig8_mc_vs_pi.png", "fig9_snapshots.png",
                   "fig10_long_runs.png", "fig11_eps.png", "fig12_delta.png", "lambda_check.png",
                   "map_mass_upper.png", "map_impacts_lower.png", "map_regime.png", "map_relaxation_periods.png",
                   "masses_vs_time.png")


CURATED_MAX_BYTES = 300_000      # a curated PNG larger than this is not copied


R_NUMERICS = 1.0                 # |r| above this: the interpolation's diffusion exceeds the physical noise


R_SMALL = 0.1                    # |r| below this: numerical diffusion small (diagnostics.R_WARN)


NEG_MASS_FLAG = 0.01             # a stationary PDF with more negative mass than this is flagged under-resolved


FLUX_Z_OK = 4.0                  # flux check passes when |PI − MC| < this × MC standard error ...


FLUX_RTOL = 0.05                 # ... or within this relative difference (PI discretisation error)


LOG_MARGINAL_DECADES = 6         # log rows of the marginal figures show this many decades below the maximum


MAP_FIGSIZE = (12.0, 7.5)        # the map cells of δ = 1.5e-4 / 3e-4 are narrow on the log axis


SNAPSHOT_DPI = 80                # dpi of the multi-panel snapshot figures (keeps the PNGs < 300 KB)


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
    det_quick: bool                   # dynamics.study QUICK settings for Figs. 3-4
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
    stationary_max_nodes: int | None = None   # node cap of each map point's stationary solve (None: pi --stationary's)
    map_standin: str = "mc"           # an unreliable map point's stand-in: the sweep's long Monte Carlo check ('mc',
                                      # sweep.standin) or 'none' (then the short one of landscape_mc.json)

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
                         long_mc_periods=2000, long_mc_chunk=250, stationary_max_nodes=20_000,
                         map_standin="none"),
    "tiny": PaperConfig(name="tiny", grid=(40, 24), dt=0.25, transient_periods=3, long_periods=12,
                        long_snapshot_every=4, fig10_times=(4, 8, 12), mc_paths=2000, mc_dt=0.05,
                        deltas=(3e-4, 3e-3), epss=(1e-4, 1e-3), lams=(1e-5, 1e-6), orbit_max_period=1,
                        orbit_shape=(16, 24), orbit_wall=None, det_quick=True, flux_points=((3e-4, 1e-4),),
                        flux_paths=1000, flux_periods=2, workers=2, anim_max_frames=8, checkpoint_every=4,
                        mc_map_paths=500, mc_map_burn_max=50, mc_map_count=2, long_mc_paths=200,
                        long_mc_periods=20, long_mc_chunk=10, stationary_max_nodes=2_000,
                        map_standin="none"),
}


def say_default(s):
    print(f"paper: {s}", file=sys.stderr, flush=True)


def table1_params() -> GearParams:
    return preset("table1")


def paper_grid(p: GearParams, cfg: PaperConfig):
    return default_grid(p, cfg.grid)


def json_dump(obj, path: Path):
    atomic_write_text(path, json.dumps(jsonable(obj), indent=2, sort_keys=True) + "\n")


def result_done(d: Path, **expect) -> bool:
    """A finished result directory whose meta has the expected values (grid compared as dict)."""
    if not (d / "result.npz").exists() or not (d / "meta.json").exists():
        return False
    try:
        meta = json.loads((d / "meta.json").read_text())
    except (OSError, ValueError):
        return False
    return all(meta.get(k) == v for k, v in expect.items())
