"""The kinematic probe of PLAN.md (addenda E and L): where a^p's field leads the hand, without physics.

    python docs/results/primitive_capacity/probe.py CHECKPOINT [CHECKPOINT ...] [--grasps 60] [--ticks 40]

For grasps drawn (seed 0) from each committed grasp file, the hand starts open (``hand_description.open_hand``) at
that grasp's own object cloud and wrist pose and follows J <- clip(J + 0.05 a^p, joint limits) for ``--ticks``
ticks (a^p at t = 0.005 unless ``--t``): the task's own step without the plant. Prints, per checkpoint and file,
the mean and median L2 distance (rad, over the 18 actuated joints) of the end posture from the example's J*. A
field that fits its examples leads back to J* at training grasps; the distance does not rank primitives by
success (results_log: "A wider score network").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[3]
FILES = ("train", "seen_unseen", "unseen_category")


def probe(model, ds, n: int, ticks: int, t: float, seed: int = 0) -> tuple[float, float, float]:
    """(start, end mean, end median) L2 distance to J* over ``n`` grasps of ``ds``."""
    from graspgf_drake import hand_description as hd
    from graspgf_drake.score.primitive import primitive_action
    idx = np.random.default_rng(seed).choice(len(ds), min(n, len(ds)), replace=False)
    goal = ds.joints[idx]
    clouds = torch.as_tensor(ds.clouds[ds.object_index[idx]], dtype=torch.float32)
    pos, quat = ds.wrist_pos[idx], ds.wrist_quat[idx]
    joints = np.tile(hd.open_hand(), (len(idx), 1))
    start = float(np.linalg.norm(joints - goal, axis=1).mean())
    for _ in range(ticks):
        a = primitive_action(model, joints, clouds, pos, quat, t=t)
        joints = np.clip(joints + 0.05 * a, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
    d = np.linalg.norm(joints - goal, axis=1)
    return start, float(d.mean()), float(np.median(d))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", type=Path, help="score-network checkpoints")
    ap.add_argument("--grasps", type=int, default=60, help="grasps drawn per file (default 60)")
    ap.add_argument("--ticks", type=int, default=40, help="ticks of J <- J + 0.05 a^p (default 40)")
    ap.add_argument("--t", type=float, default=0.005, help="the query time (default the paper's 0.005)")
    ap.add_argument("--files", nargs="+", default=list(FILES), help="grasp files under datasets/grasps/")
    args = ap.parse_args(argv)
    from graspgf_drake.grasps import dataset as gds
    from graspgf_drake.score.checkpoint import load_score_model
    torch.set_num_threads(1)
    data = {f: gds.load(REPO / "datasets" / "grasps" / f"{f}.npz") for f in args.files}
    for ck in args.checkpoints:
        model, _ = load_score_model(ck)
        for f, ds in data.items():
            s, m, med = probe(model, ds, args.grasps, args.ticks, args.t)
            print(f"{ck} {f}: {min(args.grasps, len(ds))} grasps, {args.ticks} ticks: start {s:.3f} rad, "
                  f"end mean {m:.3f}, median {med:.3f}")


if __name__ == "__main__":
    main()
