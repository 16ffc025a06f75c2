"""The notebook's code cells run (executed as plain Python, without a Jupyter kernel)."""

import json
from pathlib import Path

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "inspect_diagram.ipynb"


def test_notebook_cells_run(capsys, monkeypatch):
    monkeypatch.chdir(NOTEBOOK.parents[1])
    cells = [c for c in json.loads(NOTEBOOK.read_text())["cells"] if c["cell_type"] == "code"]
    scope: dict = {}
    for cell in cells[:3]:  # building and inspecting; the episode cell needs the demo grasp file
        exec(compile("".join(cell["source"]), str(NOTEBOOK), "exec"), scope)
    out = capsys.readouterr().out
    assert "in  action" not in out  # the policy closes the loop inside the Diagram
    assert "out finger_state 44" in out and "out wrist_history 35" in out
