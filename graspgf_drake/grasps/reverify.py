"""Re-verify a grasp data set's grasps under today's task and drop the ones that no longer pass.

    python -m graspgf_drake.grasps.reverify datasets/grasps/train.npz --objects 70 --workers 2

Why: a data set grown over weeks mixes grasps verified under different task settings (issue 11
changed the tick, the finger gains, the torque limits and the lift). The primitive learns
p(J | o, b) from these examples, so every example should pass the lift test of the task it is
used in. Each grasp is lift-tested again with the verifier that synthesis uses (two trials, the
second displaced), under the default Scenario (the paper's task) or ``--scenario``; the failing
grasps are removed from the file (atomically, under the same lock synthesis takes) and the
progress file records, per object, how many were tested and passed and under which scenario.
Resumable: objects already re-verified under the same scenario are skipped.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from graspgf_drake.atomic_file import sha256
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.grasps.synthesize import DEFAULT_CACHE, object_seed


def subset(ds: dsio.GraspDataset, keep: np.ndarray) -> dsio.GraspDataset:
    """The data set with only the grasps where ``keep`` is true; objects left without grasps go."""
    keep = np.asarray(keep, dtype=bool)
    used = np.unique(ds.object_index[keep])
    remap = np.full(len(ds.object_names), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return dsio.GraspDataset(ds.joints[keep], ds.wrist_pos[keep], ds.wrist_quat[keep], remap[ds.object_index[keep]],
                             ds.object_names[used], ds.object_pose[used], ds.clouds[used])


def scenario_tag(path: Path | None) -> str:
    """What the progress file records as the verification task: the YAML's name and content hash."""
    if path is None:
        return "default Scenario (the paper's task)"
    return f"{Path(path).name} sha256:{sha256(path)[:12]}"


def verify_object(args) -> dict:
    """Lift-test every grasp of one object (runs in a worker). Returns per-grasp pass flags."""
    name, rows, scenario_path, cache_dir, seed = args
    import torch

    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import Scenario, load_scenario
    from systems.grasp_verifier import GraspVerifier

    torch.set_num_threads(1)
    try:
        obj = ObjectLibrary(cache_dir=cache_dir).get(name)
        scenario = load_scenario(scenario_path) if scenario_path else Scenario()
        verifier = GraspVerifier(obj, scenario)
        rng = np.random.default_rng(object_seed(name, seed))
        passed = [bool(verifier.verify(j, p, q, rng=rng)[0]) for j, p, q in rows]
        return {"name": name, "passed": passed}
    except Exception as e:  # noqa: BLE001 - one bad object must not end the run; it is reported
        return {"name": name, "passed": None, "error": f"{type(e).__name__}: {e}"}


def run(path: Path, names: list[str] | None, scenario_path: Path | None, cache_dir: Path, workers: int = 1,
        seed: int = 0, quiet: bool = False) -> dict:
    """Re-verify ``names`` (default: every object) of the data set at ``path`` in place. Returns a summary."""
    from tqdm import tqdm

    from graspgf_drake.atomic_file import atomic_write_text, exclusive_lock

    path = Path(path)
    progress_path = path.with_name(path.name + ".progress.json")
    tag = scenario_tag(scenario_path)
    with exclusive_lock(path):
        ds = dsio.load(path)
        progress = json.loads(progress_path.read_text()) if progress_path.exists() else {"objects": {}}
        objs = progress.setdefault("objects", {})
        all_names = [str(n) for n in ds.object_names]
        if names is None:
            names = all_names
        unknown = [n for n in names if n not in all_names]
        if unknown:
            raise ValueError(f"{path}: no grasps of {', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''}")
        todo = [n for n in names if objs.get(n, {}).get("reverified", {}).get("scenario") != tag]
        jobs = []
        for n in todo:
            idx = ds.grasps_of(n)
            jobs.append((n, [(ds.joints[i], ds.wrist_pos[i], ds.wrist_quat[i]) for i in idx],
                         str(scenario_path) if scenario_path else None, str(cache_dir), seed))
        bar = tqdm(total=len(names), initial=len(names) - len(todo), desc=f"re-verify {path.name}", unit="obj",
                   disable=quiet, file=sys.stderr)
        tested = passed = 0
        errors = {}
        if workers <= 1:
            results = map(verify_object, jobs)
            pool = None
        else:
            import multiprocessing as mp
            pool = mp.get_context("spawn").Pool(workers)
            results = pool.imap_unordered(verify_object, jobs)
        try:
            for r in results:
                bar.update(1)
                n = r["name"]
                if r["passed"] is None:
                    errors[n] = r["error"]
                    bar.write(f"{n}: not re-verified ({r['error']})")
                    continue
                keep = np.ones(len(ds), dtype=bool)
                idx = ds.grasps_of(n)
                keep[idx] = r["passed"]
                ds = subset(ds, keep)
                tested += len(idx)
                passed += int(sum(r["passed"]))
                entry = objs.setdefault(n, {})
                entry["n_kept"] = int(sum(r["passed"]))
                entry["reverified"] = {"scenario": tag, "tested": len(idx), "passed": int(sum(r["passed"]))}
                objs[n] = entry
                # Data first, then progress: a kill between the two re-verifies this object on a rerun
                # (its surviving grasps pass again), it never loses grasps that passed.
                dsio.save(ds, path)
                atomic_write_text(progress_path, json.dumps(progress, indent=1))
                bar.set_postfix(kept=f"{passed}/{tested}")
        finally:
            if pool is not None:
                pool.terminate()
            bar.close()
    return {"objects": len(todo), "tested": tested, "passed": passed, "errors": errors, "grasps_now": len(ds),
            "scenario": tag}


def main(argv=None) -> int:
    prog = "python -m graspgf_drake.grasps.reverify"
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0] + ".",
                                 epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.error = lambda message: ap.exit(2, f"{prog}: error: {message} (see --help)\n")
    ap.add_argument("data", type=Path, help="grasp data set (.npz), rewritten in place")
    ap.add_argument("--objects", type=int, default=None, help="only the file's first N objects (default: all)")
    ap.add_argument("--names", nargs="+", default=None, help="only these objects")
    ap.add_argument("--scenario", type=Path, default=None, help="task scenario YAML (default: the paper's task)")
    ap.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--debug", action="store_true")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: must be >= 1")
    if args.objects is not None and args.objects < 1:
        ap.error(f"--objects {args.objects}: must be >= 1")
    if args.scenario is not None and not args.scenario.is_file():
        ap.error(f"--scenario {args.scenario}: no such file")
    from graspgf_drake.atomic_file import LockedError
    try:
        ds = dsio.load(args.data)
        names = args.names
        if names is None and args.objects is not None:
            names = [str(n) for n in ds.object_names[:args.objects]]
        s = run(args.data, names, args.scenario, args.cache_dir, args.workers, args.seed)
    except (dsio.DatasetError, LockedError, ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    print(f"re-verified {s['objects']} object(s) under {s['scenario']}: {s['passed']} of {s['tested']} grasps pass "
          f"({s['passed'] / max(s['tested'], 1):.0%}); {s['grasps_now']} grasps in {args.data} now"
          + (f"; {len(s['errors'])} object(s) not re-verified: {', '.join(s['errors'])}" if s["errors"] else ""))
    return 1 if s["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
