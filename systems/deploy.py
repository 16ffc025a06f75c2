"""Deploys a finger policy to the physical UR10e + ShadowHand over LCM (the hardware station).

``python -m systems.deploy --lcm-url URL --scenario ur10e.yaml [--goal-joints ... | --grasp FILE]``

Builds the deploy Diagram (:mod:`systems.deploy_diagram`: the simulation's controllers, LCM in place
of the plant, the safety layer between) and runs it in real time once both robots reported. The
default policy is :class:`~graspgf_drake.task.scripted.CloseToJoints` toward ``--goal-joints``, a
grasp file's ``joints`` (:mod:`systems.deploy_grasp_file`) or
:func:`~graspgf_drake.task.scripted.power_grasp_posture` (:mod:`systems.deploy_policy`).
``--with-hardware-sim`` runs the hardware simulator in the same process on the same LCM (memq://,
:mod:`systems.loopback`).
"""

from __future__ import annotations

import logging

import numpy as np

from systems import lcm_messages as lm
from systems.cli import DATA, CliError, Parser, check_object_name, run
# The deployment's pieces, importable from here as before (each lives in its own module).
from systems.deploy_diagram import CONTROL_PERIOD, Deploy, build_deploy, wait_for_robots  # noqa: F401
from systems.deploy_grasp_file import load_grasp_file  # noqa: F401
from systems.deploy_policy import check_goal_joints, default_policy  # noqa: F401
from systems.lcm_interface import URL_POLICY, LcmUrlError, check_lcm_url, open_lcm

log = logging.getLogger("graspgf.deploy")


def _parser() -> Parser:
    p = Parser(prog="python -m systems.deploy", description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default="memq://", help=f"LCM URL (default memq://: in-process only, so use it "
                   f"with --with-hardware-sim). {URL_POLICY}")
    p.add_argument("--allow-robot-network", action="store_true",
                   help="allow an LCM URL that can reach other machines (the real robots' network)")
    p.add_argument("--scenario", default="ur10e.yaml", help="scenario YAML (ur10e variant)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--goal-joints", help="18 comma-separated finite radians (ACTUATED_JOINTS order) for CloseToJoints")
    g.add_argument("--grasp", help="grasp file (.npz/.json with 'joints', optional 'wrist_pos', 'wrist_quat')")
    p.add_argument("--close-steps", type=int, default=10, help="CloseToJoints closes over the last k of 50 ticks")
    p.add_argument("--duration", type=float, default=4.0, help="seconds to run")
    p.add_argument("--wait", type=float, default=10.0, help="seconds to wait for both robots' status")
    p.add_argument("--with-hardware-sim", action="store_true", help="run the hardware simulator in this process")
    p.add_argument("--object", default="cylinder_000", help="(with --with-hardware-sim) the object")
    p.add_argument("--cache-dir", default=".cache/objects", help="(with --with-hardware-sim) object library cache")
    p.add_argument("--seed", type=int, default=0, help="(with --with-hardware-sim) seed of the human approach")
    p.add_argument("--log", help="record all LCM traffic to this LCM log file")
    return p


def _goal(args, grasp):
    if args.goal_joints is None:
        return grasp["joints"] if grasp else None
    try:
        values = [float(x) for x in args.goal_joints.split(",")]
    except ValueError:
        raise CliError(f"--goal-joints {args.goal_joints!r}: not comma-separated numbers") from None
    try:
        return check_goal_joints(values, "--goal-joints")
    except ValueError as e:
        raise CliError(str(e)) from None


def _main(args) -> int:
    from pydrake.systems.analysis import Simulator

    from graspgf_drake.scenario import ScenarioError, load_scenario
    from systems.lcm_interface import LcmRecorder

    for name in ("duration", "wait"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v >= 0):
            raise CliError(f"--{name} {v}: must be a finite number of seconds >= 0")
    if not 0 <= args.close_steps <= 50:
        raise CliError(f"--close-steps {args.close_steps}: must be between 0 and 50")
    lcm_url = args.lcm_url
    try:
        check_lcm_url(lcm_url, args.allow_robot_network)
    except LcmUrlError as e:
        raise CliError(f"--lcm-url: {e}") from None
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as e:
        raise CliError(f"--scenario: {e}", DATA) from None
    grasp = load_grasp_file(args.grasp) if args.grasp else None
    goal = _goal(args, grasp)
    policy = default_policy(goal, args.close_steps, scenario.task)
    lib = None
    if args.with_hardware_sim:
        from graspgf_drake.objects import ObjectLibrary
        lib = ObjectLibrary(cache_dir=args.cache_dir)
        check_object_name(lib, args.object)
    lcm = open_lcm(lcm_url, args.allow_robot_network)
    try:
        recorder = LcmRecorder(lcm, args.log) if args.log else None
    except OSError as e:
        raise CliError(f"--log {e}", DATA) from None
    if lib is not None:
        obj = lib.get(args.object)
        from systems.human_task import sample_human_task
        from systems.loopback import Loopback
        wrist = None
        if grasp is not None and "wrist_pos" in grasp and "wrist_quat" in grasp:
            from graspgf_drake.poses import grasp_world_pose, object_rest_pose
            wrist = grasp_world_pose(object_rest_pose(obj), grasp["wrist_pos"], grasp["wrist_quat"])
        task = sample_human_task(obj, np.random.default_rng(args.seed), goal_joints=policy.goal, grasp_wrist_pose=wrist)
        loop = Loopback(scenario, obj, task, policy, lcm=lcm)
        loop.run_until(args.duration)
        z = loop.object_pose()[2]
        log.info("done: object rose %.3f m; mode %s, phase %s; %d rejected messages", z - obj.rest_height,
                 loop.runtime().mode.value, loop.runtime().lifecycle.phase.value, len(loop.runtime().monitor.rejections))
    else:
        dep = build_deploy(scenario, lcm, policy)
        if not wait_for_robots(lcm, args.wait):
            raise CliError(f"no valid {lm.UR10E_STATUS} and {lm.SHADOW_HAND_STATUS} within {args.wait} s on "
                           f"{args.lcm_url}; is the robot driver (or python -m systems.hardware_sim) running on "
                           "this URL?", DATA)
        sim = Simulator(dep.diagram)
        sim.set_target_realtime_rate(1.0)
        sim.Initialize()
        dep.prepare(sim.get_mutable_context())
        sim.AdvanceTo(args.duration)
        rt = dep.runtime(sim.get_context())
        log.info("done: mode %s, phase %s, %d rejected messages", rt.mode.value, rt.lifecycle.phase.value,
                 len(rt.monitor.rejections))
    if recorder is not None:
        recorder.close()
        log.info("recorded %d messages to %s", recorder.count, args.log)
    return 0


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    return run(_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
