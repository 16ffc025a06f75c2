"""Loop latency of the deploy Diagram: wrist message in -> ShadowHand command out (wall clock, memq://).

``python bench/bench_deploy_latency.py [--ticks 400]``

One process, one ``DrakeLcm("memq://")``. Fake robots publish statuses every control period; each
policy tick a new TRACKER_WRIST_POSE is published just before the tick (the best case for the
tracker's phase), then the deploy Simulator is stepped as fast as it goes until the resulting
SHADOW_HAND_COMMAND arrives. Reported:

* compute latency (wall clock, publish -> command received): what the pipeline costs
  (subscriber, supervisor + safety, differential IK, policy, integrator, publisher);
* scheduled latency (Diagram time): the command goes out ``control_period + 1 ms`` after the tick;
  on hardware (real-time Simulator) add the tracker's phase, uniformly 0-25 ms, as the policy runs at
  25 ms.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pydrake.lcm import DrakeLcm  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402

from graspgf_drake import hand_description as hd  # noqa: E402
from graspgf_drake.arm import ur10e_description as ur  # noqa: E402
from graspgf_drake.task.config import TaskConfig  # noqa: E402
from graspgf_drake.arm.kinematics import arm_kinematics  # noqa: E402
from graspgf_drake.poses import pose_from_rigid_transform  # noqa: E402
from graspgf_drake.scenario import load_scenario  # noqa: E402
from systems import lcm_messages as lm  # noqa: E402
from systems.deploy_diagram import CONTROL_PERIOD, build_deploy  # noqa: E402
from systems.deploy_policy import default_policy  # noqa: E402
from systems.deploy_supervisor import LifecycleConfig  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=400, help="policy ticks to measure")
    args = ap.parse_args(argv)
    scenario = load_scenario("ur10e.yaml")
    dt = scenario.policy_dt
    lcm = DrakeLcm("memq://")
    # close_steps = horizon: the policy acts every tick; the long horizon keeps it in APPROACH.
    dep = build_deploy(scenario, lcm, default_policy(close_steps=10_000, task=TaskConfig(horizon=10_000)),
                       lifecycle=LifecycleConfig(horizon=10_000), lcm_interface=False)
    received: list[float] = []
    lcm.Subscribe(lm.SHADOW_HAND_COMMAND, lambda data: received.append(time.perf_counter()))
    q = ur.HOME_POSITIONS.copy()
    pose0 = pose_from_rigid_transform(arm_kinematics(None).wrist_pose(q))
    cloud = np.random.default_rng(0).normal(0.0, 0.02, (1024, 3)) + pose0[:3]
    n_utime = [1]

    def robots(t):
        n_utime[0] += 1
        lcm.Publish(lm.UR10E_STATUS, lm.encode_arm_status(n_utime[0], q, np.zeros(6), q).encode())
        lcm.Publish(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(
            n_utime[0], hd.coupled_full_q(hd.open_hand()), np.zeros(22), np.zeros(22)).encode())

    def wrist(k):
        pose = pose0.copy()
        pose[0] += 0.0005 * np.sin(0.1 * k)
        lcm.Publish(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(n_utime[0], pose).encode())

    robots(0.0)
    wrist(0)
    lcm.Publish(lm.OBJECT_CLOUD, lm.encode_cloud(1, cloud).encode())
    lcm.HandleSubscriptions(0)
    sim = Simulator(dep.diagram)
    sim.Initialize()
    dep.prepare(sim.get_mutable_context())
    steps_per_tick = int(round(dt / CONTROL_PERIOD))
    latencies = []
    for k in range(1, args.ticks + 1):
        tick = k * dt
        # Robots report and the tracker moves during the tick; the last pose lands just before it.
        for j in range(steps_per_tick):
            t = tick - dt + (j + 1) * CONTROL_PERIOD - 0.0005
            robots(t)
            if j == steps_per_tick - 1:
                wrist(k)
                t_pub = time.perf_counter()
                n_before = len(received)
            lcm.HandleSubscriptions(0)
            if t > sim.get_context().get_time():
                sim.AdvanceTo(t)
        # Step until the command from this tick's policy call is out (tick + control period + 1 ms).
        for target in (tick + CONTROL_PERIOD * 0.5, tick + CONTROL_PERIOD + 0.0015):
            lcm.HandleSubscriptions(0)
            sim.AdvanceTo(target)
            robots(target)
        lcm.HandleSubscriptions(0)
        if len(received) > n_before:
            latencies.append(received[n_before] - t_pub)
    rt = dep.runtime(sim.get_context())
    lat = np.array(latencies) * 1e3
    calls = dep.policy_system.calls
    print(f"deploy loop latency, wrist message in -> SHADOW_HAND_COMMAND out ({len(lat)} ticks, mode "
          f"{rt.mode.value}, phase {rt.lifecycle.phase.value}, {calls} policy calls, "
          f"{len(rt.monitor.rejections)} rejections)")
    print(f"  compute (wall clock): p50 {np.percentile(lat, 50):.2f} ms, p95 {np.percentile(lat, 95):.2f} ms, "
          f"max {lat.max():.2f} ms")
    sched = (CONTROL_PERIOD + 0.001) * 1e3
    print(f"  scheduled (Diagram time): {sched:.1f} ms after the policy tick; real time adds the tracker's "
          f"phase, 0-{dt * 1e3:.0f} ms (p50 {sched + dt * 500:.1f} ms, p95 {sched + dt * 950:.1f} ms + compute)")
    if len(lat) < args.ticks * 0.95:
        print(f"WARNING: only {len(lat)} of {args.ticks} ticks produced a hand command")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
