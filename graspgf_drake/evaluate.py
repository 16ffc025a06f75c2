"""Evaluate finger policies over object splits and seeds, as in the paper, and write the report.

    python -m graspgf_drake.evaluate --policies scripted primitive primitive:nocoll primitive_timed \
        --splits seen_unseen unseen_category --seeds 0 1 2 3 4 --out out/eval --report docs/results.md
    python -m graspgf_drake.evaluate --policies residual --checkpoint residual=out/residual/best.zip \
        --splits unseen_category --seeds 0 --noise 0 2 5 --out out/eval_noise
    python -m graspgf_drake.evaluate --out out/eval --report-only          # rebuild the report

Protocol (paper, appendix "Evaluations"): per seed every object of a split is visited ``--rounds``
times, round r with the object's grasp r mod n as the target; test trajectory patterns without
mixing noise; each episode's placement, yaw and trajectory come from (seed, split, object, round)
only, so every method sees the same episodes at the same seed. Methods: any policy name registered
in ``systems.policies``; ``NAME:nocoll`` switches hand-object collision off until the lift test
(the paper's "a^p w/o coll"); ``--noise`` adds wrist observation noise levels (deg and cm).

Splits: ``train``, ``seen_unseen``, ``unseen_category`` read ``datasets/grasps/<split>.npz`` unless
``--grasps SPLIT=PATH`` says otherwise (any name works with a path: ``--grasps demo=data/grasps/demo.npz
--splits demo``).

``--folder DIR [--units U | --scale S]`` adds the meshes of DIR as the split ``folder``, in the same
command: every mesh is built as an object (units, resting pose and drop test as
:mod:`graspgf_drake.objects` does; a mesh that cannot be built stops the run before anything is
written), its target grasps are synthesised and verified by :func:`graspgf_drake.grasps.synthesize.run`
into ``OUT/folder_grasps.npz`` (resumable, with its ``.progress.json``; ``--synthesis-*`` set the
budget, default the synthesis CLI's), and then the policies are evaluated on them. Objects that end
with no verified grasp are named on the terminal and in the report, and are not evaluated; a folder
with no mesh, or with no verified grasp at all, is a one-line error. ``--folder-grasps FILE`` uses
verified grasps of the folder's meshes from elsewhere (e.g. ``synthesize --folder``) instead.

Rollouts run in ``--workers`` processes (default: all cores), each keeping one Diagram per object
and method. Every finished episode is appended to ``OUT/episodes.jsonl`` at once (one fsync'ed line),
so a killed run, started again with the same command, continues where it stopped and never repeats
or loses an episode. The report (Markdown, CSV, PNG figures) is written at the end.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import queue
import shlex
import subprocess
import sys
import time
import traceback
from collections import OrderedDict
from pathlib import Path

import numpy as np

from graspgf_drake.evaluation.plan import NOISE_LEVELS, SPLITS, EpisodeKey, Method, RoundSampler, noise_entropy, plan
from graspgf_drake.atomic_file import atomic_write_text, sha256
from graspgf_drake.evaluation.store import ResultsError, ResultStore, load_records, move_policy_records
from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT

REPO = Path(__file__).resolve().parents[1]
NO_CHECKPOINT = {"scripted"}  # policies that need no checkpoint file
FOLDER_SPLIT = "folder"
SYNTHESIS_OPTIONS = ("candidates", "iterations", "verify_max", "keep")  # --synthesis-* (SynthesisSettings fields)


def policy_checkpoints(policy: str, path) -> dict:
    """make_policy's checkpoint arguments: a learned policy's own file is ``residual_checkpoint``
    (it runs on the committed primitive); the others take ``path`` as their score network."""
    from systems.policies import LEARNED
    return {"checkpoint": None, "residual_checkpoint": path} if policy in LEARNED else {"checkpoint": path}


class EvalError(Exception):
    """A setting that stops the evaluation before it starts (one line, exit 1)."""


def registered_policies() -> list[str]:
    from systems.policies import POLICIES
    return list(POLICIES)


# --- one process's episodes ----------------------------------------------------------------------
class EpisodeRunner:
    """Runs episodes by key; keeps up to ``max_cached`` Diagrams, one per (method, object)."""

    def __init__(self, datasets: dict, scenario_path, cache_dir: str, checkpoints: dict, policy_options: dict,
                 library: dict | None = None, max_cached: int = 6, checkpoint_sha256: dict | None = None):
        """``policy_options``: ``systems.policies.make_policy``'s keyword options (``close_steps``,
        ``near_distance``, ``thumb_close_steps``), the same for every policy.
        ``library``: ObjectLibrary arguments (``ObjectLibrary.config()``: folders, units, scale), so the
        workers resolve object names as the parent did; default the standard library in ``cache_dir``.
        ``checkpoint_sha256``: policy -> its checkpoint's sha256, written into each of its episode records so
        an episode names the weights that made it even after ``--replace`` moves it aside."""
        from graspgf_drake.objects import ObjectLibrary
        from graspgf_drake.scenario import load_scenario

        self.scenario = load_scenario(scenario_path)
        self.lib = ObjectLibrary(**library) if library else ObjectLibrary(cache_dir=cache_dir)
        self.datasets = datasets
        self.checkpoints = checkpoints
        self.checkpoint_sha256 = dict(checkpoint_sha256 or {})
        self.policy_options = dict(policy_options)
        self.samplers: dict[str, RoundSampler] = {}
        self._episodes: OrderedDict = OrderedDict()
        self.max_cached = max_cached

    def sampler(self, split: str) -> RoundSampler:
        if split not in self.samplers:
            ds = self.datasets[split]
            names = ds.names_with_grasps()
            self.samplers[split] = RoundSampler(ds, _LazyObjects(self.lib, names), pattern_split="test", mix=False,
                                                task=self.scenario.task)
        return self.samplers[split]

    def make_policy(self, method: Method):
        from systems.policies import make_policy
        from graspgf_drake.evaluation.noise import WithObservationFilter, WristNoise

        policy = make_policy(method.policy, task=self.scenario.task, **self.policy_options,
                             **policy_checkpoints(method.policy, self.checkpoints.get(method.policy)))
        noise = None
        if method.noise:
            noise = WristNoise(method.noise, method.noise, horizon=self.scenario.task.horizon)
            policy = WithObservationFilter(policy, noise)
        return policy, noise

    def episode(self, method: Method, name: str, meshcat=None):
        from systems.episode import GraspEpisode

        if meshcat is not None:
            policy, noise = self.make_policy(method)
            return GraspEpisode(self.scenario, self.lib.get(name), policy=policy, meshcat=meshcat), noise
        key = (method.label, name)
        if key in self._episodes:
            self._episodes.move_to_end(key)
        else:
            policy, noise = self.make_policy(method)
            self._episodes[key] = (GraspEpisode(self.scenario, self.lib.get(name), policy=policy), noise)
            while len(self._episodes) > self.max_cached:
                self._episodes.popitem(last=False)
        return self._episodes[key]

    def spec(self, key: EpisodeKey):
        return self.sampler(key.split).episode(key.seed, key.split, key.object, key.round)

    def run(self, key: EpisodeKey, meshcat=None) -> dict:
        method = Method.parse(key.method)
        rec = {"method": key.method, "split": key.split, "seed": key.seed, "object": key.object, "round": key.round,
               "policy": method.policy, "collision": method.collision, "noise": method.noise}
        if method.policy in self.checkpoint_sha256:
            rec["checkpoint_sha256"] = self.checkpoint_sha256[method.policy]
        t0 = time.perf_counter()
        try:
            grasp, spec = self.spec(key)
            rec["grasp"] = grasp
            ep, noise = self.episode(method, key.object, meshcat)
            if noise is not None:
                noise.reseed(noise_entropy(key.seed, key.split, key.object, key.round))
            if meshcat is not None:
                from systems.visualization import frame_grasp
                sc = self.scenario
                frame_grasp(meshcat, spec.object_pose, spec.trajectory,
                            avoid=np.asarray(sc.arm_base_pose[:3]) if sc.variant == "ur10e" else None)
                meshcat.StartRecording()
            ep.reset(spec)
            r = ep.run(collision_during_approach=method.collision)
            if meshcat is not None:
                meshcat.StopRecording()
                meshcat.PublishRecording()
            rec.update(r.summary())
            rec["success"] = bool(r.success)
        except Exception as e:  # noqa: BLE001 - a failed simulation is a failed episode, recorded with why
            rec.update(success=False, error=f"{type(e).__name__}: {e}".splitlines()[0][:300],
                       traceback=traceback.format_exc()[-2000:])
        rec["wall_s"] = time.perf_counter() - t0
        return rec


class _LazyObjects(dict):
    """name -> ObjectAsset, built (or read from the cache) on first access."""

    def __init__(self, lib, names):
        super().__init__({n: None for n in names})
        self._lib = lib

    def __getitem__(self, name):
        return self._lib.get(name)


def _worker_main(init: dict, tasks, results, parent: int) -> None:
    import torch

    torch.set_num_threads(1)
    runner = EpisodeRunner(**init)

    def orphaned() -> bool:
        if os.getppid() == parent:
            return False
        results.cancel_join_thread()  # nobody reads the queue any more: do not wait on it at exit
        return True

    while True:
        if orphaned():  # the evaluation was killed: stop, its results file is the truth
            os._exit(0)
        try:
            group = tasks.get(timeout=1.0)
        except queue.Empty:
            continue
        if group is None:
            return
        for key in group:
            rec = runner.run(key)
            rec["worker"] = os.getpid()
            if orphaned():
                os._exit(0)
            results.put(rec)


class _RayEpisodeRunner:
    """One Ray actor: an EpisodeRunner (its Diagrams kept between groups), one group per call."""

    def __init__(self, init: dict):
        import torch

        torch.set_num_threads(1)
        self.runner = EpisodeRunner(**init)

    def run_group(self, group: list) -> list[dict]:
        return [{**self.runner.run(key), "worker": f"ray:{os.getpid()}"} for key in group]


def run_episodes_ray(pending: list[EpisodeKey], init: dict, store: ResultStore, workers: int, total: int,
                     progress: bool = True, address: str | None = None, max_restarts: int = 3) -> tuple[int, float]:
    """:func:`run_episodes` on Ray actors (local ``ray.init`` of ``workers`` CPUs, or the cluster at
    ``address``): one group (method, split, object) per call, records appended as groups finish. A
    dead actor is replaced and its group run again, at most ``max_restarts`` times in all."""
    from collections import deque

    from tqdm import tqdm
    try:
        import ray
    except ImportError:
        raise EvalError("--backend ray needs ray: pip install 'graspgf-drake[ray]'") from None
    from systems.ray_vec_env import init_ray
    owns = not ray.is_initialized()
    if owns:
        init_ray(address, workers)
    bar = tqdm(total=total, initial=total - len(pending), desc="episodes (ray)", unit="ep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    t0 = time.perf_counter()
    done, restarts = 0, 0
    groups: OrderedDict = OrderedDict()
    for k in pending:
        groups.setdefault((k.method, k.split, k.object), []).append(k)
    todo = deque(groups.values())
    Runner = ray.remote(num_cpus=1)(_RayEpisodeRunner)
    actors = [Runner.remote(init) for _ in range(max(1, min(workers, len(todo))))]
    in_flight: dict = {}
    try:
        for a in actors:
            if todo:
                g = todo.popleft()
                in_flight[a.run_group.remote(g)] = (a, g)
        while in_flight:
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            actor, group = in_flight.pop(ready[0])
            try:
                records = ray.get(ready[0])
            except ray.exceptions.RayActorError as e:
                restarts += 1
                if restarts > max_restarts:
                    raise RuntimeError(f"ray actors died {restarts} times ({e}); rerun to continue") from None
                bar.write(f"a ray actor died; its {len(group)} episode(s) run again on a new one")
                actor = Runner.remote(init)
                todo.appendleft(group)
                records = []
            for rec in records:
                store.append(rec)
                done += 1
                bar.update(1)
                if rec.get("error"):
                    bar.write(f"{EpisodeKey.from_record(rec).id}: {rec['error']}")
            if todo:
                g = todo.popleft()
                in_flight[actor.run_group.remote(g)] = (actor, g)
    finally:
        bar.close()
        for a in actors:
            ray.kill(a)
        if owns:
            ray.shutdown()
    return done, time.perf_counter() - t0


# --- the whole evaluation ------------------------------------------------------------------------
def run_episodes(pending: list[EpisodeKey], init: dict, store: ResultStore, workers: int, total: int,
                 progress: bool = True) -> tuple[int, float]:
    """Run ``pending`` episodes, appending each record to ``store`` as it arrives."""
    from tqdm import tqdm

    bar = tqdm(total=total, initial=total - len(pending), desc="episodes", unit="ep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    t0 = time.perf_counter()
    done = 0
    try:
        if workers <= 1 or len(pending) <= 1:
            runner = EpisodeRunner(**init)
            for key in pending:
                store.append(runner.run(key))
                done += 1
                bar.update(1)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            tasks, results = ctx.Queue(), ctx.Queue()
            groups: OrderedDict = OrderedDict()
            for k in pending:
                groups.setdefault((k.method, k.split, k.object), []).append(k)
            for g in groups.values():
                tasks.put(g)
            n = min(workers, len(groups))
            for _ in range(n):
                tasks.put(None)
            procs = [ctx.Process(target=_worker_main, args=(init, tasks, results, os.getpid()), daemon=True)
                     for _ in range(n)]
            for p in procs:
                p.start()
            try:
                while done < len(pending):
                    try:
                        rec = results.get(timeout=5.0)
                    except queue.Empty:
                        if not any(p.is_alive() for p in procs):
                            codes = sorted({p.exitcode for p in procs})
                            raise RuntimeError(f"all {n} evaluation workers exited (exit codes {codes}) with "
                                               f"{len(pending) - done} episodes left; rerun to continue") from None
                        continue
                    store.append(rec)
                    done += 1
                    bar.update(1)
                    if rec.get("error"):
                        bar.write(f"{EpisodeKey.from_record(rec).id}: {rec['error']}")
            finally:
                for p in procs:
                    if p.is_alive():
                        p.terminate()
                for p in procs:
                    p.join(timeout=10)
    finally:
        bar.close()
    return done, time.perf_counter() - t0


def _git_commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "graspgf_drake",
                                "systems", "scenarios", "checkpoints"], cwd=REPO, capture_output=True,
                               text=True).stdout.strip()
        return head + (" (with uncommitted changes to the code)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


def _parse_pairs(items: list[str], what: str) -> dict[str, str]:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise EvalError(f"{what} {it!r}: expected NAME=PATH")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _load_split(name: str, path: Path):
    from graspgf_drake.grasps import dataset as dsio

    if not path.is_file():
        hint = ("run bench/synthesis_campaign.sh or python -m graspgf_drake.grasps.synthesize --split "
                f"{name} --out {path}" if name in SPLITS else f"pass --grasps {name}=PATH")
        raise EvalError(f"split {name}: no grasp file {path} ({hint})")
    data = path.read_bytes()  # one read: the file may be replaced (atomically) by a running synthesis
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "grasps.npz"
        copy.write_bytes(data)
        try:
            ds = dsio.load(copy)
        except dsio.DatasetError as e:
            raise EvalError(f"split {name}: {str(e).replace(str(copy), str(path))}") from None
    return ds, hashlib.sha256(data).hexdigest()


def _library_key(config: dict) -> dict:
    """What decides a library's objects: its arguments without the cache, folders resolved."""
    return {**{k: v for k, v in config.items() if k != "cache_dir"},
            "folders": sorted(str(Path(f).resolve()) for f in config.get("folders", []))}


def _no_grasp_reason(entry: dict | None) -> str:
    if entry is None:
        return "not synthesised"
    if entry.get("error"):
        return f"error: {entry['error']}; retried by a rerun"
    return f"{entry.get('n_verified', 0)} of {entry.get('n_tested', 0)} lift-tested passed"


def _folder_grasps(folder: Path, lib, names: list[str], out: Path, settings, workers: int,
                   quiet: bool) -> tuple[Path, dict[str, str]]:
    """Build the folder's meshes as objects of ``lib``, then synthesise and verify their grasps into
    ``OUT/folder_grasps.npz`` (resumable: objects already processed are not synthesised again).

    Returns the file and {object: why it has no verified grasp} for the objects that ended without one."""
    from graspgf_drake.grasps import synthesize
    from graspgf_drake.objects import MeshError
    from graspgf_drake.objects.cli_options import build_line

    path = out / "folder_grasps.npz"
    progress = path.with_name(path.name + ".progress.json")
    library = {k: v for k, v in lib.config().items() if k != "cache_dir"}
    if progress.is_file():
        before = json.loads(progress.read_text()).get("library")
        if before is not None and _library_key(before) != _library_key(library):
            changed = sorted(k for k in set(before) | set(library)
                             if _library_key(before).get(k) != _library_key(library).get(k))
            raise EvalError(f"{path}: its grasps were synthesised for other objects ({', '.join(changed)}: "
                            f"{', '.join(f'{before.get(k)!r}' for k in changed)}, now "
                            f"{', '.join(f'{library.get(k)!r}' for k in changed)}); use another --out or delete {out}")
    bad = []
    for n in names:  # every mesh first: one that cannot be an object stops the run before any synthesis
        try:
            lib.get(n)
        except MeshError as e:
            bad.append(f"{n}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
            continue
        line = build_line(lib.build_info(n))
        print(f"{n}{': ' + line if line else ''}", file=sys.stderr)
    if bad:
        raise EvalError(f"--folder {folder}: {len(bad)} of {len(names)} mesh(es) cannot be built: {'; '.join(bad)}")
    out.mkdir(parents=True, exist_ok=True)
    writer = synthesize.run(names, path, lib.cache_dir, settings, workers=workers, quiet=quiet,
                            library=lib.config(), meta={"split": FOLDER_SPLIT, "library": library})
    objs = writer.progress["objects"]
    missing = {n: _no_grasp_reason(objs.get(n)) for n in names if objs.get(n, {}).get("n_kept", 0) == 0}
    if len(missing) == len(names):
        raise EvalError(f"--folder {folder}: no verified grasp for any of its {len(names)} mesh(es) "
                        f"({'; '.join(f'{n}: {why}' for n, why in missing.items())}); nothing to evaluate "
                        f"(to synthesise again, e.g. with more --synthesis-candidates, delete {progress})")
    return path, missing


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.evaluate", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--policies", nargs="+", default=["scripted", "primitive_timed"], metavar="METHOD",
                    help="policy names from systems.policies, optionally NAME:nocoll (collision off until the lift)")
    ap.add_argument("--splits", nargs="*", default=list(SPLITS), metavar="SPLIT",
                    help="object splits (default: all three; none with --folder: only the folder)")
    ap.add_argument("--grasps", nargs="*", default=[], metavar="SPLIT=PATH",
                    help="grasp file of a split (default datasets/grasps/SPLIT.npz)")
    ap.add_argument("--objects", type=int, default=None, help="only the first N objects of each split's file "
                                                               "(from --objects-from on)")
    ap.add_argument("--objects-from", type=int, default=0, metavar="K",
                    help="skip the first K objects of each split's file (0-based start; objects with grasps, "
                         "counted as --objects counts them), e.g. to test on objects no earlier evaluation used "
                         "(default 0)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--rounds", type=int, default=5, help="visits of each object per seed (grasp r mod n)")
    ap.add_argument("--noise", nargs="+", type=float, default=[0.0], metavar="LEVEL",
                    help=f"wrist observation noise levels, deg and cm (the paper's: {' '.join(f'{x:g}' for x in NOISE_LEVELS)})")
    ap.add_argument("--noise-policies", nargs="+", default=None, metavar="METHOD",
                    help="the methods run at the noise levels > 0 (default: all of --policies)")
    ap.add_argument("--checkpoint", nargs="*", default=[], metavar="[POLICY=]PATH",
                    help=f"checkpoint of the policies (PATH) or of one policy (POLICY=PATH); default {_shown(str(PRIMITIVE_CHECKPOINT))}")
    ap.add_argument("--close-steps", type=int, default=25, help="scripted / primitive_timed: act over the last K ticks")
    ap.add_argument("--near-distance", type=float, default=None, metavar="M",
                    help="primitive_near: act while the wrist is within M metres of the object's cloud "
                         "(default systems.policies.NEAR_DISTANCE)")
    ap.add_argument("--thumb-close-steps", type=int, default=None, metavar="K",
                    help="primitive_timed: the thumb's joints act over the last K ticks only (<= --close-steps; "
                         "default: as the other joints)")
    ap.add_argument("--scenario", type=Path, default=None, help="scenario YAML (default: floating wrist)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    from graspgf_drake.grasps.synthesize import SynthesisSettings
    from graspgf_drake.objects.cli_options import add_units_arguments

    ap.add_argument("--folder", type=Path, default=None, metavar="DIR",
                    help="a folder of your own meshes (OBJ/STL/PLY/OFF/GLB), built, given verified grasps and "
                         "evaluated as the split 'folder'; objects are named 'folder_<relative path>'")
    add_units_arguments(ap)
    ap.add_argument("--folder-grasps", type=Path, default=None,
                    help="verified grasps of the --folder meshes (default: synthesise them into OUT/folder_grasps.npz)")
    for opt, what in (("candidates", "grasps optimised per object"), ("iterations", "optimiser iterations"),
                      ("verify_max", "lift-tested candidates per object at most"),
                      ("keep", "most diverse verified grasps kept per object")):
        ap.add_argument(f"--synthesis-{opt.replace('_', '-')}", type=int, default=None, metavar="N",
                        help=f"--folder grasp synthesis: {what} (default {getattr(SynthesisSettings, opt)}, "
                             "as python -m graspgf_drake.grasps.synthesize)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="rollout processes (or Ray actors)")
    ap.add_argument("--backend", choices=("process", "ray"), default="process",
                    help="rollout workers: local processes, or Ray actors (the ray extra; local, or --ray-address)")
    ap.add_argument("--ray-address", default=None, help="a Ray cluster to run the rollouts on (with --backend ray)")
    ap.add_argument("--out", type=Path, default=Path("out/eval"), help="results file, CSVs and figures")
    ap.add_argument("--report", type=Path, default=None, help="the Markdown report (default OUT/results.md)")
    ap.add_argument("--report-only", action="store_true", help="rewrite the report from OUT's results, run nothing")
    ap.add_argument("--replace", nargs="+", default=[], metavar="POLICY",
                    help="run POLICY's episodes again with a new --checkpoint: its old episodes in OUT (all its "
                         "variants: :nocoll, noise levels) move to OUT/episodes.replaced.jsonl and its old checkpoint "
                         "leaves run.json; a POLICY whose checkpoint is unchanged is left as it is")
    ap.add_argument("--training-logs", nargs="*", default=[], metavar="[LABEL=]CSV", help="training curves to plot")
    ap.add_argument("--html", type=Path, default=None, help="write Meshcat replays (a success and a failure per method)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    return ap


def _shown(path: str) -> str:
    """A path as the report shows it: relative to the repository where it lies inside it."""
    p = Path(path).resolve()
    return str(p.relative_to(REPO)) if p.is_relative_to(REPO) else str(path)


def _report(args, out: Path, meta: dict, replays: list[Path]) -> Path:
    from graspgf_drake.evaluation.report import write_report

    records = load_records(out / "episodes.jsonl")
    commands = [inv["command"] for inv in meta.get("invocations", []) if inv.get("command") and inv.get("episodes")]
    if len(commands) > 1:
        generated = ["Generated by these runs into one folder, in order:", ""] + [f"    {c}" for c in commands]
    elif len(meta.get("invocations", [])) > 1 and not commands:  # a folder from before commands were kept
        methods = ", ".join(f"`{m}`" for m in dict.fromkeys(r["method"] for r in records))
        generated = [f"Generated by `{meta['command']}`, the last of {len(meta['invocations'])} runs into this "
                     f"folder (their commands were not kept; the results hold the methods {methods})"]
    else:
        generated = [f"Generated by `{meta['command']}`"]
    header = generated + ["",
              f"- git commit: `{meta['commit']}`",
              f"- date (UTC): {time.strftime('%Y-%m-%d %H:%M', time.gmtime())}"]
    for pol, (path, digest) in sorted(meta.get("checkpoints", {}).items()):
        header.append(f"- checkpoint of `{pol}`: `{_shown(path)}` sha256 `{digest}`")
    for split, (path, digest) in sorted(meta.get("grasps", {}).items()):
        header.append(f"- grasps of `{split}`: `{_shown(path)}` sha256 `{digest}`")
    folder = meta.get("folder")
    if folder:
        units = f"scale {folder['scale']:g} m per unit" if folder.get("scale") is not None else f"units {folder.get('units')}"
        missing = folder.get("no_verified_grasp", {})
        header.append(f"- split `{FOLDER_SPLIT}`: the meshes of `{_shown(folder['dir'])}` ({units}), "
                      f"{folder['meshes'] - len(missing)} of {folder['meshes']} with verified grasps"
                      + (f"; no verified grasp, not evaluated: {'; '.join(f'`{n}` ({why})' for n, why in missing.items())}"
                         if missing else ""))
    s = meta.get("settings", {})
    start = s.get("objects_from") or 0
    header.append(f"- settings: seeds {s.get('seeds')}, rounds {s.get('rounds')}, objects per split "
                  f"{s.get('objects') or 'all'}{f' from object {start} (0-based) of each file' if start else ''}, "
                  f"test trajectory patterns, scenario `{s.get('scenario') or 'default'}`, "
                  f"close steps {s.get('close_steps')}"
                  + (f", near distance {s['near_distance']:g} m" if s.get("near_distance") else "")
                  + (f", thumb close steps {s['thumb_close_steps']}" if s.get("thumb_close_steps") else ""))
    for inv in meta.get("invocations", []):
        if inv.get("episodes"):
            header.append(f"- rollouts: {inv['episodes']} episodes in {inv['wall_s']:.0f} s with {inv['workers']} "
                          f"worker(s) = {inv['episodes'] / inv['wall_s']:.2f} episodes/s ({inv['machine']})")
    n_err = sum(bool(r.get("error")) for r in records)
    header.append(f"- episodes in the results file: {len(records)}" + (f" ({n_err} failed to simulate, counted as "
                                                                        "failures)" if n_err else ""))
    logs = {}
    for item in args.training_logs:
        label, _, path = item.rpartition("=")
        p = Path(path)
        if not p.is_file():
            raise EvalError(f"--training-logs {item}: no such file")
        logs[label or p.parent.name or p.stem] = p
    return write_report(records, out, args.report, header=header, training_logs=logs, replays=replays,
                        rounds=s.get("rounds"))


def _replays(args, runner_init: dict, store: ResultStore, methods: list[Method]) -> list[Path]:
    from systems.visualization import MeshcatView

    runner = EpisodeRunner(**runner_init)
    args.html.mkdir(parents=True, exist_ok=True)
    view = MeshcatView.create()
    written = []
    recs = sorted(store.records.values(), key=lambda r: EpisodeKey.from_record(r))
    for m in methods:
        for outcome in (True, False):
            r = next((r for r in recs if r["method"] == m.label and bool(r["success"]) == outcome
                      and not r.get("error")), None)
            if r is None:
                continue
            key = EpisodeKey.from_record(r)
            view.Delete()
            view.DeleteRecording()
            rec = runner.run(key, meshcat=view)
            tag = "success" if outcome else "failure"
            same = "" if bool(rec["success"]) == outcome else "_rerun-differs"
            path = args.html / f"{m.label.replace(':', '_')}_{tag}_{key.split}_{key.object}_s{key.seed}r{key.round}{same}.html"
            path.write_text(view.static_html())
            written.append(path)
    return written


def main(argv=None) -> int:
    ap = build_parser()
    prog = ap.prog
    ap.error = lambda message: ap.exit(2, f"{prog}: error: {message} (see --help)\n")  # one line
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    from graspgf_drake.objects.cli_options import check_units_arguments

    check_units_arguments(ap, args)
    synthesis = []  # the --synthesis-* options given
    for k in SYNTHESIS_OPTIONS:
        v, opt = getattr(args, f"synthesis_{k}"), f"--synthesis-{k.replace('_', '-')}"
        if v is not None:
            if v < 1:
                ap.error(f"{opt} {v}: must be >= 1")
            synthesis.append(opt)
    if args.folder is None:
        given = [o for o, on in (("--units", args.units != "auto"), ("--scale", args.scale is not None),
                                 ("--folder-grasps", args.folder_grasps is not None)) if on] + synthesis
        if given:
            ap.error(f"{given[0]}: only with --folder DIR")
    elif args.folder_grasps is not None and synthesis:
        ap.error(f"{synthesis[0]}: the folder's grasps come from --folder-grasps, nothing is synthesised")
    try:
        return _main(args, argv)
    except (EvalError, ResultsError, ValueError, OSError, KeyError, RuntimeError) as e:
        if args.debug:
            raise
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 1


def _main(args, argv) -> int:
    out: Path = args.out
    meta_path = out / "run.json"
    for item in args.training_logs:  # checked before hours of rollouts, not after
        if not Path(item.rpartition("=")[2]).is_file():
            raise EvalError(f"--training-logs {item}: no such file")
    if args.report_only:
        if not meta_path.is_file():
            raise EvalError(f"--report-only: {meta_path} does not exist (no evaluation in {out})")
        meta = json.loads(meta_path.read_text())
        md = _report(args, out, meta, sorted(Path(p) for p in meta.get("replays", [])))
        print(f"report written to {md}")
        return 0
    for name, v in (("--rounds", args.rounds), ("--workers", args.workers), ("--close-steps", args.close_steps)):
        if v < 1:
            raise EvalError(f"{name} {v}: must be >= 1")
    if args.objects is not None and args.objects < 1:
        raise EvalError(f"--objects {args.objects}: must be >= 1")
    if args.near_distance is not None and not (math.isfinite(args.near_distance) and args.near_distance > 0):
        raise EvalError(f"--near-distance {args.near_distance}: must be a positive distance in metres")
    if args.thumb_close_steps is not None and not 1 <= args.thumb_close_steps <= args.close_steps:
        raise EvalError(f"--thumb-close-steps {args.thumb_close_steps}: must be between 1 and --close-steps "
                        f"({args.close_steps})")
    if args.objects_from < 0:
        raise EvalError(f"--objects-from {args.objects_from}: must be >= 0")
    if args.ray_address and args.backend != "ray":
        raise EvalError(f"--ray-address {args.ray_address}: only with --backend ray")
    if any(x < 0 for x in args.noise):
        raise EvalError(f"--noise {args.noise}: levels must be >= 0")

    # methods and their checkpoints (checked here: a missing file is one line, before any rollout)
    known = registered_policies()
    base = [Method.parse(t) for t in args.policies]
    for m in base:
        if m.policy not in known:
            raise EvalError(f"unknown policy {m.policy!r}; registered in systems.policies: {', '.join(known)}")
    noisy = [Method.parse(t) for t in (args.noise_policies or args.policies)]
    methods = list(dict.fromkeys(base + [m.with_noise(x) for x in args.noise if x > 0 for m in noisy]))
    ck_default, ck = PRIMITIVE_CHECKPOINT, {}
    for item in args.checkpoint:
        pol, sep, path = item.rpartition("=")
        if sep:
            ck[pol] = Path(path)
        else:
            ck_default = Path(path)
    checkpoints = {}
    from systems.policies import LEARNED, learned_checkpoint
    for pol in sorted({m.policy for m in methods} - NO_CHECKPOINT):
        # a learned policy's checkpoint is its own; the primitive it runs on is the committed one
        default = learned_checkpoint(pol) if pol in LEARNED else ck_default
        path = ck.get(pol, default)
        if not path.is_file():
            raise EvalError(f"policy {pol}: checkpoint {path} does not exist (pass --checkpoint {pol}=PATH)")
        checkpoints[pol] = path
    from graspgf_drake.scenario import load_scenario
    from systems.policies import make_policy

    task = load_scenario(args.scenario).task
    # make_policy's options from the command line: each episode's policy, the settings a resumed run must share
    policy_options = {"close_steps": args.close_steps, "near_distance": args.near_distance,
                      "thumb_close_steps": args.thumb_close_steps}
    for pol in sorted({m.policy for m in methods}):  # a checkpoint that does not load: one line, here
        try:
            make_policy(pol, task=task, **policy_options, **policy_checkpoints(pol, checkpoints.get(pol)))
        except Exception as e:  # noqa: BLE001 - whatever the policy's loader raises
            raise EvalError(f"policy {pol}: cannot be made from {checkpoints.get(pol)} "
                            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None

    # settings a resumed run must share (checked before a folder's grasp synthesis, which may take long)
    settings = {"seeds": args.seeds, "rounds": args.rounds, "objects": args.objects,
                "objects_from": args.objects_from, **policy_options,
                "scenario": str(args.scenario) if args.scenario else None}
    old = json.loads(meta_path.read_text()) if meta_path.is_file() else None
    if old is not None:
        for k in ("rounds", *policy_options, "scenario"):  # an option absent in an older folder reads as None
            if old.get("settings", {}).get(k) != settings[k]:
                raise EvalError(f"{out}: its results were made with {k} = {old['settings'].get(k)!r}, not "
                                f"{settings[k]!r}; use another --out or delete {out}")
        was_from = old.get("settings", {}).get("objects_from") or 0  # absent in older folders: 0
        if was_from != args.objects_from:
            raise EvalError(f"{out}: its results were made from object {was_from} of each split, not "
                            f"--objects-from {args.objects_from}; use another --out or delete {out}")

    for pol in args.replace:  # checked here; the episodes move only once every other check has passed
        if pol not in checkpoints:
            raise EvalError(f"--replace {pol}: not a policy with a checkpoint among --policies "
                            f"({', '.join(sorted(checkpoints)) or 'none'})")

    # splits: grasp files (one read each, hashed) and their objects
    from graspgf_drake.objects import ObjectLibrary

    files = {k: Path(v) for k, v in _parse_pairs(args.grasps, "--grasps").items()}
    splits = list(dict.fromkeys(args.splits))
    # one library for everything: the synthesis, the checks here and the rollout workers resolve names alike
    lib_kwargs, fnames, no_grasp = {}, [], {}
    if args.folder is not None:
        from graspgf_drake.objects.library import MESH_SUFFIXES, folder_specs

        if not args.folder.is_dir():
            raise EvalError(f"--folder {args.folder}: not a directory")
        if FOLDER_SPLIT in splits or FOLDER_SPLIT in files:
            raise EvalError(f"--folder: the split name {FOLDER_SPLIT!r} is the folder's; do not give it in "
                            "--splits or --grasps")
        lib_kwargs = {"folders": [str(args.folder)], "units": args.units, "scale": args.scale}
        fnames = [s.name for s in folder_specs(args.folder, units=args.units, scale=args.scale)]
        if not fnames:
            raise EvalError(f"--folder {args.folder}: no mesh files ({' '.join(MESH_SUFFIXES)}) in it")
    lib = ObjectLibrary(cache_dir=args.cache_dir, **lib_kwargs)
    if args.folder is not None:
        if args.folder_grasps is not None:
            files[FOLDER_SPLIT] = args.folder_grasps
        else:
            from graspgf_drake.grasps.synthesize import SynthesisSettings

            given = {k: getattr(args, f"synthesis_{k}") for k in SYNTHESIS_OPTIONS
                     if getattr(args, f"synthesis_{k}") is not None}
            budget = SynthesisSettings(**given)
            budget.enough = max(budget.keep, SynthesisSettings.enough)  # as the synthesis CLI
            files[FOLDER_SPLIT], no_grasp = _folder_grasps(args.folder, lib, fnames, out, budget,
                                                           workers=args.workers, quiet=args.no_progress)
        splits.append(FOLDER_SPLIT)
    if not splits:
        raise EvalError("no split to evaluate (give --splits or --folder)")
    datasets, objects, grasp_meta = {}, {}, {}
    for split in splits:
        path = files.get(split, REPO / "datasets" / "grasps" / f"{split}.npz")
        ds, digest = _load_split(split, path)
        names = ds.names_with_grasps()
        if not names:
            raise EvalError(f"split {split}: {path} has no grasps")
        start = args.objects_from
        if start >= len(names):
            raise EvalError(f"split {split}: --objects-from {start} skips all of its {len(names)} object(s) with "
                            f"grasps in {path}")
        stop = None if args.objects is None else start + args.objects
        datasets[split], objects[split] = ds, names[start:stop]
        grasp_meta[split] = (str(path), digest)
        if split == FOLDER_SPLIT:
            for n in fnames:
                if n not in names and n not in no_grasp:
                    no_grasp[n] = f"no grasp in {path}"
    folder_meta = None
    if args.folder is not None:
        no_grasp = {n: no_grasp[n] for n in fnames if n in no_grasp}
        folder_meta = {"dir": str(args.folder), "units": args.units, "scale": args.scale, "meshes": len(fnames),
                       "grasps": str(files[FOLDER_SPLIT]), "no_verified_grasp": no_grasp}
        print(f"--folder {args.folder}: {len(fnames) - len(no_grasp)} of {len(fnames)} mesh(es) have verified grasps "
              f"in {files[FOLDER_SPLIT]}" + (f"; no verified grasp, not evaluated: "
                                             f"{'; '.join(f'{n} ({why})' for n, why in no_grasp.items())}"
                                             if no_grasp else ""), file=sys.stderr)
    all_known = set(lib.all_names())
    for split, names in objects.items():
        unknown = sorted(set(names) - all_known)
        if unknown:
            raise EvalError(f"split {split}: {grasp_meta[split][0]} names objects the library does not have: "
                            f"{', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''}")

    # the run's fingerprint: resuming with other data, checkpoints or settings would mix results
    ck_meta = {p: (str(path), sha256(path)) for p, path in checkpoints.items()}
    # --replace: a policy whose checkpoint changed (unchanged: nothing to do, or a killed replacement resumes)
    replacing = {p: old["checkpoints"][p] for p in args.replace
                 if old is not None and p in old.get("checkpoints", {}) and old["checkpoints"][p][1] != ck_meta[p][1]}
    if old is not None:
        for what, new_d in (("grasps", grasp_meta), ("checkpoints", ck_meta)):
            for k, (p, d) in new_d.items():
                if what == "checkpoints" and k in replacing:
                    continue
                if k in old.get(what, {}) and old[what][k][1] != d:
                    raise EvalError(f"{out}: its results were made with another {'grasp file' if what == 'grasps' else 'checkpoint'} "
                                    f"for {k} (sha256 {old[what][k][1][:12]}, now {d[:12]}); use another --out or delete {out}")
    for pol, (was_path, was_sha) in replacing.items():  # every check passed: the old episodes move aside
        n = move_policy_records(out / "episodes.jsonl", pol, out / "episodes.replaced.jsonl", checkpoint_sha256=was_sha)
        old["checkpoints"].pop(pol)
        atomic_write_text(meta_path, json.dumps(old, indent=1))
        print(f"--replace {pol}: its {n} episode(s) with {was_path} (sha256 {was_sha[:12]}) moved to "
              f"{out / 'episodes.replaced.jsonl'}; they run again with {checkpoints[pol]}", file=sys.stderr)
    # build (or read) every object once here, so workers do not race on the object cache
    for names in objects.values():
        for n in names:
            lib.get(n)
    meta = old or {"invocations": []}
    meta.update(command="python -m graspgf_drake.evaluate " + shlex.join(argv), commit=_git_commit(),
                settings=settings)
    meta.setdefault("grasps", {}).update(grasp_meta)
    meta.setdefault("checkpoints", {}).update(ck_meta)
    if folder_meta is not None:
        meta["folder"] = folder_meta
    out.mkdir(parents=True, exist_ok=True)

    keys = plan(methods, objects, args.seeds, args.rounds)
    init = {"datasets": datasets, "scenario_path": args.scenario, "cache_dir": str(args.cache_dir),
            "library": lib.config(), "checkpoints": {p: str(v) for p, v in checkpoints.items()},
            "checkpoint_sha256": {p: d for p, (_, d) in ck_meta.items()}, "policy_options": policy_options}
    with ResultStore(out / "episodes.jsonl") as store:
        if store.torn_bytes:
            print(f"{out / 'episodes.jsonl'}: cut off a torn last line ({store.torn_bytes} bytes) of a killed run",
                  file=sys.stderr)
        pending = [k for k in keys if k not in store]
        print(f"{len(keys)} episodes ({len(methods)} methods x {len(objects)} splits x {len(args.seeds)} seeds x "
              f"objects x {args.rounds} rounds): {len(keys) - len(pending)} done, {len(pending)} to run on "
              f"{args.workers} worker(s)", file=sys.stderr)
        t_start, load = time.time(), os.getloadavg()[0]
        if args.backend == "ray":
            done, wall = run_episodes_ray(pending, init, store, args.workers, len(keys),
                                          progress=not args.no_progress, address=args.ray_address)
        else:
            done, wall = run_episodes(pending, init, store, args.workers, len(keys), progress=not args.no_progress)
        meta["invocations"].append({"command": meta["command"], "episodes": done, "wall_s": wall,
                                    "workers": args.workers, "started": t_start,
                                    "machine": f"{os.cpu_count()} cores, load average {load:.1f} at the start"})
        atomic_write_text(meta_path, json.dumps(meta, indent=1))
        replays = []
        if args.html:
            replays = _replays(args, init, store, [m for m in methods if not m.noise])
            meta["replays"] = [str(p) for p in replays]
            atomic_write_text(meta_path, json.dumps(meta, indent=1))
    if done:
        print(f"{done} episodes in {wall:.0f} s with {args.workers} worker(s): {done / wall:.2f} episodes/s",
              file=sys.stderr)
    md = _report(args, out, meta, replays)
    print(f"report written to {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
