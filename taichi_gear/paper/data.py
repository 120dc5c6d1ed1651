"""Reading the saved runs of the paper reproduction back: results, sweep points, the landscape dataset,
and the reliability verdict of a stationary point.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from taichi_gear.grid import Grid
from taichi_gear.io import read_result
from taichi_gear.metrics import marginals, normalise
from taichi_gear.paper.config import NEG_MASS_FLAG, table1_params
from taichi_gear.params import GearParams
from taichi_gear.stencils import prolong
from taichi_gear.sweep import POINTS_DIR, load_point, load_sweep, point_key


def unreliable(metrics, status=None) -> bool:
    """A stationary PI solve whose metrics are not to be used: its earned status (``trust.assess`` on the rules of
    ``pi --stationary``) is 'unreliable', or negative mass > NEG_MASS_FLAG, a non-finite metric, or a solver status
    other than 'ok' (e.g. a complex dominant eigenvalue)."""
    if status is not None and str(status) == "unreliable":
        return True
    neg = metrics.get("negative_mass", 0.0)
    vals = [metrics.get(k, 0.0) for k in ("mass_upper", "impacts_upper", "impacts_lower")]
    return bool(not all(np.isfinite(vals)) or (neg is not None and neg > NEG_MASS_FLAG)
                or str(metrics.get("solver_status", "ok")) != "ok")


def nearest_index(times, t):
    times = np.asarray(times, dtype=float)
    return int(np.argmin(np.abs(times - t)))


def marginals_of(pdf, theta, phi):
    return marginals(normalise(pdf, theta, phi), theta, phi)


def sweep_or_none(d: Path):
    try:
        return load_sweep(d)
    except FileNotFoundError:
        return None


def sweep_point(out: Path, sweep_dir: str, p: GearParams):
    """The sweep point file of ``p`` under ``out/sweep_dir`` as ``sweep.load_point`` (None if missing)."""
    f = out / sweep_dir / POINTS_DIR / f"{point_key(p)}.npz"
    return load_point(f) if f.exists() else None


def _node_grid(th, ph):
    ht, hp = th[1] - th[0], ph[1] - ph[0]
    return Grid(theta_min=float(th[0] - ht / 2), theta_max=float(th[-1] + ht / 2), n_theta=len(th),
                phi_min=float(ph[0] - hp / 2), phi_max=float(ph[-1] + hp / 2), n_phi=len(ph))


def stationary_on(st, theta, phi, key="pdf"):
    """The stationary point ``st``'s PDF ``arrays[key]`` at the nodes (theta, phi) of a time-stepped run: each map
    point has its own grid, so it is resampled (cubic B-spline, zero outside its box) unless the nodes agree."""
    p, th, ph = st["arrays"][key], st["coords"]["theta"], st["coords"]["phi"]
    if th.shape == theta.shape and ph.shape == phi.shape and np.allclose(th, theta) and np.allclose(ph, phi):
        return p
    return prolong(p, _node_grid(th, ph), _node_grid(theta, phi))


def stationary_center(out, cfg):
    return sweep_point(out, "landscape", table1_params())


def orbit_overlay(out, ds):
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


def map_dataset(out, ds):
    """The landscape dataset with the metrics of ``unreliable`` PI points replaced by their Monte Carlo stand-in
    (``landscape_mc.json``) and ``result_status`` by the stand-in's own status; returns (dataset,
    {(delta, eps): 'PI' | 'MC' | 'PI (unreliable)'})."""
    mc = (read_json_or_none(out / "landscape_mc.json") or {}).get("points", {})
    ds = ds.copy(deep=True)
    src = {}
    base = table1_params()
    for i, d in enumerate(ds["delta"].values):
        for j, e in enumerate(ds["eps"].values):
            sel = ds.isel(delta=i, eps=j)
            m = {k: sel[k].item() for k in ("mass_upper", "impacts_upper", "impacts_lower", "negative_mass",
                                             "solver_status") if k in sel}
            key = (float(d), float(e))
            if "method" in sel and sel["method"].item() == "MC":
                src[key] = "MC"           # the sweep's stand-in: its metrics and status are in the dataset
                continue
            earned = sel["result_status"].item() if "result_status" in sel else None
            if not unreliable(m, earned):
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
            if "method" in ds:
                ds["method"][i, j] = "MC"
            if "result_status" in ds:          # the map shows the stand-in's own status
                ds["result_status"][i, j] = r.get("status", "unreliable")
    return ds, src


def read_json_or_none(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
