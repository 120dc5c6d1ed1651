"""A stationary run removes only the solver states it wrote (density.checked.remove_states)."""
from taichi_gear.params import GearParams


def test_a_users_file_in_the_state_folder_survives(ti_cpu, tmp_path):
    from taichi_gear.density.checked import CHECKPOINT_DIR, run_stationary_checked
    p = GearParams(eps=0.0, delta=3e-2, lam=1e-3)
    mine = tmp_path / CHECKPOINT_DIR / "notes.txt"
    mine.parent.mkdir()
    mine.write_text("the user's")
    run_stationary_checked(p, max_nodes=3000, out_dir=tmp_path)
    assert mine.read_text() == "the user's"
    assert sorted(f.name for f in mine.parent.iterdir()) == ["notes.txt"]       # our states are gone
    clean = tmp_path / "clean"
    run_stationary_checked(p, max_nodes=3000, out_dir=clean)
    assert (clean / "result.npz").exists() and not (clean / CHECKPOINT_DIR).exists()
