"""Verification pass rate of synthesised grasps under finger-drive / task settings (issue 11).

    python bench/bench_task_fidelity.py datasets/grasps/train.npz 30 [config-prefix,...]

Each grasp (evenly spaced over the file) is lift-tested twice by systems.grasp_verifier under every
configuration; prints the verified count and the mean object rise per configuration.
"""
import sys
import time

import numpy as np
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.config import TaskConfig, LiftTest
from systems.grasp_verifier import GraspVerifier
ds = dsio.load(sys.argv[1]); n = int(sys.argv[2])
lib = ObjectLibrary(".cache/objects")
old_task = TaskConfig(action_base="target", lift=LiftTest(close_time=0.25, settle_time=0.0, height=0.2, rise_time=0.75,
                      rise_profile="min_jerk", hold_time=0.25, distance_rule="abs"))
configs = {
 "old (1ms/25ms, kp4, f0.8-from-SDF, density mass, old lift)": Scenario(time_step=0.001, policy_dt=0.025, wrist_command_period=0.005, friction=0, object_mass=0, task=old_task),
 "paper kp4 kd0.08": Scenario(),
 "paper kp20 kd0.1": Scenario(finger_kp=20.0, finger_kd=0.1),
 "paper kp100 kd0.2": Scenario(finger_kp=100.0, finger_kd=0.2),
 "paper kp1e4 kd0.5": Scenario(finger_kp=1e4, finger_kd=0.5),
}
keys = sys.argv[3].split(",") if len(sys.argv) > 3 else list(configs)
idx = np.linspace(0, len(ds) - 1, n).astype(int)
for k in [c for c in configs if any(c.startswith(x) for x in keys)]:
    sc = configs[k]; t = time.perf_counter(); ok_n = 0; rises = []
    cache = {}
    for g in idx:
        name = str(ds.object_names[ds.object_index[g]])
        if name not in cache:
            cache = {name: GraspVerifier(lib.get(name), scenario=sc)}
        ok, rs = cache[name].verify(ds.joints[g], ds.wrist_pos[g], ds.wrist_quat[g], rng=np.random.default_rng(int(g)))
        ok_n += ok; rises.append(rs[0].lift_height)
    print(f"{k}: {ok_n}/{len(idx)} verified, mean rise {np.mean(rises):.3f} m, {time.perf_counter()-t:.0f} s", flush=True)
