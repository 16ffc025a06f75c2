"""Pictures to judge a synthesis run by eye: energy curves and a contact sheet of candidate grasps.

matplotlib's Agg backend only (no display here); every function writes one PNG and returns its path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from graspgf_drake.grasps.energy import EnergyWeights  # noqa: E402
from graspgf_drake.grasps.hand_kinematics import HandKinematics  # noqa: E402
from graspgf_drake.grasps.optimizer import HISTORY_TERMS, GraspCandidates  # noqa: E402

#: (name, horizontal axis, vertical axis) of the orthographic views.
VIEWS = (("front (x-z)", 0, 2), ("side (y-z)", 1, 2), ("top (x-y)", 0, 1))


def plot_energy_history(candidates: GraspCandidates, path: str | Path,
                        weights: EnergyWeights = EnergyWeights()) -> Path:
    """Batch-mean weighted energy terms per iteration, log scale (zero terms are left out)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    w = weights.as_dict()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, name in enumerate(HISTORY_TERMS):
        y = candidates.history[:, k] * w.get(name, 1.0)
        if np.any(y > 0):
            label = "total" if name == "total" else f"{w[name]:g} E_{name}"
            ax.plot(np.arange(1, len(y) + 1), np.where(y > 0, y, np.nan), label=label,
                    lw=2.0 if name == "total" else 1.2)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("energy (batch mean)")
    ax.set_title(f"grasp synthesis, {len(candidates.joints)} candidates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_contact_sheet(candidates: GraspCandidates, object_points: np.ndarray, path: str | Path,
                       indices: list[int] | None = None, hand: HandKinematics | None = None,
                       n_show: int = 4) -> Path:
    """Rows = candidates (lowest total energy first unless ``indices``), columns = VIEWS.

    Hand surface samples (grey), the selected contact points (red), object points (blue) and the
    table line (brown), all in the object frame.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    object_points = np.asarray(object_points, dtype=float)
    if object_points.ndim != 2 or object_points.shape[1] != 3:
        raise ValueError(f"object_points must be (N, 3); got {object_points.shape}")
    if indices is None:
        indices = list(np.argsort(candidates.energies["total"])[:n_show])
    hand = hand or HandKinematics(dtype=torch.float64)
    t = dict(dtype=hand.dtype)
    with torch.no_grad():
        state = hand(torch.tensor(candidates.wrist_pos[indices], **t),
                     torch.tensor(candidates.wrist_quat[indices], **t),
                     torch.tensor(candidates.joints[indices], **t))
    surf = state.surface_points.numpy()
    contacts = np.take_along_axis(state.contact_points.numpy(),
                                  candidates.contact_indices[indices][..., None], axis=1)
    fig, axes = plt.subplots(len(indices), len(VIEWS), figsize=(3.2 * len(VIEWS), 3.0 * len(indices)),
                             squeeze=False)
    for r, i in enumerate(indices):
        for c, (name, u, v) in enumerate(VIEWS):
            ax = axes[r, c]
            ax.scatter(object_points[:, u], object_points[:, v], s=2, c="tab:blue", alpha=0.5)
            ax.scatter(surf[r, :, u], surf[r, :, v], s=2, c="0.35", alpha=0.6)
            ax.scatter(contacts[r, :, u], contacts[r, :, v], s=25, c="tab:red", marker="x")
            if v == 2:
                ax.axhline(candidates.table_z, color="saddlebrown", lw=1)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            e = candidates.energies
            ax.set_title(f"#{i} {name}" if c else f"#{i} {name}\nE={e['total'][i]:.2f} dis={e['dis'][i]:.3f} "
                         f"pen={e['pen'][i]:.4f}", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
