"""`taichi-gear plot DIR --exceedance` (viz.exceedance): the curves of a saved stationary result are drawn and their
summary printed; a result without a stationary PDF and a clash with --time are one-line errors."""
import numpy as np

from taichi_gear import cli
from taichi_gear.analysis.fatigue import exceedance
from taichi_gear.grid import Grid
from taichi_gear.io import save_result
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams

P0 = GearParams(eps=0.0, delta=3e-2, lam=1e-3)


def _stationary(tmp_path, phases=True):
    p = P0
    b, st, sp = p.beta, p.sigma_theta, p.sigma_phi
    g = Grid(theta_min=-b - 8 * st, theta_max=b + p.contact_offset + 8 * st, n_theta=200, phi_min=-7 * sp,
             phi_max=7 * sp, n_phi=100)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    arrays = dict(theta=g.theta, phi=g.phi, pdf=pdf, pdf_mean=pdf)
    if phases:
        arrays["phases"] = np.stack([pdf] * 4)
    out = tmp_path / ("stationary" if phases else "pi")
    save_result(out, arrays, dict(kind="stationary" if phases else "pi", params=p.to_dict(), grid=g.to_dict(),
                                  status="ok"))
    return out, g, pdf


def test_plot_exceedance_draws_the_curves(tmp_path, capsys):
    out, g, pdf = _stationary(tmp_path)
    assert cli.main(["plot", str(out), "--exceedance"]) == 0
    text = capsys.readouterr().out
    png = out / "exceedance.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    ex = exceedance(pdf, [0.0], g.theta, g.phi, P0)        # four equal phases give the one PDF's curve
    assert f"plot: exceedance {ex.status}: {ex.message}" in text
    assert cli.main(["plot", str(out), "--exceedance", "--out", str(tmp_path / "e.png")]) == 0
    assert (tmp_path / "e.png").exists()


def test_plot_exceedance_refuses_what_it_cannot_draw(tmp_path, capsys):
    out, _, _ = _stationary(tmp_path, phases=False)
    assert cli.main(["plot", str(out), "--exceedance"]) == 2
    err = capsys.readouterr().err
    assert "no stationary PDF" in err and len(err.strip().splitlines()) == 1
    out, _, _ = _stationary(tmp_path)
    assert cli.main(["plot", str(out), "--exceedance", "--time", "0.5"]) == 2
    assert "--time" in capsys.readouterr().err
