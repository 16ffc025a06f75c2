"""Start the residual policy at the *time-gated* primitive instead of at a^p, by behaviour cloning.

    python -m graspgf_drake.residual.warm_start --data datasets/grasps/train.npz \
        --scenario scenarios/floating_wrist_rl_960.yaml --episodes 160 --out out/warm/policy.pt
    python -m graspgf_drake.residual.train --init-actor out/warm/policy.pt --critic-warmup 5000 ...

Why: the residual started at a^p (a^s = 1, a^r = 0) begins at the "w/o RL" row (a^p every tick, ~20 %
here), and 100k PPO steps on this machine did not teach it *when* to follow a^p; a^p over the last 25
ticks only (``primitive_timed``, ~31 %) is better. A policy whose mean reproduces that gate from its
own observation starts PPO from the better point. The teacher is the gate, not a privileged grasp:
the target output is a^s = 1 on the last ``close_steps`` ticks and 0 before, a^r = 0, so the composed
action is a^p there and 0 before (exactly ``primitive_timed``). The network must infer the tick from
what it sees (the wrist history, the object in the wrist frame, the joints that have moved once the
gate opened): nothing time-stamped enters the observation. This is our addition, not the paper's
(which initialises plainly); the resulting actor is an ordinary exported actor (``policy.pt`` with
the primitive beside it), so ``evaluate`` runs it as ``residual`` and ``train --init-actor`` continues it.

Data: ``--episodes`` rollouts on the training objects in the given scenario through the same
:class:`~graspgf_drake.residual.vec_env.ResidualVecEnv` the trainer uses (so the observations are
bit for bit the policy's), executing the teacher's output plus Gaussian noise of ``--noise`` (the
exploration PPO will add, so the states cover what PPO visits; the targets stay the clean gate).
Fit: mean-squared error of the actor's mean output (encoder, actor branch, action layer; the critic
untouched), validated on the last 20 % of the episodes; the std is set to ``--init-std``.

``--ilad``: the same collection and fit with another teacher, for the ILAD baseline
(:mod:`graspgf_drake.residual.demonstrations`): the scripted closer, which knows the target grasp's
J*, demonstrates to the PPO baseline's policy, which does not; the states and actions are also
written to ``demos.npz`` for the cloning term of ``train --baseline ilad``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from graspgf_drake.atomic_file import sha256
from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
from graspgf_drake.residual.demonstrations import save_demos, scripted_output

REPO = Path(__file__).resolve().parents[2]


def teacher_output(ticks: np.ndarray, primitive: np.ndarray, mode: str, horizon: int, close_steps: int) -> np.ndarray:
    """The network output (B, out_dim) whose composed action is a^p on the last ``close_steps`` ticks
    of the episode and 0 before (``primitive_timed``). full: [gate] * 18 + [0] * 18; no_residual:
    [gate] * 18; no_scale (a = a^p + out): -a^p before the gate, 0 after."""
    gate = (np.asarray(ticks) >= horizon - close_steps).astype(float)[:, None]
    n = len(gate)
    if mode == "full":
        return np.concatenate([np.repeat(gate, 18, 1), np.zeros((n, 18))], axis=1)
    if mode == "no_residual":
        return np.repeat(gate, 18, 1)
    if mode == "no_scale":
        return -(1.0 - gate) * np.asarray(primitive, dtype=float)
    raise ValueError(f"mode {mode!r}: the time gate needs a^p (full, no_scale or no_residual)")


def collect(env, episodes: int, close_steps: int, noise: float, rng: np.random.Generator, progress: bool = True):
    """Run the teacher (+ noise) for ``episodes`` episodes on ``env`` (a ResidualVecEnv; in mode ``ilad`` the
    teacher is the scripted closer, whose actions are clipped to (-1, 1) as executed); returns
    (obs (N, obs_dim) float32, target (N, out_dim) float32, episode id (N,), tick (N,), per-episode
    success list)."""
    from tqdm import tqdm
    cfg = env.config
    n_env = env.num_envs
    obs = env.reset()
    ep_id = np.arange(n_env)
    next_id = n_env
    xs, ys, ids, ts, successes = [], [], [], [], []
    bar = tqdm(total=episodes, desc="teacher episodes", unit="ep", disable=not progress)
    while len(successes) < episodes:
        ticks = env.ticks
        if cfg.mode == "ilad":  # the scripted closer: ILAD's demonstrations (residual.demonstrations)
            target = scripted_output(ticks, env.joints, env.goal_joints, cfg.horizon, close_steps, cfg.action_scale)
        else:
            target = teacher_output(ticks, env.primitive_action, cfg.mode, cfg.horizon, close_steps)
        ts.append(ticks)
        xs.append(obs.copy())
        ys.append(target.astype(np.float32))
        ids.append(ep_id.copy())
        act = target + noise * rng.standard_normal(target.shape)
        if not cfg.uses_primitive:
            act = np.clip(act, -1.0, 1.0)  # the action space of the modes without a^p
        obs, _, dones, infos = env.step(act.astype(np.float32))
        for i in np.flatnonzero(dones):
            if len(successes) < episodes:
                successes.append(bool(infos[i].get("is_success", False)))
                bar.update(1)
                bar.set_postfix(success=f"{np.mean(successes):.0%}")
            ep_id[i] = next_id
            next_id += 1
    bar.close()
    x, y, e, t = np.concatenate(xs), np.concatenate(ys), np.concatenate(ids), np.concatenate(ts)
    keep = e < episodes  # the episodes still running when the count was reached are dropped whole
    return x[keep], y[keep], e[keep], t[keep], successes


def mean_outputs(policy, x) -> "torch.Tensor":
    """The actor's mean output (N, out_dim) for the states ``x`` (array or tensor), in chunks, no gradients."""
    import torch
    xx = torch.as_tensor(x)
    return torch.cat([policy.mean_action(xx[s:s + 512]) for s in range(0, len(xx), 512)])


def validation_mask(episode: np.ndarray, val_share: float = 0.2) -> np.ndarray:
    """True for the samples of the last ``val_share`` of the episodes (whole episodes, by id)."""
    eps = np.unique(episode)
    n_val = int(round(val_share * len(eps))) if len(eps) > 1 else 0
    return np.isin(episode, eps[len(eps) - n_val:]) if n_val else np.zeros(len(episode), bool)


def fit(policy, x: np.ndarray, y: np.ndarray, episode: np.ndarray, epochs: int = 15, batch: int = 64,
        lr: float = 1e-3, val_share: float = 0.2, seed: int = 0, progress: bool = True) -> dict:
    """Fit the actor's mean output to ``y`` by MSE (Adam on the encoder, actor branch and action layer;
    the critic's parameters untouched); the last ``val_share`` of the episodes validate. Returns the
    final train / validation MSE and the gate agreement (|mean a^s - target| < 0.5, per tick)."""
    import torch
    from tqdm import tqdm
    val = validation_mask(episode, val_share)
    xt, yt = torch.as_tensor(x[~val]), torch.as_tensor(y[~val])
    xv, yv = torch.as_tensor(x[val]), torch.as_tensor(y[val])
    from graspgf_drake.residual.sb3_policy import is_actor_key
    params = [p for n, p in policy.named_parameters() if is_actor_key(n) and n != "log_std"]  # export's rule
    opt = torch.optim.Adam(params, lr=lr)
    g = torch.Generator().manual_seed(seed)
    policy.train()
    hist = []
    for _ in tqdm(range(epochs), desc="fit", unit="epoch", disable=not progress):
        perm = torch.randperm(len(xt), generator=g)
        tot = 0.0
        for s in range(0, len(xt), batch):
            b = perm[s:s + batch]
            loss = torch.nn.functional.mse_loss(policy.actor_output(xt[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(b)
        hist.append(tot / max(len(xt), 1))
    policy.eval()

    def scores(xx, yy):
        if not len(xx):
            return float("nan"), float("nan")
        m = mean_outputs(policy, xx)
        mse = float(torch.nn.functional.mse_loss(m, yy))
        agree = float(((m[:, :18].mean(1) - yy[:, :18].mean(1)).abs() < 0.5).float().mean())
        return mse, agree
    (tr_mse, tr_agree), (va_mse, va_agree) = scores(xt, yt), scores(xv, yv)
    return {"train_mse": tr_mse, "val_mse": va_mse, "train_gate_agreement": tr_agree, "val_gate_agreement": va_agree,
            "epoch_mse": [round(h, 6) for h in hist], "train_samples": int(len(xt)), "val_samples": int(len(xv))}


def gate_profile(policy, x: np.ndarray, ticks: np.ndarray, horizon: int = 50) -> np.ndarray:
    """(horizon, 3): per tick the 25th, 50th and 75th percentile over the samples of the actor's mean
    a^s (averaged over the 18 joints): the learned "when" (NaN where a tick has no sample)."""
    gate = mean_outputs(policy, x).numpy()[:, :18].mean(1)
    out = np.full((horizon, 3), np.nan)
    for k in range(horizon):
        if (ticks == k).any():
            out[k] = np.percentile(gate[ticks == k], [25, 50, 75])
    return out


def plot_gate(profiles: dict[str, np.ndarray], path: Path, close_steps: int, title: str = "") -> Path:
    """The median (and interquartile band) of mean a^s per tick for each named actor, the teacher's gate
    as a step: where a person sees at once when each policy follows a^p."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for name, prof in profiles.items():
        t = np.arange(len(prof))
        (line,) = ax.plot(t, prof[:, 1], label=name)
        ax.fill_between(t, prof[:, 0], prof[:, 2], color=line.get_color(), alpha=0.2)
    h = len(next(iter(profiles.values())))
    ax.step(np.arange(h), (np.arange(h) >= h - close_steps).astype(float), "k--", where="post", lw=1,
            label=f"teacher (a^p over the last {close_steps} ticks)")
    ax.set_xlabel("tick")
    ax.set_ylabel("mean a^s over the 18 joints")
    ax.set_title(title or "the learned 'when'")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.residual.warm_start", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=REPO / "datasets" / "grasps" / "train.npz", help="training grasps .npz")
    ap.add_argument("--objects", type=int, default=0, help="use only the first N objects (0: all)")
    ap.add_argument("--out", type=Path, required=True, help="the exported actor (e.g. out/warm/policy.pt); "
                    "primitive.pt, warm_start.json and warm_start_gate.png are written beside it (with --profile: "
                    "the folder for gate.png and gate.csv)")
    ap.add_argument("--checkpoint", type=Path, default=PRIMITIVE_CHECKPOINT, help="the GraspGF primitive (score network)")
    ap.add_argument("--scenario", type=Path, default=None, help="scenario YAML (default: floating wrist)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    ap.add_argument("--n-envs", type=int, default=max(1, os.cpu_count() or 1))
    ap.add_argument("--vec", choices=("subproc", "dummy"), default="subproc")
    ap.add_argument("--episodes", type=int, default=160, help="teacher episodes (50 samples each)")
    ap.add_argument("--close-steps", type=int, default=25, help="the gate: a^p over the last K ticks (primitive_timed's)")
    ap.add_argument("--noise", type=float, default=0.3, help="std of the noise added to the executed teacher output")
    ap.add_argument("--network", choices=("cpu", "cpu_blind", "small", "released", "tiny"), default="cpu",
                    help="the actor's network (graspgf_drake.residual.config.NETWORKS; cpu_blind: no points to the actor)")
    ap.add_argument("--no-scale", action="store_true", help="the ablation w/o a^s (a = a^p + a^r)")
    ap.add_argument("--no-residual", action="store_true", help="the ablation w/o a^r (a = a^p * a^s)")
    ap.add_argument("--ilad", action="store_true",
                    help="the ILAD baseline's behaviour cloning instead: the teacher is the scripted closer (J* over "
                         "the last --close-steps ticks), the policy PPO's (no a^p); the states and actions are "
                         "also written to demos.npz beside --out, for train --baseline ilad --demos")
    ap.add_argument("--init-std", type=float, default=0.3, help="the exported policy's exploration std")
    ap.add_argument("--epochs", type=int, default=15)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the fit runs after the rollouts)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--profile", type=Path, nargs="+", default=None, metavar="POLICY_PT",
                    help="no fit: collect --episodes teacher episodes and write gate.png / gate.csv in the folder "
                         "OUT: the mean a^s per tick of each given actor on the teacher's states (e.g. the warm "
                         "start and the PPO run on from it; the env takes the first actor's network)")
    return ap


def load_profiled_actors(paths: list[Path]) -> list[tuple[str, object, object]]:
    """(name, policy, config) of each ``--profile`` actor, checked before the states are collected: each a
    full-method policy (the gate is its a^s), all reading the same observation."""
    from graspgf_drake.residual.sb3_policy import load_actor
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise SystemExit(f"--profile: no such file {missing}")
    actors = []
    for path in paths:
        policy, cfg, meta = load_actor(path)
        if cfg.mode != "full":
            raise SystemExit(f"--profile {path}: a {cfg.mode!r} policy; the gate is a^s of the full method")
        if actors and cfg.obs_dim != actors[0][2].obs_dim:
            raise SystemExit(f"--profile {path}: its observation has {cfg.obs_dim} entries, {paths[0]}'s "
                             f"{actors[0][2].obs_dim}: profile actors of one network together")
        name = f"{path.parent.name}/{path.name} ({int(meta.get('num_timesteps', 0))} steps)"
        name = name if name not in [a[0] for a in actors] else f"{name} #{len(actors) + 1}"  # one column set each
        actors.append((name, policy, cfg))
    return actors


def write_profiles(actors: list[tuple[str, object, object]], x: np.ndarray, ticks: np.ndarray, folder: Path,
                   close_steps: int) -> int:
    """gate.csv (tick, then per actor p25 / median / p75 of mean a^s) and gate.png in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    profiles = {name: gate_profile(policy, x, ticks, cfg.horizon) for name, policy, cfg in actors}
    with open(folder / "gate.csv", "w") as f:
        f.write("tick," + ",".join(f"{n} {q}" for n in profiles for q in ("p25", "median", "p75")) + "\n")
        for k in range(len(next(iter(profiles.values())))):
            f.write(f"{k}," + ",".join(f"{v:.4f}" for p in profiles.values() for v in p[k]) + "\n")
    plot_gate(profiles, folder / "gate.png", close_steps)
    print(f"gate profiles of {len(profiles)} actor(s) on {len(x)} states -> {folder / 'gate.png'}, gate.csv")
    return 0


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not args.data.is_file():
        ap.error(f"--data {args.data} does not exist")
    if not args.checkpoint.is_file():
        ap.error(f"--checkpoint {args.checkpoint} does not exist")
    if args.episodes < 2 or args.epochs < 1 or args.n_envs < 1:
        ap.error("--episodes >= 2, --epochs >= 1 and --n-envs >= 1 expected")
    if not (0 < args.init_std < 10 and math.isfinite(args.init_std)) or not (args.noise >= 0 and math.isfinite(args.noise)):
        ap.error(f"--init-std {args.init_std} in (0, 10) and --noise {args.noise} >= 0 expected")
    if args.no_scale + args.no_residual + args.ilad > 1:
        ap.error("--no-scale, --no-residual and --ilad: give at most one")
    if args.ilad and args.profile:
        ap.error("--profile draws the gate (a^s) of full-method actors; --ilad has none")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch
    torch.set_num_threads(args.threads)
    from graspgf_drake.grasps import dataset as dsio
    from graspgf_drake.residual.config import NETWORKS, ResidualConfig
    from graspgf_drake.residual.sb3_policy import export_actor, make_policy
    from graspgf_drake.residual.train import load_primitive, make_vec_env
    from graspgf_drake.residual.vec_env import ResidualVecEnv

    mode = "no_scale" if args.no_scale else "no_residual" if args.no_residual else "ilad" if args.ilad else "full"
    network = dataclasses.replace(NETWORKS[args.network], log_std_init=math.log(args.init_std))
    config = ResidualConfig(mode=mode, network=network)
    profiled = load_profiled_actors(args.profile) if args.profile else None
    if profiled:
        config = profiled[0][2]  # the states are collected with the observation the actors read
    if not 0 < args.close_steps <= config.horizon:
        ap.error(f"--close-steps {args.close_steps}: expected 1 .. {config.horizon}")
    ds = dsio.load(args.data)
    names = ds.names_with_grasps()
    if args.objects:
        names = names[:args.objects]
    rng = np.random.default_rng(args.seed)
    args.ray_address = None
    t0 = time.time()
    venv = make_vec_env(str(args.data), names, args.n_envs, args, args.seed, "train", False)
    env = ResidualVecEnv(venv, config, load_primitive(args.checkpoint) if config.uses_primitive else None, seed=args.seed)
    try:
        x, y, ep, ticks, successes = collect(env, args.episodes, args.close_steps, args.noise, rng,
                                             not args.no_progress)
    finally:
        env.close()
    t_collect = time.time() - t0
    if args.profile:
        return write_profiles(profiled, x, ticks, args.out, args.close_steps)
    torch.manual_seed(args.seed)
    policy = make_policy(config)
    t1 = time.time()
    scores = fit(policy, x, y, ep, epochs=args.epochs, batch=args.batch_size, lr=args.lr, seed=args.seed,
                 progress=not args.no_progress)
    t_fit = time.time() - t1
    with torch.no_grad():
        policy.log_std.fill_(math.log(args.init_std))
    out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    teacher = (f"scripted closer (straight line to J* over the last {args.close_steps} ticks)" if args.ilad else
               f"primitive_timed (a^p over the last {args.close_steps} ticks)")
    if not config.uses_primitive:  # no a^s: the gate agreement says nothing
        scores = {k: v for k, v in scores.items() if "gate" not in k}
    summary = {"teacher": teacher,
               "episodes": len(successes), "samples": int(len(x)),
               "teacher_success_with_noise": float(np.mean(successes)), "noise": args.noise,
               "data": str(args.data), "objects": len(names), "scenario": str(args.scenario) if args.scenario else None,
               "primitive": str(args.checkpoint),
               "primitive_sha256": sha256(args.checkpoint),
               "epochs": args.epochs, "lr": args.lr, "init_std": args.init_std, "network": args.network,
               "seed": args.seed, "collect_s": round(t_collect, 1), "fit_s": round(t_fit, 1), **scores}
    export_actor(policy, config, out, num_timesteps=0, warm_start=summary)
    prim = out.parent / "primitive.pt"  # the a^p this actor imitates travels with it (primitive_of; ilad: unused)
    if args.checkpoint.resolve() != prim.resolve():
        shutil.copyfile(args.checkpoint, prim)
    demos = save_demos(out.parent / "demos.npz", x, y, ep, ticks, successes, config) if args.ilad else None
    (out.parent / "warm_start.json").write_text(json.dumps({**summary, **({"demos": str(demos)} if demos else {}),
                                                           "argv": sys.argv[1:] if argv is None else argv}, indent=1))
    if args.ilad:
        print(f"ILAD behaviour cloning: {len(successes)} scripted episodes ({np.mean(successes):.0%} success with "
              f"noise {args.noise}), {len(x)} samples in {t_collect:.0f} s; fit {t_fit:.0f} s: val MSE "
              f"{scores['val_mse']:.4f}; -> {out}, {demos}")
        return 0
    val = validation_mask(ep)
    val = val if val.any() else ~val  # too few episodes to hold some out: the profile of the training ones
    plot_gate({"warm start (validation episodes)": gate_profile(policy, x[val], ticks[val], config.horizon)},
              out.parent / "warm_start_gate.png", args.close_steps,
              title=f"warm start: gate agreement {scores['val_gate_agreement']:.1%} on validation episodes")
    print(f"warm start: {len(successes)} teacher episodes ({np.mean(successes):.0%} success with noise "
          f"{args.noise}), {len(x)} samples in {t_collect:.0f} s; fit {t_fit:.0f} s: val MSE {scores['val_mse']:.4f}, "
          f"gate agreement {scores['val_gate_agreement']:.1%} (train {scores['train_gate_agreement']:.1%}); -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
