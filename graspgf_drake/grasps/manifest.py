"""The manifest of a folder of grasp data sets: counts per split and category, synthesis yield, provenance.

    python -m graspgf_drake.grasps.manifest datasets/grasps [--notes "how they were made"]

Reads every ``<split>.npz`` with its ``.progress.json`` and writes ``MANIFEST.md`` (for people) and
``manifest.json`` (for code) beside them, atomically: grasps and objects per split and category,
lift-test pass rate, kept grasps per object, objects without a verified grasp, wall time, the git
commit of the code that wrote the manifest.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from graspgf_drake.atomic_file import atomic_write_text
from graspgf_drake.grasps import dataset as dsio


def _category(name: str) -> str:
    """The object's category from its name (procedural "<cat>_NNN", YCB "ycb_NNN_..." -> "ycb")."""
    if name.startswith("ycb_"):
        return "ycb"
    return name.rsplit("_", 1)[0]


def summarise_folder(folder: Path) -> dict:
    splits = {}
    for path in sorted(Path(folder).glob("*.npz")):
        ds = dsio.load(path)
        progress_path = path.with_name(path.name + ".progress.json")
        progress = json.loads(progress_path.read_text())["objects"] if progress_path.exists() else {}
        per_cat = defaultdict(lambda: {"objects": 0, "objects_with_grasps": 0, "grasps": 0, "tested": 0, "verified": 0,
                                       "candidates": 0})
        for name, entry in progress.items():
            c = per_cat[_category(name)]
            c["objects"] += 1
            c["objects_with_grasps"] += int(entry.get("n_kept", 0) > 0)
            c["grasps"] += int(entry.get("n_kept", 0))
            c["tested"] += int(entry.get("n_tested", 0))
            c["verified"] += int(entry.get("n_verified", 0))
            c["candidates"] += int(entry.get("n_candidates", 0))
        tested = sum(c["tested"] for c in per_cat.values())
        verified = sum(c["verified"] for c in per_cat.values())
        splits[path.stem] = {
            "file": path.name, "grasps": len(ds), "objects_with_grasps": len(ds.object_names),
            "objects_processed": len(progress), "lift_tests": tested, "lift_tests_passed": verified,
            "pass_rate": verified / tested if tested else None,
            "wall_s": round(sum(float(e.get("t_total", 0.0)) for e in progress.values()), 1),
            "optimise_s": round(sum(float(e.get("t_optimise", 0.0)) for e in progress.values()), 1),
            "candidates": sum(c["candidates"] for c in per_cat.values()),
            "no_verified_grasp": sorted(n for n, e in progress.items() if e.get("n_kept", 0) == 0),
            "errors": {n: e["error"] for n, e in progress.items() if e.get("error")},
            "categories": dict(sorted(per_cat.items())),
        }
    return splits


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[2]).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def markdown(splits: dict, notes: str, commit: str) -> str:
    lines = ["# Grasp data sets", "", f"Written by `python -m graspgf_drake.grasps.manifest` at commit `{commit}`.", ""]
    if notes:
        lines += [notes, ""]
    lines += ["Worker time: each object's wall time in its worker, summed (CPU time where the worker had a core "
              "to itself; more where other jobs shared the cores).", "",
              "| split | grasps | objects with grasps / processed | lift tests passed | pass rate | worker time "
              "(optimising) | candidates per worker-min | kept grasps per worker-min |",
              "|---|---|---|---|---|---|---|---|"]
    rows = list(splits.items())
    if len(rows) > 1:  # and all splits together
        rows.append(("**all**", {k: sum(s[k] for _, s in rows) for k in (
            "grasps", "objects_with_grasps", "objects_processed", "lift_tests_passed", "lift_tests", "wall_s",
            "optimise_s", "candidates")}))
    for name, s in rows:
        rate = f"{s['lift_tests_passed'] / s['lift_tests']:.0%}" if s["lift_tests"] else "-"
        minutes = s["wall_s"] / 60
        per_min = (lambda n: f"{n / minutes:.1f}" if minutes > 0 else "-")
        lines.append(f"| {name} | {s['grasps']} | {s['objects_with_grasps']} / {s['objects_processed']} | "
                     f"{s['lift_tests_passed']} / {s['lift_tests']} | {rate} | {minutes:.0f} min "
                     f"({s.get('optimise_s', 0) / 60:.0f}) | {per_min(s.get('candidates', 0))} | {per_min(s['grasps'])} |")
    for name, s in splits.items():
        lines += ["", f"## {name}: per category", "", "| category | objects | with grasps | grasps | grasps per object | pass rate |",
                  "|---|---|---|---|---|---|"]
        for cat, c in s["categories"].items():
            rate = f"{c['verified'] / c['tested']:.0%}" if c["tested"] else "-"
            lines.append(f"| {cat} | {c['objects']} | {c['objects_with_grasps']} | {c['grasps']} | "
                         f"{c['grasps'] / max(c['objects'], 1):.1f} | {rate} |")
        if s["no_verified_grasp"]:
            lines += ["", f"No verified grasp ({len(s['no_verified_grasp'])}): " + ", ".join(s["no_verified_grasp"])]
        if s["errors"]:
            lines += ["", "Errors: " + "; ".join(f"{n}: {e}" for n, e in s["errors"].items())]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--notes", default="", help="a paragraph on how the sets were made")
    args = ap.parse_args(argv)
    if not args.folder.is_dir():
        print(f"manifest: error: {args.folder}: not a folder", file=sys.stderr)
        return 1
    try:
        splits = summarise_folder(args.folder)
    except dsio.DatasetError as e:
        print(f"manifest: error: {e}", file=sys.stderr)
        return 1
    commit = _commit()
    atomic_write_text(args.folder / "manifest.json", json.dumps({"commit": commit, "notes": args.notes,
                                                                 "splits": splits}, indent=1))
    atomic_write_text(args.folder / "MANIFEST.md", markdown(splits, args.notes, commit))
    print(f"wrote {args.folder / 'MANIFEST.md'}: " + ", ".join(f"{k} {v['grasps']} grasps" for k, v in splits.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
