"""The paper end to end: ``make_paper`` (compute, figures, report) and ``curate``.
"""
from __future__ import annotations
import shutil
import time
from pathlib import Path
from taichi_gear.params import ParamError
from taichi_gear.paper.compute import compute_paper
from taichi_gear.paper.config import (CONFIGS, CURATED_DIR, CURATED_FIGURES, CURATED_MAX_BYTES, DEFAULT_OUT,
                                      PaperConfig, say_default)
from taichi_gear.paper.figures import plot_paper
from taichi_gear.paper.report import write_report


# ================================================================================================================
# orchestration
# ================================================================================================================
def make_paper(out=DEFAULT_OUT, mode: str = "full", *, arch=None, progress=say_default, plot_only=False,
               landscape=True, scheduler=None, workers=None, animations=True, commentary=None,
               stage_progress=False) -> dict:
    """Compute (unless ``plot_only``), plot and report; returns dict(timings, figures, report, wall_s)."""
    if mode not in CONFIGS:
        raise ParamError(f"paper mode {mode!r}; allowed: {', '.join(CONFIGS)}")
    cfg = CONFIGS[mode]
    if workers is not None:
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ParamError(f"`workers` = {workers!r}; allowed: integer >= 1 (Dask worker processes)")
        cfg = PaperConfig(**dict(cfg.to_dict(), workers=int(workers)))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParamError(f"`out` = {str(out)!r} exists and is not a directory")
    if plot_only and not (out / "config.json").exists():
        raise ParamError(f"`plot_only`: {out} holds no earlier paper run (config.json missing)")
    t0 = time.perf_counter()
    timings = {} if plot_only else compute_paper(out, cfg, arch=arch, progress=progress, landscape=landscape,
                                                 scheduler=scheduler, stage_progress=stage_progress)
    t1 = time.perf_counter()
    figs = plot_paper(out, cfg, progress=progress, animations=animations)
    t2 = time.perf_counter()
    rep = write_report(out, cfg, commentary=commentary)
    return dict(timings=timings, figures=figs, report=rep, wall_s=time.perf_counter() - t0, plot_s=t2 - t1)


def curate(out=DEFAULT_OUT, dest=CURATED_DIR, max_bytes=CURATED_MAX_BYTES) -> list:
    """Copy REPORT.md, the map's summary and the small key figures of ``out`` into ``dest`` (for the README and the
    docs); returns the copies."""
    out, dest = Path(out), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    done = []
    for name in CURATED_FIGURES + ("REPORT.md", "map_summary.json", "design_advice.json"):
        src = out / name
        if src.exists() and (name.endswith((".md", ".json")) or src.stat().st_size <= max_bytes):
            shutil.copy2(src, dest / name)
            done.append(dest / name)
    for name in ("fig2_backlash.png", "fig3_orbits_table1.png", "fig4_orbits_low_damping.png"):
        src = out / "deterministic" / name
        if src.exists() and src.stat().st_size <= max_bytes:
            (dest / "deterministic").mkdir(exist_ok=True)
            shutil.copy2(src, dest / "deterministic" / name)
            done.append(dest / "deterministic" / name)
    return done
