"""What every long run shares (taichi_gear/runs.py): the fingerprint of its settings, checkpoints written atomically
and refused when made with other settings (naming each setting), the checkpoint options, and ParamError's marked
argument names that the command line spells as its flags."""
import json
import pickle

import numpy as np
import pytest

from taichi_gear.params_cli import FLAGS, as_flags
from taichi_gear.params import ParamError
from taichi_gear.runs import (CheckpointOptions, diff_settings, fingerprint, load_checkpoint, save_checkpoint,
                              whole_number)

SETTINGS = dict(params=dict(beta=6e-4, lam=1e-5), grid=dict(theta_min=-1e-3, theta_max=1e-3, n_theta=16,
                                                            phi_min=-5e-3, phi_max=5e-3, n_phi=12),
                steps_per_period=4, interp="bspline", init="gauss:0,0,1e-4,1e-3")


def test_fingerprint_is_canonical_json():
    a = fingerprint(dict(b=np.int64(2), a=np.float64(0.5), c=[np.int32(1)]))
    assert a == fingerprint(dict(a=0.5, c=[1], b=2)) == '{"a": 0.5, "b": 2, "c": [1]}'
    # the layout of the PI checkpoints written before: json.dumps(..., sort_keys=True) of the same dict
    assert fingerprint(SETTINGS) == json.dumps(SETTINGS, sort_keys=True)


def test_diff_settings_names_the_arguments():
    new = json.loads(json.dumps(SETTINGS))
    new["params"]["lam"] = 2e-5
    new["grid"].update(n_theta=24, theta_max=2e-3)
    new.update(steps_per_period=8, interp="linear")
    assert diff_settings(SETTINGS, new) == ["grid", "theta_range", "interp", "lam", "dt"]
    assert diff_settings(SETTINGS, SETTINGS) == []


def test_checkpoint_round_trip_and_refusal(tmp_path):
    path = tmp_path / "checkpoint.npz"
    save_checkpoint(path, dict(pdf=np.arange(6.0).reshape(2, 3), step=np.array(8)), SETTINGS, dict(chunk=1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"]      # no temporary file left
    arrays, config = load_checkpoint(path, dict(SETTINGS))
    assert np.array_equal(arrays["pdf"], np.arange(6.0).reshape(2, 3)) and int(arrays["step"]) == 8
    assert config == dict(chunk=1) and "fingerprint" not in arrays
    with pytest.raises(ParamError) as e:
        load_checkpoint(path, dict(SETTINGS, interp="linear", steps_per_period=8))
    msg = str(e.value)
    assert msg.startswith("resume: ") and "interp 'bspline' in the checkpoint, 'linear' now" in msg
    assert "dt 0.25 in the checkpoint, 0.125 now" in msg and "without resume" in msg and "`" not in msg
    cli = as_flags(e.value)
    assert cli.startswith("--resume: ") and "--interp 'bspline' in the checkpoint" in cli and "--dt 0.25" in cli


def test_a_checkpoint_of_another_version_is_not_continued(tmp_path, monkeypatch):
    import taichi_gear.runs as runs
    path = tmp_path / "checkpoint.npz"
    save_checkpoint(path, dict(step=np.array(8)), SETTINGS, {})
    monkeypatch.setattr(runs, "version", lambda: "99.0")     # io.version as runs uses it
    with pytest.raises(ParamError, match="package_version '.*' in the checkpoint, '99.0' now"):
        load_checkpoint(path, dict(SETTINGS))


def test_earlier_monte_carlo_layout_still_loads(tmp_path):
    """Monte Carlo checkpoints kept their settings inside the 'config' entry."""
    path = tmp_path / "checkpoint.npz"
    from taichi_gear.io import version
    config = dict(fingerprint=dict(SETTINGS, package_version=version()), hist_from=5, hist_stride=1, step=4, chunk=0,
                  n_total=8)
    np.savez_compressed(path, config=np.array(json.dumps(config)), step=np.array(4))
    arrays, cfg = load_checkpoint(path, SETTINGS)
    assert int(arrays["step"]) == 4 and cfg == dict(hist_from=5, hist_stride=1, step=4, chunk=0, n_total=8)
    with pytest.raises(ParamError, match="lam 1e-05 in the checkpoint, 3e-05 now"):
        load_checkpoint(path, dict(SETTINGS, params=dict(beta=6e-4, lam=3e-5)))


def test_checkpoint_options_are_checked_when_made():
    assert CheckpointOptions(every=2.0, resume=np.bool_(True)) == CheckpointOptions(every=2, resume=True)
    for kw, text in ((dict(every=0), "^checkpoint_every = 0; allowed: integer >= 1 periods"),
                     (dict(every=1.5), "^checkpoint_every = 1.5"), (dict(resume="yes"), "^resume = 'yes'")):
        with pytest.raises(ParamError, match=text):
            CheckpointOptions(**kw)
    CheckpointOptions().check_out_dir(None)
    with pytest.raises(ParamError, match=r"need an output directory \(out_dir\)") as e:
        CheckpointOptions(resume=True).check_out_dir(None)
    assert as_flags(e.value) == "--checkpoint-every and --resume need an output directory (--out)"


def test_whole_number():
    assert whole_number("periods", 3.0, 1) == 3 and whole_number("seed", np.int64(7), 0, 9, strict=True) == 7
    for v in (0, True, float("nan"), "3", 2.5):
        with pytest.raises(ParamError, match="^periods = "):
            whole_number("periods", v, 1)
    with pytest.raises(ParamError, match=r"^paths = 2\.0; allowed: integer 1\.\.5"):
        whole_number("paths", 2.0, 1, 5, strict=True)


def test_param_error_marks_argument_names():
    e = ParamError("`dt` = 0.3 does not divide the period; allowed: 0 < dt <= 1; see `flow` and `lam`")
    assert str(e) == "dt = 0.3 does not divide the period; allowed: 0 < dt <= 1; see flow and lam"
    assert e.names == ("dt", "flow", "lam")
    assert as_flags(e) == "--dt 0.3 does not divide the period; allowed: 0 < dt <= 1; see --flow and lam"
    again = pickle.loads(pickle.dumps(e))                   # a worker process's error keeps its names
    assert str(again) == str(e) and again.names == e.names
    assert str(ParamError("plain words")) == "plain words" and ParamError("plain words").names == ()


def test_every_flag_is_an_option_of_the_command_line():
    """FLAGS translates argument names to flags that exist (on some command), so a translated message names a real
    option."""
    from taichi_gear import cli
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    known = {o for name in sub for a in sub[name]._actions for o in a.option_strings}
    for name, flag in FLAGS.items():
        assert all(f in known for f in flag.split("/")), (name, flag)
