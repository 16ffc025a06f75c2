"""Evaluates a finger policy on a split: Success, Posture, Stability, as in the paper.

    python -m graspgf_drake.task.evaluate --grasps data/grasps/seen_unseen.npz --policy scripted --episodes 40
    python -m graspgf_drake.task.evaluate --grasps data/grasps/unseen_category.npz --policy primitive \
        --checkpoint checkpoints/graspgf_primitive.pt --no-collision-approach

Episodes follow the paper's evaluation: trajectory patterns of the chosen split without mixing
noise (``--patterns test``), one sampled grasp per episode (a different one per visit of an
object), the same seed giving the same episodes for every policy. ``--no-collision-approach``
switches hand-object collision off during the grasping phase (on again for the lift test), the
paper's "a^p w/o collision" upper reference.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgf_drake.grasps import dataset as dsio


@dataclass
class EvalSummary:
    episodes: int
    success: float
    posture: float
    translation_cm: float
    rotation: float
    posture_std: float
    translation_std: float
    rotation_std: float
    wall_s: float

    def line(self) -> str:
        return (f"success {self.success:.1%} over {self.episodes} episodes; posture {self.posture:.3f}"
                f"+-{self.posture_std:.3f} rad; stability {self.translation_cm:.2f}+-{self.translation_std:.2f} cm, "
                f"{self.rotation:.3f}+-{self.rotation_std:.3f}; {self.wall_s:.0f} s")


def summarise(results: list, wall: float) -> EvalSummary:
    s = np.array([r.success for r in results], float)
    p = np.array([r.posture for r in results])
    t = np.array([r.translation_cm for r in results])
    rot = np.array([r.rotation for r in results])
    return EvalSummary(len(results), float(s.mean()), float(np.nanmean(p)), float(t.mean()), float(rot.mean()),
                       float(np.nanstd(p)), float(t.std()), float(rot.std()), wall)


POLICIES = ("scripted", "primitive", "primitive_timed")


def make_policy(kind: str, checkpoint: Path | None, close_steps: int = 25, horizon: int = 50):
    """``scripted``: straight-line close to J* over the last ``close_steps`` ticks (privileged);
    ``primitive``: a^p every tick (paper's "w/o RL"); ``primitive_timed``: a^p over the last
    ``close_steps`` ticks only (GraspGF's "how" with a fixed "when")."""
    from graspgf_drake.task.scripted import CloseToJoints
    if kind == "scripted":
        return CloseToJoints(close_steps=close_steps, horizon=horizon)
    if kind in ("primitive", "primitive_timed"):
        from systems.graspgf_primitive import GraspGFPrimitivePolicy
        start = horizon - close_steps if kind == "primitive_timed" else 0
        return GraspGFPrimitivePolicy.from_checkpoint(checkpoint, start_step=start)
    raise ValueError(f"unknown policy {kind!r}; expected one of {POLICIES}")


def evaluate(dataset: dsio.GraspDataset, objects: dict, policy, episodes: int, seed: int = 0,
             pattern_split: str = "test", scenario=None, collision_during_approach: bool = True,
             progress: bool = True) -> tuple[EvalSummary, list]:
    from tqdm import tqdm

    from graspgf_drake.scenario import Scenario
    from graspgf_drake.task.episode import GraspEpisode
    from graspgf_drake.task.sampler import EpisodeSampler

    scenario = scenario or Scenario()
    sampler = EpisodeSampler(dataset, objects, pattern_split=pattern_split, mix=False)
    rng = np.random.default_rng(seed)
    cache: dict[str, GraspEpisode] = {}
    results, rows = [], []
    names = sampler.object_names
    t0 = time.perf_counter()
    for k in tqdm(range(episodes), desc="episodes", disable=not progress, file=sys.stderr):
        name = names[k % len(names)]  # every object equally often
        name, g, spec = sampler.sample(rng, name)
        if name not in cache:
            cache = {name: GraspEpisode(scenario, objects[name], policy=policy)}  # one Diagram at a time
        ep = cache[name]
        ep.reset(spec)
        if not collision_during_approach:
            ep.set_hand_object_collision(False)
        while ep.ticks < 50:
            ep.step()
        if not collision_during_approach:
            ep.set_hand_object_collision(True)
        r = ep.lift_test()
        results.append(r)
        rows.append({"object": name, "grasp": int(g), **r.summary()})
    return summarise(results, time.perf_counter() - t0), rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--grasps", type=Path, required=True, help="verified grasp set of the split to evaluate")
    ap.add_argument("--policy", choices=POLICIES, default="scripted")
    ap.add_argument("--checkpoint", type=Path, default=Path("checkpoints/graspgf_primitive.pt"))
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--patterns", choices=("train", "test"), default="test")
    ap.add_argument("--close-steps", type=int, default=25,
                    help="scripted / primitive_timed: act over the last K ticks")
    ap.add_argument("--no-collision-approach", action="store_true",
                    help="hand-object collision off until the lift test (upper reference)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    ap.add_argument("--json", type=Path, default=None, help="write per-episode rows and the summary here")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    prog = ap.prog
    ap.error = lambda message: ap.exit(2, f"{prog}: error: {message} (see --help)\n")  # one line
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes {args.episodes}: must be >= 1")
    if args.close_steps < 0:
        ap.error(f"--close-steps {args.close_steps}: must be >= 0")
    from graspgf_drake.objects import ObjectLibrary

    try:
        ds = dsio.load(args.grasps)
        lib = ObjectLibrary(cache_dir=args.cache_dir)
        known = set(lib.all_names())
        unknown = sorted({str(n) for n in ds.object_names} - known)
        if unknown:
            raise ValueError(f"{args.grasps}: names objects the library in {args.cache_dir} does not have: "
                             f"{', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''}")
        objects = {str(n): lib.get(str(n)) for n in ds.object_names}
        policy = make_policy(args.policy, args.checkpoint, args.close_steps)
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"{prog}: error: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    summary, rows = evaluate(ds, objects, policy, args.episodes, args.seed, args.patterns,
                             collision_during_approach=not args.no_collision_approach)
    print(f"{args.grasps.name} [{args.policy}{', no collision' if args.no_collision_approach else ''}, "
          f"{args.patterns} patterns]: {summary.line()}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"summary": summary.__dict__, "episodes": rows}, indent=1))


if __name__ == "__main__":
    main()
