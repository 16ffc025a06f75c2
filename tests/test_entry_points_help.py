"""Every runnable module (``if __name__ == "__main__"`` under graspgf_drake/, systems/, bench/) answers
``--help`` with a usage text and exit code 0, without running its job."""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def entry_points() -> list[str]:
    mods = []
    for pkg in ("graspgf_drake", "systems", "bench"):
        for f in sorted((REPO / pkg).rglob("*.py")):
            if 'if __name__ == "__main__"' in f.read_text():
                rel = f.relative_to(REPO).with_suffix("")
                parts = rel.parts[:-1] if rel.name == "__main__" else rel.parts
                mods.append(".".join(parts))
    return mods


def _help(mod: str) -> tuple[str, int, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.run([sys.executable, "-m", mod, "--help"], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=300)
    return mod, p.returncode, p.stdout + p.stderr


def test_every_entry_point_has_help():
    mods = entry_points()
    assert {"systems.simulate", "graspgf_drake.evaluate", "graspgf_drake.residual.train",
            "graspgf_drake.objects"} <= set(mods)
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_help, mods))
    bad = [f"{m}: exit {rc}, {out.strip()[:200]!r}" for m, rc, out in results
           if rc != 0 or "usage:" not in out]
    assert not bad, "entry points without a working --help:\n" + "\n".join(bad)
