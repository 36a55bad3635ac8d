"""docs/examples/analysis.ipynb runs: executed by nbclient in a real kernel (a child process),
every cell without an error, its outputs holding the metrics table of both runs; it writes
nothing beside itself or into its working directory (its runs go to a temporary directory it
removes); and the committed notebook carries no outputs."""

import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "docs" / "examples" / "analysis.ipynb"


def _docs() -> list[tuple[str, int]]:
    """docs/ as it stands (each file and its size): where a notebook run from Jupyter sits."""
    return sorted((str(p.relative_to(ROOT)), p.stat().st_size)
                  for p in (ROOT / "docs").rglob("*") if p.is_file())


def test_the_committed_notebook_has_no_outputs():
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def test_the_notebook_runs(tmp_path):
    import nbformat
    from nbclient import NotebookClient

    before = _docs()
    temp = set(Path(tempfile.gettempdir()).glob("rigd-analysis-*"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # the kernel's working directory is the test's (Jupyter's would be docs/examples/): a file
    # written relative to it would land there
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    html = [o.data["text/html"] for o in outs if "text/html" in o.get("data", {})]
    table = next(h for h in html if "ss_eRMS" in h)
    assert all(w in table for w in ("ablsmc", "pi", "tank 1", "tank 2", "‖u‖2"))
    text = "".join(o.get("text", "") for o in outs)
    assert "metrics over rig time 179-250 s" in text and "lost: nothing" in text
    assert any("image/png" in o.get("data", {}) for o in outs)  # the figure
    assert list(tmp_path.iterdir()) == [] and _docs() == before  # nothing written
    assert set(Path(tempfile.gettempdir()).glob("rigd-analysis-*")) == temp  # its runs removed
