"""Stable-Baselines3 callbacks of the residual training: KL-adaptive learning rate, wall-time split
(env vs learner), progress bar, CSV log, periodic checkpoints with RNG state, held-out evaluation, the
best held-out actor, and ILAD's behaviour-cloning steps on demonstrations."""

from __future__ import annotations

import csv
import json
import math
import os
import random
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from graspgf_drake.atomic_file import atomic_write_text


class ConstantLR:
    """A picklable constant schedule (SB3 calls ``lr_schedule(progress_remaining)``)."""

    def __init__(self, value: float):
        self.value = float(value)

    def __call__(self, _progress: float) -> float:
        return self.value


def adapt_lr(lr: float, kl: float, target: float = 0.016, lo: float = 1e-5, hi: float = 1e-2) -> float:
    """The released code's rule: lr / 1.5 if KL > 2 target, lr * 1.5 if KL < target / 2, bounded."""
    if kl > 2.0 * target:
        lr = lr / 1.5
    elif kl < 0.5 * target:
        lr = lr * 1.5
    return float(min(max(lr, lo), hi))


class KLAdaptiveLR(BaseCallback):
    """After each PPO update, adapt the learning rate to the update's approximate KL (read when the
    next rollout ends, before the next update; SB3 applies ``lr_schedule`` at the start of train())."""

    def __init__(self, target: float = 0.016, lo: float = 1e-5, hi: float = 1e-2, hold_until: int = 0):
        super().__init__()
        self.target, self.lo, self.hi = target, lo, hi
        self.hold_until = hold_until  # agent steps of a frozen actor (CriticWarmup): its updates' KL is 0
        self.last_kl = float("nan")

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        kl = self.model.logger.name_to_value.get("train/approx_kl")
        updated_at = self.model.num_timesteps - self.model.n_steps * self.model.n_envs  # the last update's rollout end
        if kl is None or updated_at <= self.hold_until:
            return
        self.last_kl = float(kl)
        lr = adapt_lr(self.model.lr_schedule(1.0), self.last_kl, self.target, self.lo, self.hi)
        self.model.lr_schedule = ConstantLR(lr)
        self.model.learning_rate = lr


def actor_parameters(policy) -> list:
    """The parameters only the actor uses: its branch, ``action_net`` and the log-std (the shared
    PointNet encoder is not among them)."""
    return [*policy.mlp_extractor.actor.parameters(), *policy.action_net.parameters(), policy.log_std]


class CriticWarmup(BaseCallback):
    """Freeze the actor for the first ``steps`` agent steps, so PPO's first updates fit the critic to
    the starting policy (a^p, when initialised at the primitive) instead of moving the policy on the
    advantages of an untrained critic. The shared encoder learns from the critic meanwhile, unless
    ``freeze_encoder``: with the primitive initialisation (``action_net`` weights zero) its change
    leaves the actor's output unchanged; with a trained actor (``--init-actor``, e.g. the warm start
    at the time-gated primitive) it would move the actor (measured: KL 0.004-0.009 per frozen update),
    so there the encoder is frozen too (:func:`actor_reads_encoder`)."""

    def __init__(self, steps: int, freeze_encoder: bool = False):
        super().__init__()
        self.steps = int(steps)
        self.freeze_encoder = bool(freeze_encoder)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:  # before each update: frozen while the rollouts so far are warm-up
        frozen = self.model.num_timesteps <= self.steps
        params = actor_parameters(self.model.policy)
        if self.freeze_encoder:
            params += list(self.model.policy.features_extractor.parameters())
        for p in params:
            p.requires_grad_(not frozen)


def actor_reads_encoder(policy) -> bool:
    """Whether the actor's output depends on the shared encoder (``action_net`` weights not all zero, as
    after training or a warm start; at the primitive initialisation they are zero)."""
    return bool(policy.action_net.weight.detach().abs().max() > 0)


class LearnerThreads(BaseCallback):
    """Torch threads: ``learner`` during PPO's update, ``rollout`` while collecting. During the update
    the rollout workers wait, so their cores could serve the learner; during the rollout the main
    process (a^p for all workers, the policy's forward) shares the cores with the workers and stays
    narrow. Only for an otherwise idle machine: with the cores taken by other work, 2 learner threads
    made the update 8x slower (docs/rollout_speed.md)."""

    def __init__(self, learner: int, rollout: int = 1):
        super().__init__()
        if learner < 1 or rollout < 1:
            raise ValueError(f"LearnerThreads: thread counts must be >= 1, got learner {learner}, rollout {rollout}")
        self.learner, self.rollout = int(learner), int(rollout)
        self.seen: list[int] = []  # torch's thread count at each switch (for tests and logs)

    def _set(self, n: int) -> None:
        torch.set_num_threads(n)
        self.seen.append(torch.get_num_threads())

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._set(self.rollout)

    def _on_rollout_end(self) -> None:  # PPO's train() runs next
        self._set(self.learner)

    def _on_training_end(self) -> None:
        self._set(self.rollout)


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])


def save_checkpoint(model, path: Path, extra: dict) -> None:
    """``path``.zip (SB3: weights, optimizer, lr, timesteps) and ``path``.state.pt (RNG states and
    ``extra``), each written to a temporary name and renamed (a kill leaves the last good pair)."""
    path = Path(path)
    tmp = path.with_name(path.name + "_tmp")
    model.save(tmp)  # writes tmp.zip
    st = dict(extra, rng=rng_state(), num_timesteps=model.num_timesteps)
    torch.save(st, str(tmp) + ".state.pt")
    os.replace(str(tmp) + ".zip", str(path) + ".zip")
    os.replace(str(tmp) + ".state.pt", str(path) + ".state.pt")


def discarded_path(path: Path, iteration: int) -> Path:
    """Where a run resumed at ``iteration`` sets aside what the killed segment wrote after that checkpoint
    (:func:`drop_rows_after`'s rows, :class:`BestActor`'s files): ``<stem>.discarded_after_<iteration><suffix>``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.discarded_after_{iteration}{path.suffix}")


def drop_rows_after(csv_path: Path, iteration: int) -> int:
    """Before a resumed run appends to ``csv_path`` (progress.csv, eval.csv): move the rows of
    iterations after ``iteration`` (the checkpoint it resumes from) to :func:`discarded_path`.
    Those iterations belong to the killed segment and are run again, so left in place they would
    appear twice; so does a row torn by the kill. Returns the number of rows moved; the file is
    rewritten atomically."""
    csv_path = Path(csv_path)
    if not csv_path.exists():
        return 0
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return 0
    header, col = rows[0], rows[0].index("iteration")
    keep, gone = [], []
    for r in filter(None, rows[1:]):
        whole = len(r) == len(header) and r[col].isdigit()  # a kill may tear the last row
        (keep if whole and int(r[col]) <= iteration else gone).append(r)
    if not gone:
        return 0
    with open(discarded_path(csv_path, iteration), "a", newline="") as f:
        w = csv.writer(f)
        if f.tell() == 0:
            w.writerow(header)
        w.writerows(gone)
    tmp = csv_path.with_name(csv_path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        csv.writer(f).writerows([header] + keep)
    os.replace(tmp, csv_path)
    return len(gone)


class BestActor:
    """The actor of the best held-out evaluation so far: ``OUT/best_policy.pt`` (exported like policy.pt)
    with ``OUT/best.json`` (iteration, agent steps, successes / episodes), replaced only when an
    evaluation beats it (a tie keeps the earlier actor). A run's curve can peak before its end (ILAD's
    held-out success peaked at 30-60k of 100k steps as its cloning weight faded), and this keeps that
    actor. Choose it on a validation split (the held-out objects of ``--data``), not on the split you
    report: the maximum of noisy scores on the test split overstates the chosen actor's success."""

    def __init__(self, out: Path, export, resume_iteration: int | None = None):
        out = Path(out)
        self.policy_path, self.json_path = out / "best_policy.pt", out / "best.json"
        self.export = export  # export(path): writes the current actor atomically (sb3_policy.export_actor)
        self.best = None
        if resume_iteration is not None and self.json_path.exists():
            record = json.loads(self.json_path.read_text())
            if record["iteration"] <= resume_iteration:
                self.best = record
            else:  # from the killed segment, which is run again: set aside with its rows
                for path in (self.json_path, self.policy_path):
                    if path.exists():
                        os.replace(path, discarded_path(path, resume_iteration))

    def update(self, iteration: int, timesteps: int, successes: int, episodes: int) -> bool:
        """Export the current actor if its held-out success beats the best; True when it did."""
        success = successes / max(episodes, 1)
        if self.best is not None and success <= self.best["success"]:
            return False
        self.export(self.policy_path)
        self.best = {"iteration": int(iteration), "timesteps": int(timesteps), "successes": int(successes),
                     "episodes": int(episodes), "success": success}
        atomic_write_text(self.json_path, json.dumps(self.best, indent=1))
        return True


class TrainingMonitor(BaseCallback):
    """Per PPO iteration: the time split, episode outcomes (and how many ended with a diverged plant), a
    CSV row, the progress bar, checkpoints every ``checkpoint_every`` iterations, and
    ``evaluate(iteration)`` every ``eval_every``."""

    def __init__(self, out: Path, total_timesteps: int, checkpoint_every: int = 10, eval_every: int = 0,
                 evaluate=None, state_extra=None, progress: bool = True, kl_cb: KLAdaptiveLR | None = None,
                 start_iteration: int = 0, window: int = 50):
        super().__init__()
        self.out = Path(out)
        self.total = total_timesteps
        self.checkpoint_every, self.eval_every = checkpoint_every, eval_every
        self.evaluate = evaluate
        self.state_extra = state_extra or (lambda: {})
        self.progress = progress
        self.kl_cb = kl_cb
        self.iteration = start_iteration
        self.recent = deque(maxlen=window)
        self.t_env = self.t_learn = self.t_other = 0.0
        self.iter_success: list[bool] = []
        self.iter_reward: list[float] = []
        self.iter_diverged: list[str] = []  # the env's simulation_failed messages of this iteration
        self._ep_reward = None

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()
        self._t_rollout_start = self.t0
        self._t_rollout_end = None
        self._steps0 = self.model.num_timesteps
        self.csv_path = self.out / "progress.csv"
        new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        # a run begun before the "diverged" column existed keeps its header on resume (no column then)
        if not new:
            with open(self.csv_path, newline="") as f:
                header = f.readline().strip().split(",")
        self._diverged_column = new or "diverged" in header
        self._csv = open(self.csv_path, "a", newline="")
        self._w = csv.writer(self._csv)
        if new:
            self._w.writerow(["iteration", "timesteps", "wall_s", "env_s", "learn_s", "other_s", "episodes", "success",
                              "success_recent", "ep_reward", "lr", "approx_kl", "value_loss", "policy_loss",
                              "clip_fraction", "std", "steps_per_s", "diverged"])
        self._bar = None
        if self.progress:
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, initial=self.model.num_timesteps, unit="step", dynamic_ncols=True)
        self._ep_reward = np.zeros(self.training_env.num_envs)
        if self.eval_every and self.evaluate is not None and self.iteration == 0:
            t = time.perf_counter()
            self.evaluate(0)  # the initial policy: with the residual initialised at a^p, the primitive itself
            self.t_other += time.perf_counter() - t
            self._t_rollout_start = time.perf_counter()

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self._t_rollout_end is not None:
            self.t_learn += now - self._t_rollout_end
            self._row()
            self._t_rollout_end = None
        after = time.perf_counter()
        self.t_other += after - now  # evaluation and checkpoints
        self._t_rollout_start = after

    def _on_step(self) -> bool:
        self._ep_reward += self.locals["rewards"]
        for i, (done, info) in enumerate(zip(self.locals["dones"], self.locals["infos"])):
            if done:
                if "simulation_failed" in info:  # the env ended it as a failure: counted and shown
                    self.iter_diverged.append(str(info["simulation_failed"]))
                s = bool(info.get("is_success", False))
                self.recent.append(s)
                self.iter_success.append(s)
                self.iter_reward.append(float(self._ep_reward[i]))
                self._ep_reward[i] = 0.0
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self.t_env += now - self._t_rollout_start
        self._t_rollout_end = now

    def _row(self) -> None:
        """One CSV row for the iteration whose update just finished (called at the next rollout start
        and at the end of training)."""
        self.iteration += 1
        v = self.model.logger.name_to_value
        wall = time.perf_counter() - self.t0
        sps = (self.model.num_timesteps - self._steps0) / max(wall, 1e-9)
        std = float(torch.exp(self.model.policy.log_std.detach()).mean()) if hasattr(self.model.policy, "log_std") else float("nan")
        succ = float(np.mean(self.iter_success)) if self.iter_success else float("nan")
        recent = float(np.mean(self.recent)) if self.recent else float("nan")
        self._w.writerow([self.iteration, self.model.num_timesteps, f"{wall:.2f}", f"{self.t_env:.2f}",
                          f"{self.t_learn:.2f}", f"{self.t_other:.2f}", len(self.iter_success), succ, recent,
                          float(np.mean(self.iter_reward)) if self.iter_reward else float("nan"),
                          self.model.lr_schedule(1.0), v.get("train/approx_kl", float("nan")),
                          v.get("train/value_loss", float("nan")), v.get("train/policy_gradient_loss", float("nan")),
                          v.get("train/clip_fraction", float("nan")), std, f"{sps:.2f}"]
                         + ([len(self.iter_diverged)] if self._diverged_column else []))
        self._csv.flush()
        if self.iter_diverged:
            print(f"iteration {self.iteration}: {len(self.iter_diverged)} episode(s) ended as failures with a diverged "
                  f"plant, e.g. {self.iter_diverged[0]}", file=sys.stderr, flush=True)
        self.iter_success, self.iter_reward, self.iter_diverged = [], [], []
        if self._bar is not None:
            self._bar.set_postfix(it=self.iteration, success=f"{recent:.2f}", steps_s=f"{sps:.1f}",
                                  learn=f"{self.t_learn / max(self.t_env + self.t_learn + self.t_other, 1e-9):.0%}", lr=f"{self.model.lr_schedule(1.0):.1e}")
        if self.eval_every and self.evaluate is not None and self.iteration % self.eval_every == 0:
            self.evaluate(self.iteration)
        if self.checkpoint_every and self.iteration % self.checkpoint_every == 0:
            self.checkpoint()

    def checkpoint(self) -> None:
        save_checkpoint(self.model, self.out / "last", dict(self.state_extra(), iteration=self.iteration,
                                                            t_env=self.t_env, t_learn=self.t_learn,
                                                            t_other=self.t_other))

    def _on_training_end(self) -> None:
        if self._t_rollout_end is not None:
            self.t_learn += time.perf_counter() - self._t_rollout_end
            self._t_rollout_end = None
            self._row()
        self.checkpoint()
        self._csv.close()
        if self._bar is not None:
            self._bar.close()


class DemoBC(BaseCallback):
    """Behaviour-cloning steps after every PPO update (DAPG's augmentation, as ILAD learns): before each
    rollout, ``minibatches`` Adam steps of ``weight * decay ** k * MSE(mean action, demonstrated action)``
    on random demonstration minibatches, k = the PPO updates since the first past ``start_after`` agent
    steps (the critic warm-up), with PPO's own optimizer and learning rate and its gradient-norm clip. The
    weight depends only on the agent steps, so a resumed run continues the same schedule. One row per
    iteration in ``log_path`` (CSV): iteration, agent steps, weight, the mean cloning MSE."""

    def __init__(self, obs: np.ndarray, action: np.ndarray, weight: float, decay: float, batch_size: int,
                 minibatches: int, samples_per_iteration: int, start_after: int = 0, log_path: Path | None = None,
                 seed: int = 0, max_grad_norm: float = 1.0, min_weight: float = 1e-3):
        super().__init__()
        if not (weight >= 0 and math.isfinite(weight)) or not 0 < decay <= 1:
            raise ValueError(f"behaviour-cloning weight {weight} >= 0 and decay {decay} in (0, 1] expected")
        self.obs, self.action = torch.as_tensor(obs), torch.as_tensor(action)
        self.weight, self.decay, self.batch_size = float(weight), float(decay), int(batch_size)
        self.minibatches, self.per_iteration = int(minibatches), max(1, int(samples_per_iteration))
        self.start_after, self.log_path = int(start_after), log_path
        self.max_grad_norm, self.min_weight = float(max_grad_norm), float(min_weight)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.history: list[tuple[int, int, float, float]] = []

    def current_weight(self, num_timesteps: int) -> float:
        """The weight after the update that ended at ``num_timesteps``: 0 until the first update past
        the warm-up (CriticWarmup freezes the actor up to and including ``start_after``), then
        ``weight``, ``weight * decay``, ..."""
        if num_timesteps <= self.start_after:
            return 0.0
        return self.weight * self.decay ** ((num_timesteps - self.start_after - 1) // self.per_iteration)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:  # after PPO's update (and before the first rollout)
        steps = int(self.model.num_timesteps)
        w = self.current_weight(steps)
        policy = self.model.policy
        if w < self.min_weight or not all(p.requires_grad for p in policy.action_net.parameters()):
            return  # nothing to clone yet, or the actor frozen (critic warm-up)
        policy.set_training_mode(True)
        losses = []
        for _ in range(self.minibatches):
            b = torch.randint(len(self.obs), (self.batch_size,), generator=self.generator)
            mse = torch.nn.functional.mse_loss(policy.actor_output(self.obs[b]), self.action[b])
            policy.optimizer.zero_grad()
            (w * mse).backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
            policy.optimizer.step()
            losses.append(float(mse.detach()))
        policy.set_training_mode(False)
        row = (steps // self.per_iteration, steps, w, float(np.mean(losses)))
        self.history.append(row)
        if self.log_path is not None:
            new = not Path(self.log_path).exists()
            with open(self.log_path, "a") as f:
                if new:
                    f.write("iteration,timesteps,bc_weight,bc_mse\n")
                f.write(f"{row[0]},{row[1]},{row[2]:.5f},{row[3]:.6f}\n")
