"""Fast rollouts (issue 12): agent steps/s of the RL configuration and its outcomes vs the accurate one.

    python bench/bench_rollouts.py --grasps datasets/grasps/train.npz [--episodes 4] [--objects 4]
                                   [--verify 40] [--workers 2]

Configurations (all on the paper's task, docs/paper_fidelity.md):
  accurate   plant step 1/960 s, the wrist pose converted to joint targets in Python every 1/240 s
  cpp-wrist  the same step; the episode's wrist path as a floating-joint trajectory on a C++ source
  step-2ms   cpp-wrist at 1/480 s        step-4ms  cpp-wrist at 1/240 s     step-8ms  at 1/120 s
  step-4ms-nrt  step-4ms with SAP's near-rigid threshold 0.5 (Drake's default: 1.0)
  nrt-240    scenarios/floating_wrist_240_nrt.yaml: accurate at 1/240 s with the threshold 0.5
  step-8ms-nrt  step-8ms with the threshold 0.35
  rl-240     scenarios/floating_wrist_fast_240.yaml: step-4ms with the short lift test (the PPO runs')
  rl-120     scenarios/floating_wrist_fast_120.yaml: rl-240 at 1/120 s
Each episode: reset, 50 agent steps of a scripted closing action through the gym env (observation
built), then the lift test inside the last step. Configurations are timed in turn, A B C ... A B C,
so machine noise hits all of them alike; the ratio to ``accurate`` is measured in the same run.
``--random K`` runs K episodes of random actions uniform in [-1, 1] (PPO's early exploration) through
the gym env in every configuration: how many end with a diverged plant (the env's
``simulation_failed``), and the agent steps/s. ``--verify N`` lift-tests N grasps of the file (or of ``--verify-from`` files, split evenly) in every configuration (pass rate, and how many
grasps verified in the accurate one also pass in each other: the transfer column).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages (worktrees too)
from graspgf_drake import hand_description as hd
from graspgf_drake.evaluation.stats import wilson_interval
from graspgf_drake.task.action import ACTION_SCALE

CONFIGS = {
    "accurate": dict(),
    "cpp-wrist": dict(wrist_playback="joint_trajectory"),
    "step-2ms": dict(wrist_playback="joint_trajectory", time_step=1 / 480, wrist_command_period=1 / 240),
    "step-4ms": dict(wrist_playback="joint_trajectory", time_step=1 / 240, wrist_command_period=1 / 240),
    "step-8ms": dict(wrist_playback="joint_trajectory", time_step=1 / 120, wrist_command_period=1 / 120),
    # step-4ms with SAP's near-rigid threshold 0.5: a^p and scripted outcomes as accurate (docs/rollout_speed.md)
    "step-4ms-nrt": dict(wrist_playback="joint_trajectory", time_step=1 / 240, wrist_command_period=1 / 240,
                         sap_near_rigid_threshold=0.5),
    "nrt-240": "scenarios/floating_wrist_240_nrt.yaml",  # the same, the wrist converted in Python (as measured)
    # step-8ms with the threshold 0.35: a^p and scripted outcomes as accurate (docs/rollout_speed.md)
    "step-8ms-nrt": dict(wrist_playback="joint_trajectory", time_step=1 / 120, wrist_command_period=1 / 120,
                         sap_near_rigid_threshold=0.35),
    "rl-240": "scenarios/floating_wrist_fast_240.yaml",  # the PPO runs' configuration (short lift test)
    "rl-120": "scenarios/floating_wrist_fast_120.yaml",  # the same at 1/120 s (a candidate)
}


def scenario(key):
    """The Scenario of a configuration: keyword overrides of the default, or a scenario file."""
    from graspgf_drake.scenario import Scenario, load_scenario
    spec = CONFIGS[key]
    return load_scenario(Path(__file__).resolve().parents[1] / spec) if isinstance(spec, str) else Scenario(**spec)


def closing_action(goal, joints_normalised, step, horizon=50, close=25):
    """Close towards the goal over the last ``close`` ticks (actions on the measured joints)."""
    if step < horizon - close:
        return np.zeros(18, np.float32)
    q = hd.denormalise_joints(joints_normalised)
    nxt = q + (goal - q) / max(horizon - step, 1)
    return np.clip((nxt - q) / ACTION_SCALE, -1, 1).astype(np.float32)


def episodes(env, seeds):
    steps, wins = 0, 0
    t0 = time.perf_counter()
    for s in seeds:
        obs, info = env.reset(seed=int(s))
        for k in range(env.task.horizon):
            obs, r, term, trunc, out = env.step(closing_action(info["goal_joints"], obs["joints"], k))
            steps += 1
        wins += bool(out.get("is_success"))
    return steps, time.perf_counter() - t0, wins


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--grasps", default="datasets/grasps/train.npz")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per configuration and round")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--verify", type=int, default=0, help="lift-test this many grasps per configuration")
    ap.add_argument("--verify-from", nargs="+", default=None, metavar="NPZ",
                    help="draw the --verify grasps evenly from these files (default: --grasps)")
    ap.add_argument("--verify-csv", default=None, help="write the per-grasp pass table (the transfer table) here")
    ap.add_argument("--random", type=int, default=0, help="random-action episodes per configuration")
    ap.add_argument("--workers", type=int, default=0, help="also time a SubprocVecEnv of N workers (fastest config)")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--cache-dir", default=".cache/objects")
    args = ap.parse_args()
    from graspgf_drake.grasps.dataset import load
    from graspgf_drake.objects import ObjectLibrary
    from systems.grasp_env import GraspEnv

    ds = load(args.grasps)
    names = [str(n) for n in ds.object_names[:args.objects]]
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    objects = {n: lib.get(n) for n in names}
    keys = args.configs.split(",")
    envs = {k: GraspEnv(ds, objects, scenario=scenario(k), pattern_split="test", mix_patterns=False)
            for k in keys}
    for k in keys:  # build every object's Diagram before timing
        for name in names:
            envs[k].reset(seed=10_000, options={"object": name})
    total = {k: [0, 0.0, 0, 0] for k in keys}
    for r in range(args.rounds):
        seeds = np.arange(args.episodes) + 100 * r
        for k in keys:
            n, t, w = episodes(envs[k], seeds)
            total[k][0] += n; total[k][1] += t; total[k][2] += w; total[k][3] += len(seeds)
    if args.episodes and args.rounds:
        base = total[keys[0]][0] / total[keys[0]][1]
        print(f"{'config':10s} {'agent steps/s':>14s} {'x ' + keys[0]:>12s} {'scripted success':>17s}")
        for k in keys:
            n, t, w, e = total[k]
            print(f"{k:10s} {n / t:14.1f} {n / t / base:12.2f} {w:>9d}/{e:<7d}")

    if args.random:
        rand = {k: [0, 0.0, 0, 0] for k in keys}  # steps, seconds, diverged, succeeded
        for i in range(args.random):  # episode by episode, the configurations in turn
            for k in keys:
                env, rng = envs[k], np.random.default_rng(i)
                obs, info = env.reset(seed=1_000 + i)
                t0 = time.perf_counter()
                for _ in range(env.task.horizon):
                    obs, r, term, trunc, out = env.step(rng.uniform(-1, 1, 18).astype(np.float32))
                    rand[k][0] += 1
                    if term:
                        break
                rand[k][1] += time.perf_counter() - t0
                rand[k][2] += "simulation_failed" in out
                rand[k][3] += bool(out.get("is_success"))
        base = rand[keys[0]][0] / rand[keys[0]][1]
        print(f"\n{args.random} random-action episodes per configuration")
        print(f"{'config':10s} {'diverged':>9s} {'agent steps/s':>14s} {'x ' + keys[0]:>12s} {'success':>8s}")
        for k in keys:
            n, t, d, w = rand[k]
            print(f"{k:10s} {d:>4d}/{args.random:<4d} {n / t:14.1f} {n / t / base:12.2f} {w:>4d}/{args.random}")

    if args.workers:
        from stable_baselines3.common.vec_env import SubprocVecEnv
        from systems.grasp_env import make_env_fn
        fast = keys[-1]
        fns = [make_env_fn(args.grasps, names, args.cache_dir, seed=i, scenario=scenario(fast),
                           pattern_split="test", mix_patterns=False) for i in range(args.workers)]
        venv = SubprocVecEnv(fns, start_method="spawn")
        try:
            for name in names:  # every worker builds every object's Diagram before timing, as above
                venv.env_method("reset", seed=10_000, options={"object": name})
            obs = venv.reset()
            steps, t0 = 0, time.perf_counter()
            for _ in range(args.episodes * args.rounds):
                infos = venv.get_attr("info")
                for k in range(50):
                    act = np.stack([closing_action(infos[i]["goal_joints"], obs["joints"][i], k)
                                    for i in range(args.workers)])
                    obs, r, done, infos_step = venv.step(act)
                    steps += args.workers
            vec = steps / (time.perf_counter() - t0)
            print(f"{fast} x{args.workers} workers (SubprocVecEnv): {vec:.1f} agent steps/s "
                  f"({vec / (total[fast][0] / total[fast][1]):.2f}x its single process)")
        finally:
            venv.close()

    if args.verify:
        from systems.grasp_verifier import GraspVerifier
        files = args.verify_from or [args.grasps]
        picks = []  # (file, data set, grasp index): evenly spaced in each file, N split across the files
        for f, n in zip(files, np.diff(np.linspace(0, args.verify, len(files) + 1).astype(int))):
            d = ds if f == args.grasps else load(f)
            picks += [(Path(f).stem, d, int(g)) for g in np.linspace(0, len(d) - 1, n).astype(int)]
        passed, seconds = {}, {}
        for k in keys:
            sc, ok, cache, t0 = scenario(k), [], {}, time.perf_counter()
            for _, d, g in picks:
                name = str(d.object_names[d.object_index[g]])
                if name not in cache:
                    cache = {name: GraspVerifier(lib.get(name), scenario=sc)}
                ok.append(cache[name].verify(d.joints[g], d.wrist_pos[g], d.wrist_quat[g],
                                             rng=np.random.default_rng(g))[0])
            passed[k], seconds[k] = np.array(ok), time.perf_counter() - t0
        ref = passed[keys[0]]
        print(f"\nverification of {len(picks)} grasps of {', '.join(files)}; "
              f"transfer = of those verified in {keys[0]}, how many pass here; reverse = of those it fails, how many pass here")
        for k in keys:
            p = passed[k]
            lo, hi = wilson_interval(int(p.sum()), len(p))
            print(f"{k:10s} pass {p.sum():3d}/{len(p)} ({p.mean():.0%}, 95% [{lo:.0%}, {hi:.0%}])  "
                  f"transfer {np.sum(p & ref)}/{ref.sum()}  reverse {np.sum(p & ~ref)}/{np.sum(~ref)}  "
                  f"{seconds[k] / len(p):.2f} s per grasp")
        for split in dict.fromkeys(sp for sp, _, _ in picks):
            m = np.array([sp == split for sp, _, _ in picks])
            print(f"  {split:16s} " + "  ".join(f"{k} {passed[k][m].sum()}/{m.sum()}" for k in keys))
        if args.verify_csv:
            with open(args.verify_csv, "w") as f:
                f.write("file,grasp,object," + ",".join(keys) + "\n")
                for i, (sp, d, g) in enumerate(picks):
                    f.write(f"{sp},{g},{d.object_names[d.object_index[g]]}," + ",".join(str(int(passed[k][i])) for k in keys) + "\n")
            print(f"per-grasp table: {args.verify_csv}")

if __name__ == "__main__":
    main()
