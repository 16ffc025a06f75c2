"""Builds a grasp example split: optimise candidates per object, verify them in Drake, keep the diverse.

    python -m graspgf_drake.grasps.synthesize --split train --objects 50 --out data/grasps/train.npz
    python -m graspgf_drake.grasps.synthesize --folder my_meshes --split-name held_out [--units mm]

With ``--folder DIR`` every mesh under DIR is built (units, stable resting pose and drop test as
:mod:`graspgf_drake.objects` does; a mesh that cannot be built stops the run before anything is
written), synthesised and verified into the split ``--split-name`` (default output
``datasets/grasps/<NAME>.npz``); objects that end with no verified grasp are named at the end and
listed in the progress file ("no_verified_grasp").

Per object: ``--candidates`` grasps are optimised in a batch (energy of
:mod:`graspgf_drake.grasps.energy`), the lowest-energy ones are lift-tested twice in the Drake plant
(:mod:`systems.grasp_verifier`), and of those that pass both up to ``--keep`` (5, as the paper)
most diverse ones are kept (greedy farthest-point selection in joint + wrist pose space).

Resumable: after each object the data set file is rewritten atomically together with a
``<out>.progress.json`` listing the objects already processed (with zero grasps too), so killing
the run at any moment loses at most the object in flight and never leaves a torn file; rerunning
the same command continues where it stopped. An object that raised (a mesh the optimiser cannot
use) is recorded with the error and skipped, and tried again by the next rerun.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgf_drake.atomic_file import atomic_write_text, exclusive_lock, stale_temporaries
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.trajectories.quaternion import angle_between

DEFAULT_CACHE = Path(".cache/objects")


@dataclass
class SynthesisSettings:
    candidates: int = 32
    iterations: int = 300
    verify_max: int = 15        # lift-test at most this many candidates per object
    keep: int = 5
    enough: int = 8             # stop lift-testing a batch once this many passed
    extra_rounds: int = 1       # more candidate batches while fewer than ``keep`` passed
    seed: int = 0
    plot_dir: str | None = None  # energy curves + contact sheet of the verified grasps, per object


def grasp_distance(a: dict, b: dict) -> float:
    """Diversity metric: normalised joints L2 + wrist position / 5 cm + wrist rotation angle / 0.5 rad."""
    from graspgf_drake import hand_description as hd
    dj = np.linalg.norm(hd.normalise_joints(a["joints"]) - hd.normalise_joints(b["joints"]))
    dp = np.linalg.norm(a["wrist_pos"] - b["wrist_pos"]) / 0.05
    dr = float(angle_between(a["wrist_quat"], b["wrist_quat"])) / 0.5
    return float(dj + dp + dr)


def most_diverse(grasps: list[dict], k: int) -> list[dict]:
    """Greedy farthest-point selection starting from the lowest-energy grasp."""
    if len(grasps) <= k:
        return list(grasps)
    chosen = [min(range(len(grasps)), key=lambda i: grasps[i]["energy"])]
    while len(chosen) < k:
        rest = [i for i in range(len(grasps)) if i not in chosen]
        best = max(rest, key=lambda i: min(grasp_distance(grasps[i], grasps[j]) for j in chosen))
        chosen.append(best)
    return [grasps[i] for i in chosen]


def object_seed(name: str, seed: int = 0) -> int:
    """A per-object seed that does not depend on the process (str hash() is salted per process)."""
    return seed * 1_000_003 + sum((i + 1) * ord(c) for i, c in enumerate(name))


def process_object(name: str, cache_dir: str, settings: SynthesisSettings, library: dict | None = None) -> dict:
    """Optimise, verify and select the grasps of one object (runs in a worker process).

    ``library``: ObjectLibrary arguments (``ObjectLibrary.config()``), e.g. with a mesh folder."""
    import torch

    from graspgf_drake.grasps.optimizer import synthesize_grasps
    from graspgf_drake.poses import object_rest_pose
    from systems.grasp_verifier import GraspVerifier
    from graspgf_drake.objects import ObjectLibrary
    import trimesh

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    lib = ObjectLibrary(**library) if library else ObjectLibrary(cache_dir=cache_dir)
    obj = lib.get(name)
    mesh = trimesh.load(obj.mesh_path, force="mesh", process=False)
    note = ""
    if not mesh.is_watertight:
        # The optimiser's signed-distance grid needs inside/outside; 20 YCB meshes are open. Their
        # convex hull guides the optimisation, and the lift test on the real collision geometry
        # (coacd pieces) still decides.
        mesh = mesh.convex_hull
        note = "optimised on the convex hull (mesh not watertight)"
    seed = object_seed(name, settings.seed)
    verifier = GraspVerifier(obj)
    rng = np.random.default_rng(seed)
    verified, tested, n_cand, t_opt = [], 0, 0, 0.0
    # Low-yield objects (fewer than ``keep`` verified after a batch) get up to ``extra_rounds``
    # more batches of candidates from other seeds: issue 13's "more candidates where yield is low".
    for r in range(1 + max(settings.extra_rounds, 0)):
        if len(verified) >= settings.keep:
            break
        t1 = time.perf_counter()
        cands = synthesize_grasps(mesh, table_z=-obj.rest_height, n_candidates=settings.candidates,
                                  n_iters=settings.iterations, seed=seed + 7919 * r)
        t_opt += time.perf_counter() - t1
        n_cand += settings.candidates
        order = np.argsort(cands.energies["total"])
        found = 0
        for i in order[:settings.verify_max]:
            if found >= settings.enough:
                break
            ok, _ = verifier.verify(cands.joints[i], cands.wrist_pos[i], cands.wrist_quat[i], rng=rng)
            tested += 1
            if ok:
                found += 1
                verified.append({"joints": cands.joints[i], "wrist_pos": cands.wrist_pos[i],
                                 "wrist_quat": cands.wrist_quat[i] / np.linalg.norm(cands.wrist_quat[i]),
                                 "energy": float(cands.energies["total"][i])})
    kept = most_diverse(verified, settings.keep)
    if settings.plot_dir:
        from graspgf_drake.grasps.plots import plot_contact_sheet, plot_energy_history
        plot_energy_history(cands, Path(settings.plot_dir) / f"{name}_energy.png")
        # The kept grasps of the last batch (earlier batches' candidates are not in ``cands``).
        hits = [np.flatnonzero((cands.joints == g["joints"]).all(axis=1)) for g in kept]
        ids = [int(h[0]) for h in hits if len(h)]
        plot_contact_sheet(cands, obj.cloud, Path(settings.plot_dir) / f"{name}_verified.png",
                           indices=ids or None, n_show=max(len(ids), 1))
    return {"name": name, "kept": kept, "n_candidates": n_cand, "n_tested": tested,
            "n_verified": len(verified), "t_optimise": t_opt, "t_total": time.perf_counter() - t0,
            "object_pose": object_rest_pose(obj), "cloud": obj.cloud, "note": note}


def process_object_safely(name: str, cache_dir: str, settings: SynthesisSettings,
                          library: dict | None = None) -> dict:
    """process_object, but an object that cannot be processed is recorded (with why), not fatal."""
    t0 = time.perf_counter()
    try:
        return process_object(name, cache_dir, settings, library)
    except Exception as e:  # noqa: BLE001 - one bad mesh must not end a multi-hour run
        return {"name": name, "kept": [], "n_candidates": 0, "n_tested": 0, "n_verified": 0, "t_optimise": 0.0,
                "t_total": time.perf_counter() - t0, "error": f"{type(e).__name__}: {e}"}


class SplitWriter:
    """The output data set + progress file; merges one object's result at a time, atomically.

    ``lock=True`` (what :func:`run` does) takes an exclusive lock on the output first, so two runs
    on the same file cannot both write (the second raises LockedError), and then removes the
    temporary files that killed runs left next to it. ``close()`` releases the lock.
    """

    def __init__(self, out: Path, lock: bool = False):
        self.out = Path(out)
        self.progress_path = self.out.with_name(self.out.name + ".progress.json")
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self._lock = None
        self.removed_temporaries: list[Path] = []
        if lock:
            self._lock = exclusive_lock(self.out)
            self._lock.__enter__()
            for tmp in stale_temporaries(self.out):
                tmp.unlink(missing_ok=True)
                self.removed_temporaries.append(tmp)
        try:
            self.ds = dsio.load(self.out) if self.out.exists() else dsio.GraspDataset.empty()
            self.progress = (json.loads(self.progress_path.read_text()) if self.progress_path.exists()
                             else {"objects": {}})
        except BaseException:
            self.close()
            raise
        # An object whose grasps reached the data file is done even if the progress write was lost.
        for name in self.ds.object_names:
            self.progress["objects"].setdefault(str(name), {"n_kept": int(len(self.ds.grasps_of(name)))})

    def close(self) -> None:
        if self._lock is not None:
            self._lock.__exit__(None, None, None)
            self._lock = None

    def done(self, name: str) -> bool:
        """Processed already; an object that failed with an error is tried again on a rerun, and so
        is one whose kept grasps are not in the data file (e.g. the .npz was deleted or replaced)."""
        entry = self.progress["objects"].get(name)
        if entry is None or entry.get("error"):
            return False
        return entry.get("n_kept", 0) == 0 or len(self.ds.grasps_of(name)) > 0

    def add(self, result: dict) -> None:
        kept = result["kept"]
        if kept:
            part = dsio.GraspDataset(
                joints=np.array([g["joints"] for g in kept]), wrist_pos=np.array([g["wrist_pos"] for g in kept]),
                wrist_quat=np.array([g["wrist_quat"] for g in kept]), object_index=np.zeros(len(kept), np.int64),
                object_names=np.array([result["name"]]), object_pose=result["object_pose"][None],
                clouds=result["cloud"][None])
            self.ds = self.ds.extend(part)
            dsio.save(self.ds, self.out)
        stats = {k: result[k] for k in ("n_candidates", "n_tested", "n_verified", "t_optimise", "t_total")}
        for k in ("note", "error"):
            if result.get(k):
                stats[k] = result[k]
        self.progress["objects"][result["name"]] = {"n_kept": len(kept), **stats}
        objs = self.progress["objects"]
        self.progress["no_verified_grasp"] = sorted(n for n, o in objs.items() if o["n_kept"] == 0)
        self.progress["failed_with_error"] = sorted(n for n, o in objs.items() if o.get("error"))
        atomic_write_text(self.progress_path, json.dumps(self.progress, indent=1))


def interleave_categories(names: list[str], category_of) -> list[str]:
    """Round-robin over categories (order within a category kept), so any prefix of a long run
    covers every category instead of the alphabetically first ones."""
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(category_of(n), []).append(n)
    out, k = [], 0
    while len(out) < len(names):
        for g in groups.values():
            if k < len(g):
                out.append(g[k])
        k += 1
    return out


def run(names: list[str], out: Path, cache_dir: Path, settings: SynthesisSettings, workers: int = 1,
        quiet: bool = False, library: dict | None = None, meta: dict | None = None) -> SplitWriter:
    """``library``: ObjectLibrary arguments for the workers (default: the standard library in
    ``cache_dir``); ``meta``: extra fields for the progress file (e.g. the split name)."""
    from tqdm import tqdm

    writer = SplitWriter(out, lock=True)  # LockedError if another run writes ``out``; released below
    writer.progress.update(meta or {})
    if writer.removed_temporaries and not quiet:
        print(f"removed {len(writer.removed_temporaries)} temporary file(s) of killed runs next to {out}",
              file=sys.stderr)
    todo = [n for n in names if not writer.done(n)]
    workers = max(1, min(workers, len(todo)))  # no pool of idle processes for a few (or no) objects
    bar = tqdm(total=len(names), initial=len(names) - len(todo), desc=f"grasps -> {out.name}", unit="obj",
               disable=quiet, file=sys.stderr)
    bar.set_postfix(verified=len(writer.ds))
    t0 = time.perf_counter()
    if workers <= 1:
        results = (process_object_safely(n, str(cache_dir), settings, library) for n in todo)
        pool = None
    else:
        import multiprocessing as mp
        pool = mp.get_context("spawn").Pool(workers)
        results = pool.imap_unordered(_worker, [(n, str(cache_dir), settings, library) for n in todo])
    try:
        for r in results:
            writer.add(r)
            bar.update(1)
            bar.set_postfix(verified=len(writer.ds), last=f"{r['name']}:{len(r['kept'])}/{r['n_tested']}")
            if r.get("error"):
                bar.write(f"{r['name']}: skipped ({r['error']})")
    finally:
        if pool is not None:
            pool.terminate()
        bar.close()
        writer.close()
    elapsed = time.perf_counter() - t0
    if not quiet:
        print(summary_text(writer, elapsed, workers, todo), file=sys.stderr)
    return writer


def _worker(args):
    return process_object_safely(*args)


def summary_text(writer: SplitWriter, elapsed: float, workers: int, this_run: list[str] | None = None) -> str:
    """The whole file's counts, and the throughput of this run's objects (``this_run``; all when None)."""
    everything = writer.progress["objects"]
    objs = everything.values()
    cand = sum(o.get("n_candidates", 0) for o in objs)
    tested = sum(o.get("n_tested", 0) for o in objs)
    verified = sum(o.get("n_verified", 0) for o in objs)
    per_obj = np.bincount([o["n_kept"] for o in objs], minlength=6) if objs else np.zeros(6, int)
    skipped = sum(1 for o in objs if o.get("error"))
    text = (f"{len(writer.ds)} grasps over {int(np.sum(per_obj[1:]))} objects ({len(everything)} processed, "
            f"{skipped} skipped with an error); candidates {cand}, lift-tested {tested}, verified {verified} "
            f"(pass rate {verified / max(tested, 1):.1%}); grasps per object histogram {per_obj.tolist()}")
    run_objs = [everything[n] for n in (this_run if this_run is not None else everything) if n in everything]
    if not run_objs:
        return text + "; nothing to do in this run"
    cpu_min = max(elapsed * workers / 60.0, 1e-9)
    run_cand = sum(o.get("n_candidates", 0) for o in run_objs)
    run_ver = sum(o.get("n_verified", 0) for o in run_objs)
    return (text + f"; this run: {len(run_objs)} objects in {elapsed:.0f} s, "
            f"{run_cand / max(elapsed / 60, 1e-9):.1f} candidates/min, {run_ver / cpu_min:.2f} verified/CPU-min")


def main(argv=None) -> int:
    from graspgf_drake.objects.cli_options import add_folder_arguments, check_folder_arguments, library_kwargs

    prog = "python -m graspgf_drake.grasps.synthesize"
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.error = lambda message: ap.exit(2, f"{prog}: error: {message} (see --help)\n")  # one line
    ap.add_argument("--split", choices=("train", "seen_unseen", "unseen_category"), default=None,
                    help="split of the project's library (default train; with --folder use --split-name)")
    ap.add_argument("--objects", type=int, default=None, help="first N objects of the split (default: all)")
    ap.add_argument("--start", type=int, default=0, help="skip the first START objects of the split")
    ap.add_argument("--names", nargs="*", default=None, help="explicit object names instead of a split")
    ap.add_argument("--quick", action="store_true", help="the quick set: a few easy objects, small budgets")
    ap.add_argument("--out", type=Path, default=None,
                    help="output .npz (resumed if it exists; locked while running); with --folder default "
                         "datasets/grasps/<split name>.npz")
    ap.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE, help="object cache folder")
    add_folder_arguments(ap)
    ap.add_argument("--candidates", type=int, default=SynthesisSettings.candidates)
    ap.add_argument("--iterations", type=int, default=SynthesisSettings.iterations)
    ap.add_argument("--verify-max", type=int, default=SynthesisSettings.verify_max)
    ap.add_argument("--keep", type=int, default=SynthesisSettings.keep)
    ap.add_argument("--extra-rounds", type=int, default=SynthesisSettings.extra_rounds,
                    help="more candidate batches (other seeds) for an object with fewer than --keep verified "
                         f"(default {SynthesisSettings.extra_rounds})")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1, help="processes (each builds its own Drake Diagrams)")
    ap.add_argument("--plots", type=Path, default=None,
                    help="write per-object energy curves and a contact sheet of the kept grasps here")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    args = ap.parse_args(argv)
    for name, low in (("objects", 0), ("start", 0), ("candidates", 1), ("iterations", 1), ("verify_max", 1), ("extra_rounds", 0),
                      ("keep", 1), ("workers", 1)):
        v = getattr(args, name)
        if v is not None and v < low:
            ap.error(f"--{name.replace('_', '-')} {v}: must be >= {low}")
    check_folder_arguments(ap, args)
    folder = bool(args.folder)
    if folder:
        if args.split_name is None:
            ap.error("--folder: give --split-name NAME, the split your meshes' grasps go to (e.g. held_out)")
        if args.split is not None or args.quick:
            ap.error(f"--folder: {'--split' if args.split is not None else '--quick'} picks the project's "
                     "objects; the folder's objects go to --split-name")
        if args.out is None:
            args.out = Path("datasets") / "grasps" / f"{args.split_name}.npz"
    else:
        if args.split_name is not None or args.category_per is not None:
            ap.error(f"{'--split-name' if args.split_name is not None else '--category-per'}: only with --folder DIR")
        if args.out is None:
            ap.error("--out: the output .npz is required (it has a default only with --folder)")
    from graspgf_drake.atomic_file import LockedError
    from graspgf_drake.objects import MeshError, ObjectLibrary, quick_object_names

    try:
        if folder:
            lib = ObjectLibrary(cache_dir=args.cache_dir, include_procedural=False, include_ycb=False,
                                **library_kwargs(args))
            if not lib.all_names():
                raise ValueError(f"--folder {', '.join(map(str, args.folder))}: no mesh files "
                                 "(.obj .stl .ply .off .glb .gltf) in it")
        else:
            lib = ObjectLibrary(cache_dir=args.cache_dir)
        if args.names is not None:
            if not args.names:
                ap.error("--names: give at least one object name")
            known = set(lib.all_names())
            unknown = [n for n in args.names if n not in known]
            if unknown:
                hint = ("; objects of your own meshes need --folder DIR"
                        if not folder and any(n.startswith("folder_") for n in unknown) else "")
                ap.error(f"--names: no such object(s) in the library: {', '.join(unknown)}{hint}")
        if args.quick:
            names = quick_object_names()[:3]
            settings = SynthesisSettings(candidates=16, iterations=200, verify_max=6, keep=3, enough=3, extra_rounds=0,
                                         seed=args.seed)
        else:
            split = args.split_name if folder else (args.split or "train")
            names = args.names or interleave_categories(lib.names(split), lib.category_of)
            settings = SynthesisSettings(args.candidates, args.iterations, args.verify_max, args.keep,
                                         max(args.keep, 8), args.extra_rounds, args.seed)
        if args.plots:
            settings.plot_dir = str(args.plots)
        names = names[args.start:]
        if args.objects is not None:
            names = names[:args.objects]
        meta = None
        if folder:
            # Build every mesh first: a mesh that cannot be an object is refused before anything is written.
            from graspgf_drake.objects.cli_options import build_line

            bad = []
            for n in names:
                try:
                    lib.get(n)
                except MeshError as e:
                    bad.append(f"{n}: {e}")
                    continue
                print(f"{n} [{lib.category_of(n)}]: {build_line(lib.build_info(n))}", file=sys.stderr)
            if bad:
                for line in bad:
                    print(f"{prog}: error: {line}", file=sys.stderr)
                print(f"{prog}: {len(bad)} of {len(names)} mesh(es) cannot be built; nothing written", file=sys.stderr)
                return 1
            meta = {"split": args.split_name, "library": {k: v for k, v in lib.config().items() if k != "cache_dir"}}
        writer = run(names, args.out, args.cache_dir, settings, workers=args.workers,
                     library=lib.config() if folder else None, meta=meta)
    except (LockedError, ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    objs = writer.progress["objects"]
    empty = [n for n in names if n in objs and objs[n]["n_kept"] == 0]
    if empty:
        why = [f"{n} (error: {objs[n]['error']}; retried by a rerun)" if objs[n].get("error") else
               f"{n} ({objs[n].get('n_verified', 0)} of {objs[n].get('n_tested', 0)} lift-tested passed)" for n in empty]
        print(f"{len(empty)} of {len(names)} object(s) ended with no verified grasp: {'; '.join(why)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
