"""Train the GraspGF residual policy (or a learned baseline) by PPO on the task env.

    python -m graspgf_drake.residual.train --data datasets/grasps/train.npz --out out/residual
    python -m graspgf_drake.residual.train --out out/residual --resume          # after a kill
    python -m graspgf_drake.residual.train --init-actor checkpoints/residual/ppo_goal.pt --out out/more
                 # on from a committed actor on a fresh clone (no last.zip there): a new critic and optimizer
    python -m graspgf_drake.residual.train --init-actor checkpoints/residual_warm/policy.pt --critic-warmup 10000 \
                 --lr 3e-5 --out out/warm    # from the warm start at the time-gated primitive (residual.warm_start)
    python -m graspgf_drake.residual.train --baseline ppo --out out/ppo         # PPO from scratch
    python -m graspgf_drake.residual.train --no-scale --out out/no_scale        # ablation w/o a^s
    python -m graspgf_drake.residual.warm_start --ilad --out out/ilad_bc/policy.pt   # ILAD: clone the scripted closer
    python -m graspgf_drake.residual.train --baseline ilad --init-actor out/ilad_bc/policy.pt --out out/ilad
                 # then PPO with a decaying cloning term on the demos.npz beside the actor (or --demos)

Rollouts run in ``--n-envs`` subprocess workers (SB3 SubprocVecEnv of systems.grasp_env.GraspEnv);
the main process computes a^p for all workers in one batched call, the reward and the policy's
observation (graspgf_drake.residual.vec_env). PPO (Stable-Baselines3) with the paper's settings:
n_steps 50 (one episode per env per iteration), 2 epochs, minibatch 64, gamma 0.99, GAE 0.95, clip
0.2, value coefficient 2, entropy 0, grad-norm clip 1, advantage normalisation, lr 3e-4 adapted to
a KL target of 0.016 after every update.

Held-out evaluation: ``--eval-data`` (e.g. seen_unseen.npz) or, without it, the last
``--holdout-objects`` objects of ``--data`` kept out of training; test trajectory patterns,
deterministic policy, the same episodes every ``--eval-every`` iterations. Outputs in ``--out``: progress.csv (one row
per iteration: success, time split env / learner / other, lr, KL, ...), eval.csv, success.png,
last.zip + last.state.pt (checkpoint: weights, optimizer, lr, RNG states; every
``--checkpoint-every`` iterations and at the end), policy.pt (the policy alone, for
systems.residual_policy), best_policy.pt + best.json (the actor of the best held-out evaluation: pick it
on held-out objects of ``--data``, not on the split you report). A run killed at any point continues
with ``--resume``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT

REPO = Path(__file__).resolve().parents[2]


class EnvFactory:
    """Picklable: builds one worker's GraspEnv (its own objects) wrapped for the residual trainer."""

    def __init__(self, data: str, names: list[str], cache_dir: str, seed: int, fingertip_distance: bool,
                 pattern_split: str, scenario: str | None, primitive_checkpoint: str | None = None,
                 start_step: int = 0):
        self.data, self.names, self.cache_dir, self.seed = data, names, cache_dir, seed
        self.fingertip_distance, self.pattern_split, self.scenario = fingertip_distance, pattern_split, scenario
        self.primitive_checkpoint, self.start_step = primitive_checkpoint, start_step

    def __call__(self):
        import torch
        torch.set_num_threads(1)
        from graspgf_drake.residual.env_wrappers import HoldUntilWrapper, PrimitiveObsWrapper, TaskInfoWrapper
        from graspgf_drake.scenario import load_scenario
        from systems.grasp_env import make_env_fn
        scenario = load_scenario(Path(self.scenario) if self.scenario else None)
        env = make_env_fn(self.data, self.names, self.cache_dir, self.seed, scenario=scenario,
                          pattern_split=self.pattern_split, max_cached_diagrams=max(8, len(self.names)))()
        env = TaskInfoWrapper(env, fingertip_distance=self.fingertip_distance)
        if self.start_step:
            env = HoldUntilWrapper(env, self.start_step)
        return PrimitiveObsWrapper(env, self.primitive_checkpoint) if self.primitive_checkpoint else env


def split_objects(names: list[str], n: int) -> list[list[str]]:
    """Objects dealt to ``n`` workers (round robin) so that each keeps its Diagrams cached."""
    n = max(1, min(n, len(names)))
    return [names[i::n] for i in range(n)]


def make_vec_env(data: str, names: list[str], n_envs: int, args, seed: int, pattern_split: str, fingertip: bool,
                 primitive_checkpoint: str | None = None, start_step: int = 0):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from systems.vec_envs import checked_subproc_vec_env
    groups = split_objects(names, n_envs)
    fns = [EnvFactory(data, groups[i % len(groups)], str(args.cache_dir), seed + 1000 * i, fingertip, pattern_split,
                      str(args.scenario) if args.scenario else None, primitive_checkpoint, start_step)
           for i in range(n_envs)]
    if args.vec == "ray" or args.ray_address:  # Ray actors (local Ray, or the cluster at --ray-address)
        from systems.vec_envs import make_vec_env as make_backend
        return make_backend(fns, backend="ray", ray_address=args.ray_address)
    if args.vec == "dummy" or n_envs == 1:
        return DummyVecEnv(fns)
    return checked_subproc_vec_env(fns, start_method="forkserver")  # a worker that dies stops the run, not hangs it


def residual_config(args):
    from graspgf_drake.residual.config import NETWORKS, ResidualConfig, RewardConfig
    mode = args.baseline or ("no_scale" if args.no_scale else "no_residual" if args.no_residual else "full")
    network = NETWORKS[args.network]
    if args.init_std is not None:
        if not (0 < args.init_std < 10) or not math.isfinite(args.init_std):
            raise SystemExit(f"--init-std {args.init_std}: expected a standard deviation in (0, 10)")
        network = dataclasses.replace(network, log_std_init=math.log(args.init_std))
    try:
        return ResidualConfig(mode=mode, network=network, reward=RewardConfig(sim=args.reward_sim),
                              init_at_primitive=not args.plain_init, start_step=args.start_step)
    except ValueError as e:
        raise SystemExit(f"--start-step {args.start_step}: {e}") from None


def primitive_checkpoint(given: Path | None, out: Path, resume: bool, init_actor: Path | None) -> Path:
    """The a^p a run learns on: ``--checkpoint`` if given; else, by the rule of
    :func:`systems.residual_policy.primitive_of`, a resumed run's own copy (OUT/primitive.pt) or an
    initial actor's primitive.pt, falling back to the committed default. A residual is learned on one
    a^p, so a resumed or continued run must not silently switch to another."""
    from systems.residual_policy import primitive_of
    if given is not None:
        return given
    if resume:
        return primitive_of(out / "last.zip")
    return primitive_of(init_actor) if init_actor is not None else PRIMITIVE_CHECKPOINT


def load_primitive(path: Path):
    from graspgf_drake.score.checkpoint import load_score_model
    from graspgf_drake.score.primitive import PrimitivePolicy
    model, _ = load_score_model(path, device="cpu")
    return PrimitivePolicy(model, jit=True)


def evaluate_policy(model, venv, episodes: int, seed: int | None = None) -> list[dict]:
    """Run ``episodes`` episodes (rounded up to a multiple of the envs) with the mean action; with
    ``seed``, the same episodes at every call, so a change in the held-out curve is the policy's."""
    out = []
    if seed is not None:
        venv.seed(seed)
    obs = venv.reset()
    per_env = math.ceil(episodes / venv.num_envs)
    counts = np.zeros(venv.num_envs, int)
    while (counts < per_env).any():
        act, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = venv.step(act)
        for i in np.flatnonzero(dones):
            if counts[i] < per_env:
                out.append({"success": bool(infos[i].get("is_success", False)),
                            "lift_height": float(infos[i].get("lift_height", 0.0)),
                            "posture": float(infos[i].get("posture", float("nan"))),
                            "object": infos[i].get("object")})
            counts[i] += 1
    return out


def export_policy(model, config, path: Path) -> None:
    """The actor alone (config + fp16 weights, no critic, no optimizer: ~3 MB for the cpu network)
    for :class:`systems.residual_policy.ResidualPolicy`."""
    from graspgf_drake.residual.sb3_policy import export_actor
    export_actor(model.policy, config, path, num_timesteps=int(model.num_timesteps))


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.residual.train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=REPO / "datasets" / "grasps" / "train.npz", help="training grasps .npz")
    ap.add_argument("--eval-data", type=Path, default=None, help="held-out grasps .npz (default: held-out objects of --data)")
    ap.add_argument("--holdout-objects", type=int, default=6, help="objects of --data kept for evaluation without --eval-data")
    ap.add_argument("--objects", type=int, default=0, help="use only the first N training objects (0: all)")
    ap.add_argument("--out", type=Path, default=Path("out/residual"))
    ap.add_argument("--resume", action="store_true", help="continue from OUT/last.zip (+ last.state.pt)")
    ap.add_argument("--checkpoint", type=Path, default=None,
                    help="GraspGF primitive (score network) checkpoint (default: with --resume OUT/primitive.pt, "
                         f"the run's own; with --init-actor the primitive.pt beside it; else {PRIMITIVE_CHECKPOINT.name})")
    ap.add_argument("--init-actor", type=Path, default=None, metavar="POLICY_PT",
                    help="start from an exported actor (a committed policy.pt, e.g. to continue a run on another "
                         "machine from a fresh clone): its weights, std and config (mode, network, reward); the "
                         "critic and the optimizer start afresh (add --critic-warmup to fit the critic first), "
                         "agent steps count from 0")
    ap.add_argument("--scenario", type=Path, default=None, help="scenario YAML (default: floating wrist)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    ap.add_argument("--n-envs", type=int, default=max(1, os.cpu_count() or 1), help="rollout workers")
    ap.add_argument("--eval-envs", type=int, default=2)
    ap.add_argument("--vec", choices=("subproc", "dummy", "ray"), default="subproc",
                    help="rollout workers: subprocesses, in-process, or Ray actors (a local Ray unless --ray-address)")
    ap.add_argument("--primitive-in", choices=("main", "workers"), default="main",
                    help="where a^p is computed: one batched call in the main process (default) or per worker")
    ap.add_argument("--ray-address", default=None,
                    help="run the rollout workers as Ray actors on this cluster ('auto' or host:port; pip install -e '.[ray]')")
    ap.add_argument("--total-steps", type=int, default=1_000_000, help="agent steps (all envs together)")
    ap.add_argument("--max-minutes", type=float, default=0.0, help="stop (with a checkpoint) after this wall time")
    ap.add_argument("--eval-every", type=int, default=10, help="iterations between held-out evaluations (0: never)")
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--checkpoint-every", type=int, default=5, help="iterations between checkpoints")
    ap.add_argument("--network", choices=("cpu", "cpu_blind", "small", "released", "tiny"), default="cpu",
                    help="cpu: PointNet 3-64-128-256 on 256 points, 512-wide MLPs (default); cpu_blind: cpu with an "
                         "actor that does not see the points (the critic does); small: 3-32-64-128, "
                         "256-wide (~3x cheaper learner); released: 3-64-128-512-1024 on 1024 points (GPU)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--baseline", choices=("ppo", "ppo_goal", "ilad"), default=None,
                      help="ppo: from scratch (fingertip distance + rise + success); ppo_goal: J* as goal input; "
                           "ilad: ppo's policy and reward, learning from --demos too (residual.demonstrations)")
    mode.add_argument("--no-scale", action="store_true", help="ablation w/o a^s: a = a^p + a^r")
    mode.add_argument("--no-residual", action="store_true", help="ablation w/o a^r: a = a^p * a^s")
    ap.add_argument("--plain-init", action="store_true", help="the paper's plain init instead of starting at a^p")
    ap.add_argument("--start-step", type=int, default=0, metavar="TICK",
                    help="a fixed 'when' (ours, not the paper's): the action is 0 before TICK (25: primitive_timed's "
                         "gate), the env plays those ticks itself and the agent decides only the rest; the checkpoint "
                         "keeps it (ResidualConfig.start_step), so every entry point runs the policy gated")
    ap.add_argument("--init-std", type=float, default=None,
                    help="initial exploration std of the Gaussian policy (default 0.8, the released code's); "
                         "a smaller one keeps early episodes near a^p when starting at the primitive")
    ap.add_argument("--critic-warmup", type=int, default=0, metavar="STEPS",
                    help="agent steps during which only the critic learns (the actor frozen, the learning "
                         "rate not adapted): the first updates fit the value of the starting policy")
    ap.add_argument("--reward-sim", choices=("released", "paper"), default="released",
                    help="r_sim normalisation: released (0.1, /(0.05*18)) or paper (0.09, sign)")
    ap.add_argument("--demos", type=Path, default=None,
                    help="ilad: the demonstrations (warm_start --ilad's demos.npz; default: the one beside --init-actor)")
    ap.add_argument("--bc-weight", type=float, default=1.0,
                    help="ilad: the behaviour-cloning MSE's weight at the first update (decays by --bc-decay per update)")
    ap.add_argument("--bc-decay", type=float, default=0.95, help="ilad: the weight's factor per PPO iteration (DAPG's)")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--kl-target", type=float, default=0.016)
    ap.add_argument("--kl-stop", type=float, default=0.0, metavar="KL",
                    help="end an update's epochs early once its KL to the rollout policy passes 1.5 x KL "
                         "(Stable-Baselines3's target_kl; 0: off, the paper's setting)")
    ap.add_argument("--n-steps", type=int, default=50,
                    help="agent steps per env per PPO iteration (50: one episode each; the paper's 100 envs "
                         "give 5 000 samples an update, 2 envs x 50 give 100)")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--n-epochs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads of the main process while rollouts run (a^p, the policy's forward)")
    ap.add_argument("--learner-threads", type=int, default=0, metavar="N",
                    help="torch threads during PPO's update, when the rollout workers wait (0: as --threads); only "
                         "on an otherwise idle machine: with the cores busy, 2 made the update 8x slower")
    ap.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if (args.ray_address or args.vec == "ray") and importlib.util.find_spec("ray") is None:
        ap.error("--vec ray / --ray-address: ray is not installed (pip install -e '.[ray]')")
    if not args.data.exists():
        ap.error(f"--data {args.data} does not exist")
    if not (args.kl_stop >= 0 and math.isfinite(args.kl_stop)):
        ap.error(f"--kl-stop {args.kl_stop}: expected a KL >= 0 (0: off)")
    if args.threads < 1 or args.learner_threads < 0:
        ap.error(f"--threads {args.threads} / --learner-threads {args.learner_threads}: expected >= 1 / >= 0")
    if not (args.bc_weight >= 0 and math.isfinite(args.bc_weight)) or not 0 < args.bc_decay <= 1:
        ap.error(f"--bc-weight {args.bc_weight} >= 0 and --bc-decay {args.bc_decay} in (0, 1] expected")
    if args.n_steps < 1 or args.n_steps * args.n_envs < 2:
        ap.error(f"--n-steps {args.n_steps} with --n-envs {args.n_envs}: PPO needs at least 2 samples an update")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch
    torch.set_num_threads(args.threads)
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from graspgf_drake.grasps import dataset as dsio
    from graspgf_drake.residual.callbacks import (BestActor, ConstantLR, CriticWarmup, KLAdaptiveLR, LearnerThreads,
                                                  TrainingMonitor, actor_reads_encoder, set_rng_state)
    from graspgf_drake.residual.config import ResidualConfig
    from graspgf_drake.evaluation.stats import wilson_interval
    from graspgf_drake.residual.plots import plot_curves
    from graspgf_drake.residual.sb3_policy import ResidualActorCriticPolicy
    from graspgf_drake.residual.vec_env import ResidualVecEnv

    out = args.out
    if args.init_actor is not None and args.resume:
        ap.error("--init-actor starts a new run from an actor; --resume continues OUT's run: give one")
    if args.init_actor is not None and not args.init_actor.is_file():
        ap.error(f"--init-actor {args.init_actor}: no such file")
    args.checkpoint = primitive_checkpoint(args.checkpoint, out, args.resume, args.init_actor)
    out.mkdir(parents=True, exist_ok=True)
    state = None
    init_actor = None
    if args.resume:
        if not (out / "last.zip").exists():
            ap.error(f"--resume: no checkpoint {out / 'last.zip'}")
        state = torch.load(out / "last.state.pt", weights_only=False)
        config = ResidualConfig.from_dict(state["config"])
        run_args = state["args"]
        own = {"data": Path, "eval_data": Path, "holdout_objects": int, "objects": int, "seed": int, "network": str}
        for k, kind in own.items():  # the run's own, whether or not this command line repeats them
            setattr(args, k, kind(run_args[k]) if run_args[k] is not None else None)
    elif args.init_actor is not None:
        from graspgf_drake.residual.sb3_policy import load_actor
        try:
            actor, config, actor_meta = load_actor(args.init_actor)
        except Exception as e:  # noqa: BLE001 - a wrong or damaged file: one line, not a traceback
            ap.error(f"--init-actor {args.init_actor}: cannot be read as an exported actor ({type(e).__name__}: {e})")
        asked = residual_config(args)
        if (args.baseline or args.no_scale or args.no_residual) and asked.mode != config.mode:
            ap.error(f"--init-actor {args.init_actor} holds a {config.mode!r} policy, not {asked.mode!r}")
        config = dataclasses.replace(config, start_step=asked.start_step)  # this run's gate, not the actor's
        from graspgf_drake.atomic_file import sha256
        init_actor = {"path": str(args.init_actor), "sha256": sha256(args.init_actor),
                      "num_timesteps": int(actor_meta.get("num_timesteps", 0))}
    else:
        config = residual_config(args)
    ds = dsio.load(args.data)
    names = ds.names_with_grasps()
    if args.eval_data is None and args.holdout_objects > 0 and len(names) > args.holdout_objects:
        train_names, eval_names, eval_data = names[:-args.holdout_objects], names[-args.holdout_objects:], args.data
    else:
        train_names, eval_data = names, args.eval_data
        eval_names = [str(n) for n in dsio.load(eval_data).object_names] if eval_data else []
    if args.objects:
        train_names = train_names[:args.objects]
    it0 = state["iteration"] if state else 0
    if state:  # the killed segment's iterations after the checkpoint run again: their old rows go aside
        from graspgf_drake.residual.callbacks import discarded_path, drop_rows_after
        for name in ("progress.csv", "eval.csv"):
            if n := drop_rows_after(out / name, it0):
                print(f"resume at iteration {it0}: {n} later row(s) of {name} moved to "
                      f"{discarded_path(out / name, it0).name} (those iterations run again)")
    seed = args.seed + 7919 * it0  # a resumed run draws new episodes, reproducibly
    in_workers = config.uses_primitive and args.primitive_in == "workers"
    primitive = load_primitive(args.checkpoint) if config.uses_primitive and not in_workers else None
    worker_ckpt = str(args.checkpoint) if in_workers else None
    fingertip = config.fingertip_reward
    demos = None
    if config.mode == "ilad":
        from graspgf_drake.residual.demonstrations import load_demos
        saved = state["args"].get("demos") if state else None  # a resumed run's own
        path = args.demos or (args.init_actor.with_name("demos.npz") if args.init_actor else None) or (
            Path(saved) if saved else None)
        if path is None or not path.is_file():
            ap.error("--baseline ilad needs --demos (python -m graspgf_drake.residual.warm_start --ilad writes them)")
        try:
            demos = load_demos(path, config)
        except ValueError as e:
            ap.error(str(e))
        args.demos = path
        print(f"ilad: {len(demos[0])} demonstrated states from {path}")
    elif args.demos is not None:
        ap.error(f"--demos is for --baseline ilad; this run is {config.mode!r}")
    venv = make_vec_env(str(args.data), train_names, args.n_envs, args, seed, "train", fingertip, worker_ckpt,
                        config.start_step)
    env = VecMonitor(ResidualVecEnv(venv, config, primitive, seed=seed))
    eval_env = None
    if args.eval_every and eval_names:
        ev = make_vec_env(str(eval_data), eval_names, min(args.eval_envs, len(eval_names)), args, seed + 555,
                          "test", fingertip, worker_ckpt, config.start_step)
        eval_env = ResidualVecEnv(ev, config, primitive, seed=seed + 555)

    if state:
        model = PPO.load(out / "last.zip", env=env, device="cpu")
        model.target_kl = args.kl_stop or None
        set_rng_state(state["rng"])
        env.venv.rng.bit_generator.state = state["vec_rng"]
    else:
        model = PPO(ResidualActorCriticPolicy, env, learning_rate=ConstantLR(args.lr), n_steps=args.n_steps,
                    batch_size=args.batch_size, n_epochs=args.n_epochs, gamma=0.99, gae_lambda=0.95, clip_range=0.2,
                    ent_coef=0.0, vf_coef=2.0, max_grad_norm=1.0, normalize_advantage=True, seed=args.seed,
                    target_kl=args.kl_stop or None,
                    device="cpu", verbose=0, policy_kwargs={"residual_config": config})
        if init_actor is not None:  # the actor's weights and std; the critic keeps its fresh init
            from graspgf_drake.residual.sb3_policy import copy_actor
            copy_actor(actor, model.policy)
            print(f"--init-actor: the actor of {args.init_actor} ({init_actor['num_timesteps']} agent steps), "
                  "a fresh critic and optimizer")
    kl = KLAdaptiveLR(target=args.kl_target, hold_until=args.critic_warmup)
    eval_csv = out / "eval.csv"
    best = BestActor(out, lambda path: export_policy(model, config, path), resume_iteration=it0 if state else None)

    def evaluate(iteration: int) -> None:
        res = evaluate_policy(model, eval_env, args.eval_episodes, seed=args.seed + 555)  # same episodes each time
        k, n = sum(r["success"] for r in res), len(res)
        lo, hi = wilson_interval(k, n)
        new = not eval_csv.exists()
        with open(eval_csv, "a") as f:
            if new:
                f.write("iteration,timesteps,split,episodes,successes,success,ci_lo,ci_hi,mean_rise\n")
            f.write(f"{iteration},{model.num_timesteps},heldout,{n},{k},{k / max(n, 1):.3f},{lo:.3f},{hi:.3f},"
                    f"{np.mean([r['lift_height'] for r in res]):.4f}\n")
        if best.update(iteration, model.num_timesteps, k, n) and iteration:
            print(f"held-out {k} / {n} at iteration {iteration}: the best so far -> {best.policy_path}")
        plot_curves(out, title=f"{config.mode} ({args.network})")

    def state_extra() -> dict:
        export_policy(model, config, out / "policy.pt")
        if config.uses_primitive and not (out / "primitive.pt").exists():
            # the a^p this residual learns on travels with it (systems.residual_policy.primitive_of)
            import shutil
            shutil.copyfile(args.checkpoint, out / "primitive.pt")
        plot_curves(out, title=f"{config.mode} ({args.network})")
        return {"config": config.to_dict(), "args": {k: (str(v) if isinstance(v, Path) else v)
                                                      for k, v in vars(args).items()},
                "vec_rng": env.venv.rng.bit_generator.state}

    mon = TrainingMonitor(out, args.total_steps, checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                          evaluate=evaluate if eval_env is not None else None, state_extra=state_extra,
                          progress=not args.no_progress, kl_cb=kl, start_iteration=it0)
    if state:
        mon.t_env, mon.t_learn, mon.t_other = state.get("t_env", 0.0), state.get("t_learn", 0.0), state.get("t_other", 0.0)
    (out / ("run.json" if state is None else f"run_resume_{it0}.json")).write_text(json.dumps({"config": config.to_dict(), "argv": sys.argv[1:] if argv is None else argv,
                                              "train_objects": train_names, "eval_objects": eval_names,
                                              "eval_data": str(eval_data) if eval_data else None,
                                              "primitive": str(args.checkpoint) if config.uses_primitive else None,
                                              "init_actor": init_actor}, indent=1))
    bc = []
    if demos is not None:  # before the monitor: its time counts as the learner's
        from graspgf_drake.residual.callbacks import DemoBC
        per_iteration = args.n_steps * args.n_envs
        bc = [DemoBC(*demos, weight=args.bc_weight, decay=args.bc_decay, batch_size=args.batch_size,
                     minibatches=math.ceil(per_iteration / args.batch_size), samples_per_iteration=per_iteration,
                     start_after=args.critic_warmup, log_path=out / "bc.csv", seed=args.seed)]
    callbacks = [kl, *bc, mon] + ([CriticWarmup(args.critic_warmup, freeze_encoder=actor_reads_encoder(model.policy))]
                             if args.critic_warmup else [])
    if args.learner_threads and args.learner_threads != args.threads:
        callbacks.append(LearnerThreads(args.learner_threads, args.threads))
    if args.max_minutes:
        from stable_baselines3.common.callbacks import BaseCallback
        deadline = time.time() + 60 * args.max_minutes

        class _Deadline(BaseCallback):
            def _on_step(self) -> bool:
                return time.time() < deadline
        callbacks.append(_Deadline())
    remaining = max(0, args.total_steps - model.num_timesteps)
    try:
        model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=state is None,
                    progress_bar=False)
    finally:
        env.close()
        if eval_env is not None:
            eval_env.close()
    wall = mon.t_env + mon.t_learn + mon.t_other
    print(f"done: {model.num_timesteps} agent steps; env {mon.t_env:.0f} s, learner {mon.t_learn:.0f} s "
          f"({mon.t_learn / max(wall, 1e-9):.0%}), other {mon.t_other:.0f} s; out {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
