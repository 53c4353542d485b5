"""examples/quickstart.ipynb runs headless from top to bottom (nbclient), so it cannot rot."""
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[2] / "examples" / "quickstart.ipynb"


def test_the_quickstart_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert (tmp_path / "runs" / "nb_msd.png").is_file()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    # The last cell shows the rendered frame inline.
    last = nb.cells[-1]["outputs"]
    assert any("image/png" in o.get("data", {}) for o in last), last
    # The table cell compares the two runs; the solid one is the slower.
    html = "".join(str(o.get("data", {})) for o in nb.cells[-2]["outputs"])
    assert "K_adh~ 0.25" in html
