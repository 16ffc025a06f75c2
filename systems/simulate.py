"""Run one simulated human-assisting grasp and print its outcome.

    python -m systems.simulate                       # default object, the scripted closer
    python -m systems.simulate --policy primitive_timed   # the GraspGF primitive with a fixed 'when'
    python -m systems.simulate --object box_000 --seed 3 --html out/grasp.html
    python -m systems.simulate --scenario scenarios/ur10e.yaml --meshcat

The wrist follows a sampled human-like trajectory that ends at a verified grasp of the object
(from ``--grasps``; generated for the object on first use if the file lacks it), the finger policy
closes the hand, then the paper's lift test decides success. Policies: ``primitive`` (the GraspGF
score network alone, a^p as the action every tick, from ``--checkpoint``: the paper's "w/o RL"),
``primitive_timed`` (a^p over the last 25 ticks only: GraspGF's "how" with a fixed "when"),
``scripted`` (straight-line close to the grasp's joints over the last 25 ticks: a privileged
baseline), ``residual`` / ``ppo`` / ``ppo_goal`` / ``ilad`` / ``no_scale`` / ``no_residual`` (policies trained
by ``python -m graspgf_drake.residual.train``, from ``--residual-checkpoint``, default the committed
one named in ``graspgf_drake.model_paths.LEARNED_CHECKPOINTS``, each on the primitive it was trained
on; ``residual`` is GraspGF's full method; ``residual_timed`` runs the full method's actor with
``primitive_timed``'s "when", its action 0 before tick 25), ``auto`` (the default: ``scripted``). ``auto`` will pick
the residual policy once a trained one beats the privileged closer; today none does (docs/results.md,
the accurate configuration, 80 episodes per split: residual 31.2 / 20.0 %, primitive_timed 31.2 /
31.2 %, scripted 75.0 / 67.5 %; on the demo object, seeds 0-2, the residual lifted it in 0, the time-gated
primitive in 1, the scripted closer in 3), so the demo shows the simulated grasp and lift with the scripted
closer and names it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from graspgf_drake.grasps import dataset as dsio
from systems.policies import POLICIES

REPO = Path(__file__).resolve().parents[1]
DEFAULT_GRASPS = REPO / "data" / "grasps" / "demo.npz"
DEFAULT_OBJECT = "cylinder_002"  # 5 x 8 cm, 74 g: easy, and stands up well


def ensure_grasps(path: Path, name: str, cache_dir: Path) -> dsio.GraspDataset:
    """Load the grasp file, synthesising and verifying grasps of ``name`` first if it has none."""
    ds = dsio.load(path) if path.exists() else None
    if ds is None or len(ds.grasps_of(name)) == 0:
        from graspgf_drake.grasps.synthesize import SynthesisSettings, run
        print(f"no verified grasp of {name} in {path}: synthesising (about a minute)...", file=sys.stderr)
        run([name], path, cache_dir, SynthesisSettings(candidates=24, iterations=250, verify_max=8, keep=3))
        ds = dsio.load(path)
        if len(ds.grasps_of(name)) == 0:
            raise SystemExit(f"no candidate grasp of {name} passed the lift test; try another --object")
    return ds


def make_policy(kind: str, checkpoint: Path, task, residual_checkpoint: Path | None = None):
    from systems.policies import make_policy as make
    if kind == "auto":  # the privileged closer until a trained residual beats it (see the module docstring)
        kind = "scripted"
    return kind, make(kind, checkpoint, task=task, residual_checkpoint=residual_checkpoint)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", type=Path, default=None, help="scenario YAML (default: floating wrist)")
    ap.add_argument("--object", default=DEFAULT_OBJECT, help=f"object name (default {DEFAULT_OBJECT})")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (trajectory, placement, grasp)")
    ap.add_argument("--grasps", type=Path, default=DEFAULT_GRASPS, help="grasp data set .npz")
    ap.add_argument("--policy", choices=("auto",) + POLICIES,
                    default="auto", help="residual / ppo / ppo_goal / ilad / no_scale / no_residual: a policy trained by "
                    "graspgf_drake.residual.train; residual_timed: the full method's actor with its action 0 before "
                    "tick 25 (primitive_timed's gate; a checkpoint trained with --start-step runs gated as residual)")
    ap.add_argument("--residual-checkpoint", type=Path, default=None,
                    help="trained policy for a learned --policy (default: its committed one, "
                         "graspgf_drake.model_paths.LEARNED_CHECKPOINTS)")
    ap.add_argument("--checkpoint", type=Path, default=None,
                    help="GraspGF primitive checkpoint (default: checkpoints/graspgf_primitive_1592.pt; a learned "
                         "policy: the primitive.pt it was trained on, beside its checkpoint)")
    ap.add_argument("--patterns", choices=("train", "test"), default="test", help="trajectory pattern split")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    ap.add_argument("--meshcat", action="store_true", help="serve a live Meshcat view on localhost")
    ap.add_argument("--html", type=Path, default=None, help="write a static HTML replay to this path")
    ap.add_argument("--contact-forces", nargs="?", const="hand_object", default="off",
                    choices=("off", "hand_object", "all"),
                    help="draw contact forces in the view: hand-object contacts (the flag alone) or all")
    args = ap.parse_args(argv)

    import dataclasses

    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import load_scenario
    from graspgf_drake.task.sampler import EpisodeSampler
    from systems.episode import GraspEpisode

    scenario = load_scenario(args.scenario)
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    try:
        obj = lib.get(args.object)
    except KeyError as e:
        ap.error(str(e.args[0]))
    ds = ensure_grasps(args.grasps, args.object, args.cache_dir)
    # The demo keeps the object near the table centre (where the camera looks).
    demo_task = dataclasses.replace(scenario.task, xy_range=min(scenario.task.xy_range, 0.1))
    sampler = EpisodeSampler(ds, {args.object: obj}, pattern_split=args.patterns, mix=False, task=demo_task)
    rng = np.random.default_rng(args.seed)
    name, grasp, spec = sampler.sample(rng, args.object)
    try:
        kind, policy = make_policy(args.policy, args.checkpoint, scenario.task, args.residual_checkpoint)
    except FileNotFoundError as e:
        ap.error(str(e))

    meshcat = None
    if args.meshcat or args.html:
        from systems.visualization import MeshcatView, frame_grasp
        meshcat = MeshcatView.create(contact_forces=args.contact_forces)  # localhost only
        frame_grasp(meshcat, spec.object_pose, spec.trajectory,
                    avoid=scenario.arm_base_pose[:3] if scenario.variant == "ur10e" else None)  # the arm
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    episode = GraspEpisode(scenario, obj, policy=policy, meshcat=meshcat)
    if args.html:
        meshcat.StartRecording()
    t0 = time.perf_counter()
    episode.reset(spec)
    result = episode.run()
    wall = time.perf_counter() - t0
    if args.html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        args.html.parent.mkdir(parents=True, exist_ok=True)
        args.html.write_text(meshcat.static_html())
        print(f"replay written to {args.html}", file=sys.stderr)

    print(f"object {name} ({lib.split_of(name)}), grasp #{grasp}, variant {scenario.variant}, policy {kind}")
    print(f"success: {result.success}  (object lifted {100 * result.lift_height:.1f} cm, "
          f"hand-object distance changed {100 * result.distance_change:.1f} cm)")
    print(f"posture: {result.posture:.3f} rad   stability: translation {result.translation_cm:.2f} cm, "
          f"rotation {result.rotation:.4f}")
    print(f"wall time {wall:.2f} s for {episode.context.get_time():.2f} s simulated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
