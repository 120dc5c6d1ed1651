"""scripts/standin_check.py: a point's stand-in alone, on the plan or on a split given by hand."""
from problems import load_script


def test_a_given_split_is_the_run_made(ti_cpu, capsys):
    """δ = 3e-3: the gear never separates, P(Θ > β) = 1 with status ok (the infinite mean time between separations
    is the answer there, not an overflow); the split given by hand is the one printed and run."""
    load_script("standin_check").main(["3e-3", "1e-4", "--paths", "64", "--window", "0.5"])
    out = capsys.readouterr().out
    assert "64 paths, relaxed 3334, window 167 periods" in out
    assert "ok: P(Theta > beta) 1.0000" in out
