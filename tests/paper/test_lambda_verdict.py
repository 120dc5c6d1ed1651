"""The λ check's verdict in the paper report names the λ whose own status is unreliable, besides the diffusion
ratio r (a resolved r does not make a result trustworthy)."""
from taichi_gear.paper.report import _lambda_verdict


def _row(up, std_phi, r, status):
    return dict(mass_upper=up, std_phi=std_phi, diffusion_r=r, status=status)


def test_the_verdict_names_the_unreliable_lambda_even_where_r_is_small():
    rows = {("bspline", 1e-4): _row(0.22, 4.2e-3, 6e-4, "ok"), ("bspline", 1e-5): _row(0.57, 4.3e-4, -4e-3, "ok"),
            ("bspline", 1e-6): _row(0.84, 4.3e-4, -0.108, "unreliable")}
    text = _lambda_verdict(rows)
    assert "resolved (|r| < 1) at λ = 1e-04, 1e-05, 1e-06" in text
    assert text.endswith("Unreliable by its own status (error estimate or checks; not to be read as the answer) at "
                         "λ = 1e-06.")
    rows[("bspline", 1e-6)]["status"] = "warning"
    assert "Unreliable" not in _lambda_verdict(rows)
