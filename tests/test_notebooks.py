"""The case-study notebooks execute (quick configuration, headless matplotlib) and read as
tutorials: a title, prose between the cells, and saved outputs small enough to keep."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_is_one_notebook_per_case_study():
    names = {p.stem for p in NOTEBOOKS}
    assert {"two_region", "four_region", "ten_region", "temperature"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("torch")
    monkeypatch.setenv("SWARMOCP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("SWARMOCP_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert list(tmp_path.rglob("*.png")), "the notebook should write its figures"
    streams = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                      for o in c.get("outputs", []) if o.get("output_type") == "stream")
    assert "IProgress" not in streams and "TqdmWarning" not in streams


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebook_is_a_tutorial_with_saved_outputs(path):
    nbformat = pytest.importorskip("nbformat")
    assert path.stat().st_size < 450_000, "keep the saved outputs small (PNG at modest dpi)"
    nb = nbformat.read(path, as_version=4)
    md = [c.source for c in nb.cells if c.cell_type == "markdown"]
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert md and md[0].startswith("# "), "a title first"
    assert "Conclusion" in md[-1], "a conclusion last"
    assert sum(len(m.split()) for m in md) > 300, "prose that explains the computation"
    assert all(c.get("outputs") for c in code), "every code cell has its saved output"
    images = [o for c in code for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3
    assert not [o for c in code for o in c.outputs if o.get("output_type") == "error"]
