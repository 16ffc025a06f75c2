"""Figure and numbers for sampled wrist trajectories (the paper's "generated human trajectories").

A sanity view: do sampled episodes look like human reaches (bell-shaped speed, settling near the
end, smooth turn of the wrist)? Demo grasps stand in for the grasp data set so this module needs
nothing but the patterns.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.math import RollPitchYaw, RotationMatrix  # noqa: E402

from . import quaternion as quat  # noqa: E402
from .patterns import POLICY_DT, PatternSet  # noqa: E402
from .sampling import sample_wrist_trajectory  # noqa: E402

# Fingertip centre in rh_wrist: along the fingers (+z), slightly towards the palm side (-y).
_TIPS_IN_WRIST = np.array([0.0, -0.03, 0.14])


def demo_grasp(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A plausible top/side grasp: (final wrist pose (7,), fingertip centre in W (3,))."""
    tips = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.03, 0.08)])
    # Fingers pointing down (roll pi), tilted up to 50 deg towards the user, any yaw.
    rpy = RollPitchYaw(np.pi - rng.uniform(0.0, np.deg2rad(50.0)), rng.uniform(-0.3, 0.3),
                       rng.uniform(-np.pi, np.pi))
    R = RotationMatrix(rpy)
    wrist = tips - R.matrix() @ _TIPS_IN_WRIST
    return np.concatenate([wrist, R.ToQuaternion().wxyz()]), tips


def sample_demo_trajectories(patterns: np.ndarray, rotation_change: np.ndarray, n: int = 12,
                             seed: int = 0, mix: bool = True) -> np.ndarray:
    """(n, ticks, 7) trajectories towards demo grasps."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        final, tips = demo_grasp(rng)
        out.append(sample_wrist_trajectory(rng, final, tips, patterns, rotation_change, mix=mix))
    return np.stack(out)


def trajectory_statistics(trajectories: np.ndarray, dt: float = POLICY_DT) -> dict[str, float]:
    """Peak-speed time (fraction of the episode), time to 90 % of the distance, overshoot (m)."""
    trajectories = np.asarray(trajectories, float)
    steps = trajectories.shape[1] - 1
    pos = trajectories[:, :, :3]
    speed = np.linalg.norm(np.diff(pos, axis=1), axis=2) / dt
    peak = (np.argmax(speed, axis=1) + 0.5) / steps
    total = np.linalg.norm(pos[:, -1] - pos[:, 0], axis=1)
    remaining = np.linalg.norm(pos - pos[:, -1:], axis=2)
    t90 = np.argmax(remaining <= 0.1 * total[:, None], axis=1) * dt
    # Overshoot: how far the wrist passes the final position along the approach direction.
    direction = (pos[:, -1] - pos[:, 0]) / total[:, None]
    along = np.einsum("nkd,nd->nk", pos - pos[:, -1:], direction)
    overshoot = np.clip(along.max(axis=1), 0.0, None)
    return {
        "n": float(len(trajectories)),
        "distance_mean_m": float(total.mean()),
        "peak_speed_mps_mean": float(speed.max(axis=1).mean()),
        "peak_speed_time_mean": float(peak.mean()),
        "peak_speed_time_min": float(peak.min()),
        "peak_speed_time_max": float(peak.max()),
        "time_to_90pct_mean_s": float(t90.mean()),
        "overshoot_mean_mm": float(1e3 * overshoot.mean()),
        "overshoot_max_mm": float(1e3 * overshoot.max()),
    }


def plot_trajectories(trajectories: np.ndarray, out_path, dt: float = POLICY_DT,
                      title: str = "Sampled human-like wrist trajectories") -> Path:
    """PNG with x, y, z, speed, side-view path and remaining wrist rotation vs time."""
    trajectories = np.asarray(trajectories, float)
    if trajectories.ndim != 3 or trajectories.shape[2] != 7:
        raise ValueError(f"trajectories must have shape (n, ticks, 7), got {trajectories.shape}")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    t = np.arange(trajectories.shape[1]) * dt
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for traj in trajectories:
        for a, label in enumerate("xyz"):
            axes[0, a].plot(t, traj[:, a], lw=1.2)
        speed = np.linalg.norm(np.diff(traj[:, :3], axis=0), axis=1) / dt
        axes[1, 0].plot(0.5 * (t[1:] + t[:-1]), speed, lw=1.2)
        axes[1, 1].plot(np.linalg.norm(traj[:, :2] - traj[-1, :2], axis=1), traj[:, 2], lw=1.2)
        axes[1, 1].plot(0.0, traj[-1, 2], "k.", ms=4)
        axes[1, 2].plot(t, np.rad2deg(quat.angle_between(traj[:, 3:], traj[-1, 3:])), lw=1.2)
    for a, label in enumerate("xyz"):
        axes[0, a].set(xlabel="time (s)", ylabel=f"wrist {label} (m)", title=f"{label}(t)")
    axes[1, 0].set(xlabel="time (s)", ylabel="speed (m/s)", title="wrist speed")
    axes[1, 1].set(xlabel="horizontal distance to grasp (m)", ylabel="z (m)", title="side view")
    axes[1, 2].set(xlabel="time (s)", ylabel="angle to final (deg)", title="remaining rotation")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path


def plot_pattern_set(pattern_set: PatternSet, out_path, n: int = 12, seed: int = 0,
                     split: str = "train", mix: bool = True) -> tuple[Path, dict[str, float]]:
    """Sample ``n`` demo trajectories from ``split`` and plot them; returns (path, statistics)."""
    trajs = sample_demo_trajectories(pattern_set.split(split), pattern_set.rotation_change, n, seed,
                                     mix)
    path = plot_trajectories(trajs, out_path,
                             title=f"{n} sampled wrist trajectories ({split} patterns, mix={mix})")
    return path, trajectory_statistics(trajs)
