"""The notebooks run top to bottom in a Jupyter kernel (nbclient) on small settings
(``GRASPGF_NOTEBOOK_SMALL=1``, the session's object cache and quick grasp set)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"

nbformat = pytest.importorskip("nbformat", reason="the test extra installs nbformat, nbclient and ipykernel")
nbclient = pytest.importorskip("nbclient")


def _run(name: str, env: dict, timeout: int = 600):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits the environment
    try:
        nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def _text(nb) -> str:
    out = []
    for c in nb.cells:
        for o in c.get("outputs", []):
            out.append(o.get("text", "") or "".join(o.get("data", {}).get("text/plain", "")))
    return "\n".join(out)


@pytest.fixture()
def small_env(object_cache):
    return {"GRASPGF_NOTEBOOK_SMALL": "1", "GRASPGF_NOTEBOOK_CACHE": str(object_cache)}


def test_diagram_notebook(small_env):
    nb = _run("inspect_diagram.ipynb", small_env)
    text = _text(nb)
    assert "in  action" not in text  # the policy closes the loop inside the Diagram
    assert "out finger_state 44" in text and "out wrist_history 35" in text
    assert "floating_wrist ->" in text and "ur10e ->" in text
    assert "policy.action -> finger_target_integrator.action" in text
    images = [o for c in nb.cells for o in c.get("outputs", []) if "data" in o
              and ({"image/png", "image/svg+xml"} & set(o["data"]))]
    assert len(images) >= 2  # one drawing per variant


def test_episode_notebook(small_env, quick_grasps, tmp_path):
    from graspgf_drake.grasps.dataset import load

    grasps = tmp_path / "grasps.npz"
    shutil.copy(quick_grasps, grasps)
    obj = str(load(grasps).object_names[0])
    nb = _run("episode_replay.ipynb", {**small_env, "GRASPGF_NOTEBOOK_GRASPS": str(grasps),
                                       "GRASPGF_NOTEBOOK_OBJECT": obj})
    text = _text(nb)
    assert "primitive_timed: success" in text and "live Meshcat: http://localhost" in text
    html = REPO / "out" / "notebook" / "episode_primitive_timed.html"
    assert html.stat().st_size > 10_000
    # the full policy runs too: the committed residual on the primitive it was trained on
    assert "residual: success" in text
    assert (REPO / "out" / "notebook" / "episode_residual.html").stat().st_size > 10_000


def test_results_notebook(small_env, quick_grasps, tmp_path):
    nb = _run("evaluation_results.ipynb", {**small_env, "GRASPGF_NOTEBOOK_EVAL_OUT": str(tmp_path / "eval"),
                                           "GRASPGF_NOTEBOOK_EVAL_ARGS": f"--splits quick --grasps quick={quick_grasps}"})
    text = _text(nb)
    assert "2 episodes" in text and "scripted" in text and "success" in text
