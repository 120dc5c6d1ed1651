"""scripts/golden_bits.py: the hashes it prints change with any bit, dtype, shape or name of an array, and not with
the metadata that differs from run to run (times, versions, paths). The computation itself is not run here: its
hashes hold on one machine and build (compare two of its outputs there, ``--check``), not across machines."""
import numpy as np

from problems import load_script


def test_hashes_see_every_bit_and_ignore_timings():
    gb = load_script("golden_bits")
    a = np.linspace(0.0, 1.0, 7)
    h = gb.hash_arrays({"a": a, "b": np.arange(3)})
    assert h == gb.hash_arrays({"b": np.arange(3), "a": a.copy()})           # order of the names does not count
    b = a.copy()
    b[3] = np.nextafter(b[3], 2.0)                                          # one ulp
    for other in ({"a": b, "b": np.arange(3)}, {"a": a.astype(np.float32), "b": np.arange(3)},
                  {"a": a.reshape(7, 1), "b": np.arange(3)}, {"c": a, "b": np.arange(3)}):
        assert gb.hash_arrays(other) != h
    m1 = dict(status="ok", message="10 paths in 2.1 s", timings=dict(kernel_s=0.3), package_version="1", dt=0.05)
    m2 = dict(status="ok", message="10 paths in 0.4 s", timings=dict(kernel_s=0.9), package_version="2", dt=0.05)
    assert gb.hash_json(m1) == gb.hash_json(m2)
    assert gb.hash_json(m1) != gb.hash_json(dict(m1, dt=0.1))
