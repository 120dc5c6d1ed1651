"""The docs' notebook (docs/notebooks/tour.ipynb) is stored clean and runs: executed with nbclient in a scratch
folder on the CPU, every cell without an error, the stationary solve and the Monte Carlo check each printing a
status line that is ok or warning, the map printing one line per point, and each of its three figures drawn.
About 30-40 s wall on 2 cores at load 7-9
(under the ~60 s above which it would go behind the slow marker)."""
import os
import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "notebooks" / "tour.ipynb"
CELL_TIMEOUT_S = 300          # per cell; the whole notebook takes 30-40 s
STATUS_LINE = re.compile(r"^(ok|warning|unreliable|failed): ", re.M)


def test_notebook_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "the notebook has no code cells"
    assert all(not c.outputs and c.execution_count is None for c in code), \
        "store the notebook clean (jupyter nbconvert --clear-output --inplace docs/notebooks/tour.ipynb)"


def test_notebook_runs(tmp_path, monkeypatch):
    # the kernel imports this checkout's package and runs on the CPU whatever the environment says
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("TAICHI_GEAR_ARCH", "cpu")
    monkeypatch.delenv("MPLBACKEND", raising=False)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()   # raises on a cell's error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.text for o in outputs if o.output_type == "stream" and o.name == "stdout")
    statuses = STATUS_LINE.findall(text)
    assert len(statuses) == 2 and set(statuses) <= {"ok", "warning"}, text      # the stationary solve, the MC check
    assert re.search(r"period-mean P\(Θ > β\) = \d\.\d{4} ± \d\.\d{4}", text), text
    assert "within their combined ±" in text, text                            # PI and Monte Carlo agree
    assert len(re.findall(r"^delta .*: P\(Θ > β\) = .*; (ok|warning)", text, re.M)) == 4, text   # the 2x2 map
    figures = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.get("data", {})]
    assert len(figures) == 3                                                  # the PDF, the marginals, the map
    assert (tmp_path / "outputs" / "notebook" / "sweep" / "sweep.nc").exists()  # it wrote into its working folder
