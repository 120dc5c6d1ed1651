"""Export one result (PI, Monte Carlo or stationary) as a labelled xarray dataset in netCDF or zarr.

The dataset has dims (time or phase, theta, phi), the PDFs, their marginals, the masses and metrics under the
variable names of a sweep's dataset (pdf_mean, marg_theta, marg_phi, mass_upper, ...), and attrs with the
parameters (beta, delta, eps, kappa, lam with their symbols and units), status, message, kind, grid, dt and the
package version (taichi_gear.export.open_result; in Python: xarray.open_dataset(FILE)). result.npz stays the
native format; this writes a copy. netCDF goes through h5netcdf or netCDF4 when installed, else scipy (netCDF3);
zarr needs the zarr package.

Examples:
  taichi-gear export outputs/demo/pi                       (writes outputs/demo/pi/result.nc)
  taichi-gear export outputs/mc_demo --to zarr --out mc.zarr   (with the zarr package installed)
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.commands.common import check_out_dir, check_out_file, check_result_dir
from taichi_gear.export import DEFAULT_SUFFIX, FORMATS, open_result, require_zarr, write_dataset

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("result_dir", help="a directory written by taichi-gear pi, pi --stationary, mc or demo (its pi/ "
                                      "or stationary/)")
    p.add_argument("--to", default="netcdf", choices=FORMATS, help="netcdf (default: one .nc file) or zarr (a "
                                                                    "directory store; needs the zarr package)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the file (netcdf) or store (zarr) to write (default DIR/result.nc or DIR/result.zarr); an "
                        "existing one is replaced")


def run(args) -> int:
    d = check_result_dir(args.result_dir)
    if args.to == "zarr":
        require_zarr()
    out = Path(args.out) if args.out else d / f"result{DEFAULT_SUFFIX[args.to]}"
    if args.to == "zarr":
        check_out_dir(out, "--out")
    else:
        check_out_file(out, "--out")
    ds = open_result(d)
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    path, engine = write_dataset(ds, out, to=args.to)
    print(f"export: wrote {path} ({args.to}, engine {engine}): {ds.attrs['kind']} result, "
          f"{len(ds.data_vars)} variables, dims {', '.join(f'{k} {n}' for k, n in ds.sizes.items())}; "
          f"status {ds.attrs['status']}")
    return 0
