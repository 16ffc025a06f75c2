"""Wall time per 25 ms policy step of the station, free-space and in contact, for both variants.

    python bench/bench_station_step.py [--grasps data/grasps/demo.npz] [--steps 40]

"Free": the hand holds an open posture in the air. "Contact": the hand sits at a verified grasp
of the object (from the grasp file; otherwise it squeezes the object from the side with a generic
power posture) with the fingers pressing on it. Prints ms per step, the real-time factor and the
number of contact pairs, so both variants are compared within one run on the same machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.poses import cloud_in_world, grasp_world_pose, object_rest_pose
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.scenario import load_scenario
from graspgf_drake.task.spec import EpisodeSpec
from systems.episode import GraspEpisode


def time_steps(ep: GraspEpisode, spec: EpisodeSpec, action: np.ndarray, steps: int) -> tuple[float, int]:
    ep.reset(spec)
    for _ in range(3):  # warm up caches, let contact establish
        ep.step(action)
    t0 = time.perf_counter()
    for _ in range(steps):
        ep.step(np.zeros(18))
    ms = 1000 * (time.perf_counter() - t0) / steps
    n_contacts = ep.diagram.GetOutputPort("contact_results").Eval(ep.context).num_point_pair_contacts()
    return ms, n_contacts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grasps", type=Path, default=Path("data/grasps/demo.npz"))
    ap.add_argument("--object", default="cylinder_000")
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    obj = ObjectLibrary(cache_dir=".cache/objects").get(args.object)
    pose_O = object_rest_pose(obj)
    if args.grasps.exists():
        from graspgf_drake.grasps.dataset import load
        ds = load(args.grasps)
        g = ds.grasps_of(args.object)
        g = int(g[0]) if len(g) else None
    else:
        g = None
    if g is not None:
        wrist = grasp_world_pose(pose_O, ds.wrist_pos[g], ds.wrist_quat[g])
        joints = ds.joints[g]
        label = f"verified grasp #{g}"
    else:
        from graspgf_drake.task.scripted import power_grasp_posture
        R = np.array([0.5, 0.5, -0.5, 0.5])  # fingers along +x, palm towards +y, thumb up
        wrist = np.concatenate([[-0.085, -0.055, obj.rest_height], R])
        joints = power_grasp_posture()
        label = "generic side squeeze"
    print(f"object {args.object}, contact case: {label}; {args.steps} steps of 25 ms each")
    print(f"{'variant':16s} {'case':8s} {'ms/step':>8s} {'RTF':>6s} {'contacts':>8s}")
    for variant in ("floating_wrist", "ur10e"):
        scenario = load_scenario(f"{variant}.yaml")
        ep = GraspEpisode(scenario, obj)
        free = EpisodeSpec(object_pose=pose_O, trajectory=np.stack([wrist + [0, 0, 0.3, 0, 0, 0, 0]] * 2),
                           cloud=cloud_in_world(pose_O, obj.cloud), initial_joints=hd.open_hand())
        contact = EpisodeSpec(object_pose=pose_O, trajectory=np.stack([wrist] * 2),
                              cloud=cloud_in_world(pose_O, obj.cloud), initial_joints=joints)
        squeeze = np.where(np.isin(hd.ACTUATED_JOINTS, hd.LIFT_CLOSE_JOINTS), 1.0, 0.0)
        for case, spec, action in (("free", free, np.zeros(18)), ("contact", contact, squeeze)):
            ms, nc = time_steps(ep, spec, action, args.steps)
            print(f"{variant:16s} {case:8s} {ms:8.2f} {25.0 / ms:6.2f} {nc:8d}")


if __name__ == "__main__":
    main()
