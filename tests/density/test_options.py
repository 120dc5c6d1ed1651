"""The options of run_pi as value objects (taichi_gear/density/options.py): checked when made, with messages that
name the argument; the keyword form builds the same objects, and both give the same run bit for bit."""
from pathlib import Path

import numpy as np
import pytest

from taichi_gear import CheckpointOptions, SaveOptions, Scheme, run_pi
from taichi_gear.density.options import pi_options
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit
from taichi_gear.params import GearParams, ParamError


@pytest.mark.parametrize("make, text", [
    (lambda: Scheme(interp="cubic"), "^interp = 'cubic'; allowed: linear, bspline"),
    (lambda: Scheme(flow="em"), "^flow = 'em'; allowed: exact, rk4"),
    (lambda: Scheme(cache="sometimes"), "^cache = 'sometimes'"),
    (lambda: Scheme(clip_negative="no"), "^clip_negative = 'no'; allowed: True or False"),
    (lambda: SaveOptions(snapshots_per_period=-1), "^snapshots_per_period = -1"),
    (lambda: SaveOptions(snapshot_every=0), "^snapshot_every = 0; allowed: integer >= 1 periods"),
    (lambda: SaveOptions(out_dir=3), "^out_dir = 3"),
    (lambda: SaveOptions(diagnostics=None), "^diagnostics = None"),
    (lambda: SaveOptions(snapshots_per_period=5).check_steps(4), r"^snapshots_per_period = 5; allowed: integer 0\.\.4"),
])
def test_options_are_checked_when_made(make, text):
    with pytest.raises(ParamError, match=text):
        make()


def test_keyword_form_builds_the_objects():
    scheme, save, ck = pi_options(interp="linear", out_dir="o", snapshot_every=3, checkpoint_every=2, resume=True)
    assert scheme == Scheme(interp="linear") and save == SaveOptions(out_dir=Path("o"), snapshot_every=3)
    assert ck == CheckpointOptions(every=2, resume=True)
    assert pi_options() == (Scheme(), SaveOptions(), CheckpointOptions())
    given = Scheme(flow="rk4")
    assert pi_options(scheme=given, diagnostics=False)[0] is given
    with pytest.raises(ParamError, match="^interp given both as a keyword and in scheme"):
        pi_options(scheme=given, interp="linear")
    with pytest.raises(ParamError, match="^save = "):
        pi_options(save=dict(out_dir="o"))
    with pytest.raises(TypeError, match="unexpected keyword argument 'snapshots'"):
        pi_options(snapshots=3)


def test_objects_and_keywords_give_the_same_run(ti_cpu, tmp_path):
    grid = Grid(theta_min=-1.2e-3, theta_max=1.2e-3, n_theta=24, phi_min=-6e-3, phi_max=6e-3, n_phi=20)
    p, init = GearParams(lam=3e-4), GaussInit(mt=0.0, mp=0.0, st=2e-4, sp=1e-3)
    kw = run_pi(p, grid, dt=0.25, periods=2, init=init, interp="linear", clip_negative=True, snapshots_per_period=4,
                out_dir=tmp_path / "kw", checkpoint_every=1, progress=False, diagnostics=False)
    ob = run_pi(p, grid, dt=0.25, periods=2, init=init, scheme=Scheme(interp="linear", clip_negative=True),
                save=SaveOptions(out_dir=tmp_path / "ob", snapshots_per_period=4, diagnostics=False),
                checkpoint=CheckpointOptions(every=1), progress=False)
    for k, a in kw.arrays.items():
        assert np.array_equal(a, ob.arrays[k]), k
    assert kw.meta["interp"] == ob.meta["interp"] == "linear" and ob.meta["clip_negative"] is True
    assert (tmp_path / "ob" / "checkpoint.npz").exists() and ob.out_dir == str(tmp_path / "ob")
