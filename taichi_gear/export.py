"""A saved result as a labelled ``xarray.Dataset``, and that dataset as netCDF or zarr.

``open_result(DIR)`` reads ``DIR/result.npz`` (``io.read_result``; the npz stays the native format) of any kind of
run and labels it: dims (time or phase, theta, phi), the variables below, the coordinates, and attrs with the
parameters (their symbols and units), the status and message, the kind, the package version, the grid and Δt. The
names are those of a sweep's dataset (``sweep.dataset``: pdf_mean, marg_theta, marg_phi, the metric names, theta,
phi), so one selection works on a single result and on a sweep:

=========================  ================================  =======================================================
dataset variable           result.npz array                  meaning
=========================  ================================  =======================================================
pdf_mean (theta, phi)      pdf_mean                          period-averaged PDF (PI/MC: over the last period)
marg_theta, marg_phi       marg_theta_mean, marg_phi_mean    marginals of pdf_mean (as a sweep's)
pdf (theta, phi)           pdf                               final PDF (PI/MC), PDF at phase 0 (stationary)
marg_theta_pdf, ..._phi..  marg_theta, marg_phi              marginals of pdf
pdf_snapshots (time, ...)  snapshots                         PI/MC snapshots; coordinate time = snapshot_times
marg_*_snapshots           snap_marg_theta, snap_marg_phi    their marginals
pdf_phases (phase, ...)    phases                            stationary PDF after step j+1 of the period, phase
                                                             (j+1)/K (1 is phase 0); marg_*_phases their marginals
mass, neg_mass, ... (step_time)  mass, out_transport, ...    PI per-step bookkeeping; coordinate step_time
eigenvalues_real, _imag    eigenvalues                       stationary: the dominant eigenvalues (complex split:
                                                             netCDF has no complex type)
region_mass (region)       region_mass                       MC: fractions of paths in Θ < −β, |Θ| <= β, Θ > β
=========================  ================================  =======================================================

Every other array keeps its npz name (MC: pdf_batches (batch, theta, phi), impacts_sides_mean (side), ...; an
array this table does not know gets dims ``<name>_dim<i>``). The landscape metrics of pdf_mean (meta['metrics'], or
the error estimate's ``fine_metrics`` of a time-stepped PI run: mass_lower, mass_free, mass_upper, impacts_*,
force_*, regime) are 0-d variables under the same names as a sweep's metrics, with their ± in the attr ``error``
where the error estimate gives one; the gear metrics of meta['gear'] are ``gear_<name>`` (as a sweep's).

The attrs are netCDF-safe: numbers and strings only (a bool is 0/1, None is left out, a nested dict is flattened
one level for grid, arch, timings and bookkeeping, e.g. ``grid_n_theta``), and ``meta_json`` holds the whole
meta.json text, so nothing of the metadata is lost. ``write_dataset`` writes netCDF through the first engine
installed of h5netcdf, netCDF4 and scipy (netCDF3, always there), or zarr when the zarr package is installed.
"""
from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np

from taichi_gear.io import read_result
from taichi_gear.params import PARAM_NAMES, ParamError

__all__ = ["open_result", "write_dataset", "netcdf_engine", "FORMATS", "NETCDF_ENGINES", "PARAM_SYMBOLS",
           "PARAM_UNITS", "DEFAULT_SUFFIX"]

FORMATS = ("netcdf", "zarr")
NETCDF_ENGINES = ("h5netcdf", "netCDF4", "scipy")   # tried in this order; scipy (netCDF3) is a dependency
DEFAULT_SUFFIX = {"netcdf": ".nc", "zarr": ".zarr"}
PARAM_SYMBOLS = {"beta": "β", "delta": "δ", "eps": "ε", "kappa": "κ", "lam": "λ", "kappa_amp": "a",
                 "kappa_phase": "ψ"}
PAPER_UNITS = "dimensionless, eq. (9)-(11)"
PARAM_UNITS = {"beta": PAPER_UNITS, "delta": PAPER_UNITS, "eps": PAPER_UNITS, "kappa": PAPER_UNITS,
               "lam": PAPER_UNITS, "kappa_amp": "dimensionless, κ(t) = κ (1 + a cos(2πt + ψ)) (beyond the paper)",
               "kappa_phase": "rad, κ(t) = κ (1 + a cos(2πt + ψ)) (beyond the paper)"}
FLATTENED = ("grid", "arch", "timings", "bookkeeping")   # meta dicts whose scalars become attrs <key>_<name>
REGIONS = ["lower", "free", "upper"]                      # Θ < −β, |Θ| <= β, Θ > β
SIDES = ["drive", "back"]                                 # Θ > β, Θ < −β (the Monte Carlo counters)

# npz name -> (dataset name, dims, long_name); the dims are filled in per kind where they depend on it
_NAMES = {
    "pdf_mean": ("pdf_mean", ("theta", "phi"), "period-averaged joint PDF p(Θ, Φ), normalised on the grid"),
    "marg_theta_mean": ("marg_theta", ("theta",), "marginal PDF p(Θ) of pdf_mean"),
    "marg_phi_mean": ("marg_phi", ("phi",), "marginal PDF p(Φ) of pdf_mean"),
    "marg_theta": ("marg_theta_pdf", ("theta",), "marginal PDF p(Θ) of pdf"),
    "marg_phi": ("marg_phi_pdf", ("phi",), "marginal PDF p(Φ) of pdf"),
    "snapshots": ("pdf_snapshots", ("time", "theta", "phi"), "joint PDF p(Θ, Φ) at the snapshot times"),
    "snap_marg_theta": ("marg_theta_snapshots", ("time", "theta"), "marginal PDF p(Θ) at the snapshot times"),
    "snap_marg_phi": ("marg_phi_snapshots", ("time", "phi"), "marginal PDF p(Φ) at the snapshot times"),
    "phases": ("pdf_phases", ("phase", "theta", "phi"), "stationary periodic PDF p(Θ, Φ) at the phases"),
    "mass": ("mass", ("step_time",), "mass on the grid after each step"),
    "out_transport": ("out_transport", ("step_time",), "mass the transport moved off the grid in each step"),
    "out_noise": ("out_noise", ("step_time",), "mass the noise kernel moved off the grid in each step"),
    "min_value": ("min_value", ("step_time",), "smallest PDF value after each step"),
    "neg_mass": ("neg_mass", ("step_time",), "negative mass on the grid after each step"),
    "clip_added": ("clip_added", ("step_time",), "mass added by clipping negative values in each step"),
    "renorm_factor": ("renorm_factor", ("step_time",), "renormalisation factor of each step (1: none)"),
    "residual": ("residual", (), "stationary solver: measured residual |P p - p|_1 / |p|_1"),
    "relaxation_periods": ("relaxation_periods", (), "1/e time of the slowest transient", "forcing periods"),
    "paths": ("paths", (), "Monte Carlo paths"),
    "pdf_batches": ("pdf_batches", ("batch", "theta", "phi"), "final PDF of each path batch"),
    "samples_batches": ("samples_batches", ("batch",), "samples in each batch's final histogram"),
    "pdf_mean_batches": ("pdf_mean_batches", ("batch", "theta", "phi"), "period-averaged PDF of each path batch"),
    "samples_mean_batches": ("samples_mean_batches", ("batch",), "samples in each batch's period average"),
    "mass_outside": ("mass_outside", (), "fraction of paths off the grid at the end"),
    "mass_outside_mean": ("mass_outside_mean", (), "fraction of path samples off the grid in the period average"),
    "mass_outside_snapshots": ("mass_outside_snapshots", ("time",), "fraction of paths off the grid at the snapshots"),
    "region_mass": ("region_mass", ("region",), "fraction of paths in each contact region at the end"),
    "impacts_mean": ("impacts_mean", (), "impacts per path over the run, both contacts"),
    "separations_mean": ("separations_mean", (), "separations per path over the run, both contacts"),
    "impacts_sides_mean": ("impacts_sides_mean", ("side",), "impacts per path over the run on each side"),
    "separations_sides_mean": ("separations_sides_mean", ("side",), "separations per path over the run on each side"),
    "nan_paths": ("nan_paths", (), "paths whose state became NaN"),
    "theta_paths": ("theta_paths", ("path",), "final Θ of each path"),
    "phi_paths": ("phi_paths", ("path",), "final Φ of each path"),
    "impacts_paths": ("impacts_paths", ("path",), "impacts of each path, both sides"),
    "separations_paths": ("separations_paths", ("path",), "separations of each path, both sides"),
}
_COORDS = ("theta", "phi", "snapshot_times", "step_times", "eigenvalues")   # npz arrays that are not variables


def _kind(arrays, meta) -> str:
    k = str(meta.get("kind", ""))
    if k in ("pi", "mc", "stationary"):
        return k
    return "stationary" if "phases" in arrays else "mc" if "paths" in arrays else "pi"


def _pdf_name(kind: str) -> str:
    return "stationary periodic PDF p(Θ, Φ) at phase 0" if kind == "stationary" else \
        "joint PDF p(Θ, Φ) at the end of the run"


def _variables(arrays, kind) -> dict:
    """{name: (dims, values, attrs)} of the npz arrays (``_NAMES``, else dims ``<name>_dim<i>``)."""
    out = {"pdf": (("theta", "phi"), arrays["pdf"], dict(long_name=_pdf_name(kind)))} if "pdf" in arrays else {}
    for key, a in arrays.items():
        if key in _COORDS or key == "pdf":
            continue
        a = np.asarray(a)
        name, dims, long_name, *units = _NAMES.get(key, (key, None, f"{key} (result.npz)"))
        if dims is None or len(dims) != a.ndim:
            dims = tuple(f"{key}_dim{i}" for i in range(a.ndim))
        attrs = dict(long_name=long_name)
        if units:
            attrs["units"] = units[0]
        out[name] = (dims, a, attrs)
    if "phases" in arrays:          # the marginals of the phases, as the snapshots have them
        ph = np.asarray(arrays["phases"])
        th, phi = np.asarray(arrays["theta"]), np.asarray(arrays["phi"])
        dth, dphi = float(th[1] - th[0]), float(phi[1] - phi[0])
        out["marg_theta_phases"] = (("phase", "theta"), ph.sum(axis=2) * dphi,
                                    dict(long_name="marginal PDF p(Θ) at the phases"))
        out["marg_phi_phases"] = (("phase", "phi"), ph.sum(axis=1) * dth,
                                  dict(long_name="marginal PDF p(Φ) at the phases"))
    if "eigenvalues" in arrays:
        z = np.asarray(arrays["eigenvalues"]).ravel()
        out["eigenvalues_real"] = (("eigenvalue",), np.real(z), dict(long_name="real part of the dominant "
                                                                               "eigenvalues of the period operator"))
        out["eigenvalues_imag"] = (("eigenvalue",), np.imag(z), dict(long_name="imaginary part of the dominant "
                                                                               "eigenvalues of the period operator"))
    return out


def _metrics(meta, taken) -> dict:
    """0-d variables of the landscape metrics (sweep names, with their ± as attr ``error``) and gear_<name>."""
    est = meta.get("error_estimate") or {}
    metrics = meta.get("metrics") or est.get("fine_metrics") or {}
    errors = est.get("metrics") or {}
    out = {}
    for k, v in metrics.items():
        if k in taken or isinstance(v, bool) or not isinstance(v, (int, float, str)):
            continue
        attrs = dict(long_name=f"landscape metric {k} of pdf_mean (analysis.landscape_metrics)")
        e = errors.get(k)
        if isinstance(e, (int, float)) and not isinstance(e, bool):
            attrs["error"] = float(e)
        out[k] = ((), np.array(v if isinstance(v, str) else float(v), dtype=object if isinstance(v, str) else float),
                  attrs)
    for k, v in (meta.get("gear") or {}).items():
        name = f"gear_{k}"
        if name in taken or isinstance(v, bool):
            continue
        if isinstance(v, str):                 # 'inf' and 'nan' are kept as strings in meta.json
            try:
                v = float(v)
            except ValueError:
                continue
        if isinstance(v, (int, float)):
            out[name] = ((), np.array(float(v)), dict(long_name=f"gear metric {k} (analysis.gear_metrics)"))
    return out


def _attr_value(v):
    """``v`` as a netCDF attribute (a number, a string or a 1-D numeric array), or None when it is not one."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float, str)):
        return v
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                  for x in v):
        return np.asarray(v, dtype=float)
    return None


def _attrs(meta, kind, source) -> dict:
    """The netCDF-safe attrs of a result (module docstring)."""
    attrs = dict(title=f"taichi_gear result ({kind})", kind=kind, source=str(source),
                 status=str(meta.get("status", "not recorded")), message=str(meta.get("message", "") or ""),
                 package_version=str(meta.get("package_version", "")))
    for k, v in meta.items():
        if k in attrs or k in FLATTENED or k == "params":
            continue
        a = _attr_value(v)
        if a is not None:
            attrs[k] = a
    for group in FLATTENED:
        d = meta.get(group)
        if isinstance(d, dict):
            for k, v in d.items():
                a = _attr_value(v)
                if a is not None:
                    attrs[f"{group}_{k}"] = a
        elif _attr_value(d) is not None:
            attrs[group] = _attr_value(d)
    params = meta.get("params") or {}
    for n in PARAM_NAMES:
        if n in params:
            attrs[n] = float(params[n])
            attrs[f"{n}_symbol"] = PARAM_SYMBOLS[n]
            attrs[f"{n}_units"] = PARAM_UNITS[n]
    attrs["meta_json"] = json.dumps(meta, sort_keys=True)
    return attrs


def open_result(path):
    """A saved result (``pi``, ``pi --stationary`` or ``mc``) as a labelled ``xarray.Dataset``, in memory.

    Parameters
    ----------
    path : a result directory or its ``result.npz`` (``io.read_result``)

    Returns
    -------
    xarray.Dataset
        dims (time or phase, theta, phi), and step_time (PI), batch, region, side (MC), eigenvalue (stationary);
        variables and names as in the module docstring (pdf_mean, marg_theta and marg_phi as a sweep's);
        coords theta (Θ), phi (Φ = dΘ/dt), time (the snapshot times, forcing periods) or phase ((j + 1)/K for the
        PDF after step j + 1 of the period); attrs: kind, status, message, package_version, the parameters (β, δ,
        ε, κ, λ, a, ψ under their names, with ``<name>_symbol`` and ``<name>_units``), grid_*, dt and the other
        scalars of meta.json, meta_json (all of it). The values are those of the npz, unchanged.
    """
    import xarray as xr  # lazy: xarray (~0.7 s)

    arrays, meta = read_result(path)
    kind = _kind(arrays, meta)
    coords = {"theta": ("theta", np.asarray(arrays["theta"]),
                        dict(long_name="Θ, relative angular displacement (cell centres)", units=PAPER_UNITS)),
              "phi": ("phi", np.asarray(arrays["phi"]),
                      dict(long_name="Φ = dΘ/dt, relative angular velocity (cell centres)", units=PAPER_UNITS))}
    if "snapshot_times" in arrays:
        coords["time"] = ("time", np.asarray(arrays["snapshot_times"], dtype=float),
                          dict(long_name="t, time of the snapshots", units="forcing periods"))
    if "step_times" in arrays:
        coords["step_time"] = ("step_time", np.asarray(arrays["step_times"], dtype=float),
                               dict(long_name="t at the end of each step", units="forcing periods"))
    if "phases" in arrays:
        K = len(arrays["phases"])
        coords["phase"] = ("phase", (np.arange(K) + 1.0) / K,
                           dict(long_name="phase t mod 1 of the forcing period after step j + 1 (1 is phase 0)",
                                units="forcing periods"))
    variables = _variables(arrays, kind)
    dims = {d for v in variables.values() for d in v[0]}
    if "region" in dims:
        coords["region"] = ("region", np.array(REGIONS, dtype=object),
                            dict(long_name="contact region: Θ < −β, |Θ| <= β, Θ > β"))
    if "side" in dims:
        coords["side"] = ("side", np.array(SIDES, dtype=object),
                          dict(long_name="contact side: drive Θ > β, back Θ < −β"))
    variables.update(_metrics(meta, set(variables) | set(coords)))
    return xr.Dataset(variables, coords=coords, attrs=_attrs(meta, kind, path))


def netcdf_engine() -> str:
    """The first of ``NETCDF_ENGINES`` whose package is installed (scipy, a dependency, at the latest)."""
    for e in NETCDF_ENGINES:
        if importlib.util.find_spec(e) is not None:
            return e
    raise ParamError("netCDF needs one of the packages h5netcdf, netCDF4 or scipy; allowed: pip install scipy")


def _check_attrs(ds) -> None:
    """ValueError naming the first attr that netCDF cannot store (None, bool, dict, a list of strings)."""
    for where, attrs in [("the dataset", ds.attrs)] + [(f"variable {k}", v.attrs) for k, v in ds.variables.items()]:
        for k, v in attrs.items():
            ok = (isinstance(v, (str, int, float, np.number)) and not isinstance(v, (bool, np.bool_))) or \
                 (isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind in "iuf")
            if not ok:
                raise ValueError(f"attr {k!r} of {where} is {type(v).__name__}, which netCDF cannot store")


def write_dataset(ds, path, to: str = "netcdf") -> tuple:
    """Write ``ds`` to ``path`` as netCDF (one file, ``netcdf_engine``) or zarr (a directory store, overwritten).

    Returns
    -------
    (Path, str)
        The path written and the engine ('h5netcdf', 'netCDF4', 'scipy' or 'zarr').

    Raises
    ------
    ParamError
        ``to`` is not one of ``FORMATS``, or 'zarr' without the zarr package (the message names the package).
    """
    if to not in FORMATS:
        raise ParamError(f"`to` = {to!r}; allowed: {', '.join(FORMATS)}")
    path = Path(path)
    _check_attrs(ds)
    if to == "zarr":
        require_zarr()
        with warnings.catch_warnings():      # zarr 3 says consolidated metadata is outside its spec; xarray reads it
            warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
            ds.to_zarr(path, mode="w")
        return path, "zarr"
    engine = netcdf_engine()
    ds.to_netcdf(path, engine=engine)
    return path, engine


def require_zarr() -> None:
    """ParamError (exit 2 on the command line) unless the zarr package is installed."""
    if importlib.util.find_spec("zarr") is None:
        raise ParamError("zarr output needs the 'zarr' package, which is not installed; allowed: pip install zarr, "
                         "or --to netcdf")
