"""Evaluates a finger policy on a split: Success, Posture, Stability, as in the paper.

One policy, one split, one process, a printed summary. For the paper's tables (several policies,
splits and seeds, all cores, resumable, a Markdown report) use ``python -m graspgf_drake.evaluate``.

    python -m graspgf_drake.task.evaluate --grasps data/grasps/seen_unseen.npz --policy scripted --episodes 40
    python -m graspgf_drake.task.evaluate --grasps data/grasps/unseen_category.npz --policy primitive \
        --checkpoint checkpoints/graspgf_primitive_1592.pt --no-collision-approach
    python -m graspgf_drake.task.evaluate --grasps datasets/grasps/held_out.npz --folder my_meshes [--units mm]

Objects of your own meshes (``folder_...``, from ``synthesize --folder``) need the same ``--folder``
and ``--units`` / ``--scale`` as their synthesis.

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
from pathlib import Path

import numpy as np

from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.task.metrics import EvalSummary, summarise
from systems.policies import POLICIES, make_policy


def evaluate(dataset: dsio.GraspDataset, objects: dict, policy, episodes: int, seed: int = 0,
             pattern_split: str = "test", scenario=None, collision_during_approach: bool = True,
             progress: bool = True) -> tuple[EvalSummary, list]:
    from tqdm import tqdm

    from graspgf_drake.scenario import Scenario
    from graspgf_drake.task.sampler import EpisodeSampler
    from systems.episode import GraspEpisode

    scenario = scenario or Scenario()
    sampler = EpisodeSampler(dataset, objects, pattern_split=pattern_split, mix=False, task=scenario.task)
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
        r = ep.run(collision_during_approach=collision_during_approach)
        results.append(r)
        rows.append({"object": name, "grasp": int(g), **r.summary()})
    return summarise(results, time.perf_counter() - t0), rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--grasps", type=Path, required=True, help="verified grasp set of the split to evaluate")
    ap.add_argument("--policy", choices=POLICIES, default="scripted")
    ap.add_argument("--checkpoint", type=Path, default=PRIMITIVE_CHECKPOINT,
                    help="GraspGF primitive checkpoint (default: the committed one, graspgf_drake.model_paths)")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--patterns", choices=("train", "test"), default="test")
    ap.add_argument("--close-steps", type=int, default=25,
                    help="scripted / primitive_timed: act over the last K ticks")
    ap.add_argument("--no-collision-approach", action="store_true",
                    help="hand-object collision off until the lift test (upper reference)")
    ap.add_argument("--scenario", type=Path, default=None,
                    help="scenario YAML (station + task settings; default: the paper's task, floating wrist)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    from graspgf_drake.objects.cli_options import add_folder_arguments, check_folder_arguments, library_kwargs
    add_folder_arguments(ap, split_name=False, category=False)
    ap.add_argument("--json", type=Path, default=None, help="write per-episode rows and the summary here")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    prog = ap.prog
    ap.error = lambda message: ap.exit(2, f"{prog}: error: {message} (see --help)\n")  # one line
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes {args.episodes}: must be >= 1")
    if args.close_steps < 0:
        ap.error(f"--close-steps {args.close_steps}: must be >= 0")
    check_folder_arguments(ap, args)
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario)
        ds = dsio.load(args.grasps)
        lib = ObjectLibrary(cache_dir=args.cache_dir, **library_kwargs(args))
        known = set(lib.all_names())
        unknown = sorted({str(n) for n in ds.object_names} - known)
        if unknown:
            hint = ("; objects of your own meshes need --folder DIR (as given to synthesize)"
                    if any(n.startswith("folder_") for n in unknown) else "")
            raise ValueError(f"{args.grasps}: names objects the library in {args.cache_dir} does not have: "
                             f"{', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''}{hint}")
        objects = {str(n): lib.get(str(n)) for n in ds.object_names}
        policy = make_policy(args.policy, args.checkpoint, args.close_steps, task=scenario.task)
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"{prog}: error: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    summary, rows = evaluate(ds, objects, policy, args.episodes, args.seed, args.patterns, scenario=scenario,
                             collision_during_approach=not args.no_collision_approach)
    print(f"{args.grasps.name} [{args.policy}{', no collision' if args.no_collision_approach else ''}, "
          f"{args.patterns} patterns]: {summary.line()}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"summary": summary.__dict__, "episodes": rows}, indent=1))


if __name__ == "__main__":
    main()
