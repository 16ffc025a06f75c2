"""A short lift test for RL (issue 12): its success decisions vs the paper's full test, and its speed.

    python bench/bench_lift_test.py [--scenario scenarios/floating_wrist_fast.yaml] [--episodes 20]
        [--policies scripted,primitive] [--short "settle_time=0.1,height=0.5,rise_time=1/6" ...]
        [--timing-episodes 4] [--rounds 2] [--seed 0]

Agreement: episodes are sampled from each of datasets/grasps/{train,seen_unseen,unseen_category}.npz
in turn (``--episodes`` per split and policy, ``--objects`` objects per split), the policy runs its
50 ticks, the plant's state is saved, and every lift test (the paper's full one, then each
``--short`` candidate, or the scenario's own ``task.lift``) runs from that same saved state. The table counts, per candidate, the episodes
where both tests succeed, both fail, and where they disagree (short succeeds where full fails: a
false pass; the reverse: a false fail). A plant that diverges during a lift test is that test's fail.

Timing: whole episodes as the RL trainer sees them (gym env reset, 50 agent steps of the scripted
closing action of bench_rollouts.py, the lift test inside the last step), the scenario with the full
lift test vs with each candidate, timed in turn episode by episode (A B C A B C ...) on the same
seeds so machine noise hits all alike; the ratio to the full test is measured in the same run, and
the last step's wall time (the lift test) is given on its own.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

SPLITS = ("train", "seen_unseen", "unseen_category")


def parse_lift(text: str, base):
    """``"settle_time=0.1,height=0.3"`` -> a copy of LiftTest ``base`` with those fields."""
    kw = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, value = item.split("=")
        key = key.strip()
        if key not in {f.name for f in dataclasses.fields(base)}:
            raise SystemExit(f"--short: LiftTest has no field {key!r}")
        kw[key] = type(getattr(base, key))(eval(value, {}))  # noqa: S307 - numbers like 1/30
    return dataclasses.replace(base, **kw)


def lift_seconds(lift, dt: float) -> float:
    from systems.episode import lift_ticks
    return sum(lift_ticks(dt, lift)) * dt


def agreement(scenario, lifts, policy_kinds, episodes, n_objects, cache_dir, seed=0):
    """Per policy and candidate: a list of (full success, candidate success) pairs."""
    from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
    from graspgf_drake.grasps.dataset import load
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.task.sampler import EpisodeSampler
    from systems.episode import GraspEpisode
    from systems.policies import make_policy

    lib = ObjectLibrary(cache_dir=cache_dir)
    out = {k: {name: [] for name in lifts} for k in policy_kinds}
    for kind in policy_kinds:
        policy = make_policy(kind, PRIMITIVE_CHECKPOINT, task=scenario.task)
        for si, split in enumerate(SPLITS):
            ds = load(f"datasets/grasps/{split}.npz")
            names = [str(ds.object_names[i]) for i in np.linspace(0, len(ds.object_names) - 1, n_objects).astype(int)]
            objects = {n: lib.get(n) for n in names}
            sampler = EpisodeSampler(ds, objects, pattern_split="test", mix=False, task=scenario.task)
            rng = np.random.default_rng(1000 * seed + si)
            cache: dict = {}
            for e in range(episodes):
                name, _, spec = sampler.sample(rng, names[e % len(names)])
                if name not in cache:
                    cache = {name: GraspEpisode(scenario, objects[name], policy=policy)}
                ep = cache[name]
                ep.reset(spec)
                try:
                    while ep.ticks < scenario.task.horizon:
                        ep.step()
                except RuntimeError:  # diverged during the grasp: every test fails
                    for lname in lifts:
                        out[kind][lname].append((False, False))
                    continue
                saved = ep.context.Clone()
                res, detail = {}, {}
                for lname, lift in lifts.items():
                    ep.context.SetTimeStateAndParametersFrom(saved)
                    ep.simulator.Initialize()  # as reset() does; AdvanceTo refuses a time moved back
                    try:
                        r = ep.lift_test(lift=lift)
                        res[lname], detail[lname] = bool(r.success), f"({r.lift_height:.2f} m, {r.distance_change:+.3f})"
                    except RuntimeError:
                        res[lname], detail[lname] = False, "(diverged)"
                full = res["full"]
                for lname in lifts:
                    out[kind][lname].append((full, res[lname]))
                print(f"  {kind:9s} {split:15s} {name:28s} " + " ".join(f"{k}={int(v)}{detail[k]}" for k, v in res.items()),
                      flush=True)
    return out


def timing(scenario, lifts, n_episodes, rounds, n_objects, cache_dir):
    """Per lift test: [agent steps, seconds, successes, episodes, seconds in the last step (the lift
    test)], the tests in turn episode by episode (A B C A B C ...) on the same seeds."""
    from bench_rollouts import closing_action
    from graspgf_drake.grasps.dataset import load
    from graspgf_drake.objects import ObjectLibrary
    from systems.grasp_env import GraspEnv

    ds = load("datasets/grasps/train.npz")
    lib = ObjectLibrary(cache_dir=cache_dir)
    objects = {str(n): lib.get(str(n)) for n in ds.object_names[:n_objects]}
    envs = {}
    for lname, lift in lifts.items():
        sc = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, lift=lift))
        envs[lname] = GraspEnv(ds, objects, scenario=sc, pattern_split="test", mix_patterns=False)
        for s in range(n_objects):  # build every object's Diagram before timing
            envs[lname].reset(seed=10_000 + s)
    total = {k: [0, 0.0, 0, 0, 0.0] for k in lifts}
    for seed in [20_000] + list(range(n_episodes * rounds)):  # the first: one untimed warm-up episode
        for k, env in envs.items():
            obs, info = env.reset(seed=int(seed))
            t0 = time.perf_counter()
            for j in range(env.task.horizon):
                t1 = time.perf_counter()
                obs, r, term, trunc, out = env.step(closing_action(info["goal_joints"], obs["joints"], j))
            t2 = time.perf_counter()
            if seed != 20_000:
                tot = total[k]
                tot[0] += env.task.horizon; tot[1] += t2 - t0; tot[2] += bool(out.get("is_success"))
                tot[3] += 1; tot[4] += t2 - t1
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--scenario", default="scenarios/floating_wrist_fast.yaml",
                    help="the plant and task the episodes run on (its own task.lift is the default candidate)")
    ap.add_argument("--full", default="", help="fields overriding the paper's full test (LiftTest()), e.g. 'settle_time=1/3'")
    ap.add_argument("--short", action="append", default=None,
                    help="a candidate: fields overriding the full test, e.g. 'settle_time=0.1,height=0.5,rise_time=1/6' "
                         "(repeatable; default: the scenario's task.lift)")
    ap.add_argument("--policies", default="scripted", help="comma list of systems.policies kinds")
    ap.add_argument("--episodes", type=int, default=20, help="agreement episodes per split and policy")
    ap.add_argument("--objects", type=int, default=6, help="objects per split")
    ap.add_argument("--timing-episodes", type=int, default=4, help="timed episodes per candidate and round (0: skip)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0, help="episode sampling seed of the agreement run")
    ap.add_argument("--cache-dir", default=".cache/objects")
    args = ap.parse_args()
    here = Path(__file__).resolve().parent
    sys.path[:0] = [str(here.parent), str(here)]  # this checkout's packages, then bench_rollouts
    from graspgf_drake.scenario import load_scenario
    from graspgf_drake.task.config import LiftTest

    scenario = load_scenario(args.scenario)
    full = parse_lift(args.full, LiftTest())
    lifts = {"full": full}
    for i, text in enumerate(args.short or []):
        lifts[f"short{i + 1}"] = parse_lift(text, full)
    if not args.short:
        if scenario.task.lift == full:
            raise SystemExit(f"{args.scenario} runs the full lift test: give candidates with --short")
        lifts["scenario"] = scenario.task.lift
    dt = scenario.policy_dt
    print(f"scenario {args.scenario}: plant step {scenario.time_step:.6f} s, policy dt {dt:.4f} s")
    for k, lift in lifts.items():
        print(f"  {k:7s} close {lift.close_time:.3f} s, settle {lift.settle_time:.3f} s, rise {lift.height:.2f} m in "
              f"{lift.rise_time:.3f} s ({lift.rise_profile}), hold {lift.hold_time:.3f} s: {lift_seconds(lift, dt):.3f} s")

    if args.timing_episodes and args.rounds:
        total = timing(scenario, lifts, args.timing_episodes, args.rounds, args.objects, args.cache_dir)
        base = total["full"][0] / total["full"][1]
        horizon_s = scenario.task.horizon * dt
        print(f"\n{'lift test':9s} {'episode sim s':>13s} {'agent steps/s':>14s} {'x full':>8s} {'lift wall s/ep':>15s} "
              f"{'scripted success':>17s}")
        for k, (n, t, w, e, tl) in total.items():
            print(f"{k:9s} {horizon_s + lift_seconds(lifts[k], dt):13.3f} {n / t:14.1f} {n / t / base:8.2f} "
                  f"{tl / max(e, 1):15.3f} {w:>9d}/{e:<7d}")
        print("(lift wall s/ep: the last agent step, which runs the lift test; the ratio of the rest is ~1)")

    if args.episodes:
        kinds = args.policies.split(",")
        res = agreement(scenario, lifts, kinds, args.episodes, args.objects, args.cache_dir, seed=args.seed)
        print(f"\nagreement with the full test ({args.episodes} episodes per split x {len(SPLITS)} splits per policy)")
        print(f"{'policy':10s} {'candidate':9s} {'n':>4s} {'both ok':>8s} {'both fail':>10s} {'false pass':>11s} "
              f"{'false fail':>11s} {'agree':>7s}")
        for kind in kinds + (["all"] if len(kinds) > 1 else []):
            for lname in list(lifts)[1:]:
                pairs = sum((res[k][lname] for k in kinds), []) if kind == "all" else res[kind][lname]
                p = np.array(pairs, dtype=bool).reshape(-1, 2)
                both, none = np.sum(p[:, 0] & p[:, 1]), np.sum(~p[:, 0] & ~p[:, 1])
                fp, ff = np.sum(~p[:, 0] & p[:, 1]), np.sum(p[:, 0] & ~p[:, 1])
                print(f"{kind:10s} {lname:9s} {len(p):4d} {both:8d} {none:10d} {fp:11d} {ff:11d} "
                      f"{(both + none) / max(len(p), 1):7.1%}")


if __name__ == "__main__":
    main()
