"""Nothing of the user's is lost: a foreign --out is refused, one run per directory, writes through unique temporary
files (commands/outdir.py, io.atomic_write_text)."""
import json
import os
import socket
import subprocess
import sys

import pytest

from taichi_gear.cli import main
from taichi_gear.commands.outdir import LOCK, MARKER, claim
from taichi_gear.params import ParamError

TINY = ["--grid", "16x12", "--dt", "0.25", "--quiet", "--set", "lam=1e-4", "--periods", "1", "--accept-unreliable"]


def _lines(err):
    return [s for s in err.splitlines() if s.strip()]


def test_a_directory_of_the_users_is_refused_unless_forced(tmp_path, capsys, ti_cpu):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    assert main(["pi", "--out", str(d)] + TINY) == 2
    err = _lines(capsys.readouterr().err)
    assert len(err) == 1 and "--out" in err[0] and "--force" in err[0]
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]           # nothing written, nothing removed
    assert main(["pi", "--out", str(d), "--force"] + TINY) == 0
    assert (d / "thesis.tex").read_text() == "precious" and (d / "result.npz").exists() and (d / MARKER).exists()
    assert not (d / LOCK).exists()
    assert main(["pi", "--out", str(d)] + TINY) == 0                      # now ours (the marker)


def test_a_second_run_into_the_same_directory_is_refused_and_a_stale_lock_replaced(tmp_path, capsys):
    d = tmp_path / "run"
    with claim(d, command="first"):
        (d / "meta.json").write_text("{}")
        with pytest.raises(ParamError, match=r"another run \(pid \d+ on .*first\) is writing there"):
            with claim(d, command="second"):
                pass
        assert json.loads((d / LOCK).read_text())["command"] == "first"
    assert not (d / LOCK).exists()
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (d / LOCK).write_text(json.dumps(dict(pid=int(gone.stdout), host=socket.gethostname(), command="old")))
    with claim(d, command="new"):
        assert json.loads((d / LOCK).read_text())["pid"] == os.getpid()
    assert "stale lock" in capsys.readouterr().err


def test_a_refused_command_leaves_no_directory_behind(tmp_path, capsys):
    d = tmp_path / "new" / "deep"
    assert main(["pi", "--out", str(d), "--dt", "0.3"]) == 2
    assert not (tmp_path / "new").exists()
    capsys.readouterr()


def test_atomic_writes_use_unique_temporary_names(tmp_path):
    from taichi_gear.io import atomic_save_npz, atomic_write_text, temp_path
    a, b = temp_path(tmp_path / "meta.json"), temp_path(tmp_path / "meta.json")
    assert a != b and a.parent == tmp_path and str(os.getpid()) in a.name
    atomic_write_text(tmp_path / "meta.json", "{}")
    atomic_save_npz(tmp_path / "r.npz", x=[1, 2])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["meta.json", "r.npz"]     # no temporary file left


def test_a_truncated_checkpoint_or_a_garbage_result_is_one_line(tmp_path, capsys, ti_cpu):
    """A checkpoint cut short by a crash and a result.npz that is no zip give one line and exit 2, not a
    traceback: --resume, plot, compare, animate."""
    out = tmp_path / "run"
    assert main(["pi", "--out", str(out), "--checkpoint-every", "1", "--keep-checkpoint"] + TINY) == 0
    ck = out / "checkpoint.npz"
    ck.write_bytes(ck.read_bytes()[:200])
    capsys.readouterr()
    assert main(["pi", "--out", str(out), "--resume"] + TINY) == 2
    err = _lines(capsys.readouterr().err)
    assert len(err) == 1 and "checkpoint.npz" in err[0] and "not a readable checkpoint" in err[0]
    (out / "result.npz").write_bytes(b"not a zip at all")
    for argv in (["plot", str(out)], ["compare", str(out), str(out)], ["animate", str(out)]):
        assert main(argv) == 2, argv
        err = _lines(capsys.readouterr().err)
        assert len(err) == 1 and "result.npz" in err[0] and "not a readable taichi-gear result" in err[0], argv
