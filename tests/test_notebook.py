"""examples/quickstart.ipynb runs end to end (slow tier): every cell, in a fresh kernel,
within a time limit, writing only into a temporary folder; stored without outputs."""

import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK = os.path.join(ROOT, "examples", "quickstart.ipynb")
CELL_SECONDS = 600  # a cell past this fails the test (training is about 20 s of it)


def test_notebook_is_stored_without_outputs():
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    # each code cell follows a markdown cell saying what it shows
    for prev, cell in zip(nb.cells, nb.cells[1:], strict=False):
        if cell.cell_type == "code":
            assert prev.cell_type == "markdown" and prev.source.strip()


@pytest.mark.slow  # about 3 minutes on 2 cores: training, eval, two suite envs compiled
def test_quickstart_notebook_runs(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    runs = tmp_path / "runs"
    monkeypatch.setenv("SAGS_BRAX_NOTEBOOK_DIR", str(runs))
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    before = sorted(os.listdir(os.path.join(ROOT, "examples")))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=CELL_SECONDS, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first cell that fails
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    html = [o for o in outputs if "text/html" in o.get("data", {})]
    assert len(html) == 3 and all("<video" in o["data"]["text/html"] for o in html)
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the latent field
    assert os.path.isfile(runs / "a8" / "config.json")
    assert os.path.isfile(runs / "latent_field.png")
    assert sorted(os.listdir(os.path.join(ROOT, "examples"))) == before  # nothing beside it
