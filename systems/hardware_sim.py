"""Simulated UR10e + ShadowHand + object + human tracker that speak the real robots' LCM messages.

``python -m systems.hardware_sim --lcm-url URL --scenario ur10e.yaml --object cylinder_000`` runs the
station (:mod:`systems.hardware_sim_diagram`) (``build_station``, ur10e variant, ``arm_command: joint_position``) and in place of the robot
drivers:

* consumes ``UR10E_COMMAND`` (lcmt_iiwa_command) and ``SHADOW_HAND_COMMAND`` (lcmt_robot_state),
  holding the last valid command and logging (and counting) invalid and out-of-order ones, as a
  driver would (:mod:`systems.hardware_drivers`);
* publishes ``UR10E_STATUS`` (lcmt_iiwa_status, 200 Hz) and ``SHADOW_HAND_STATUS``
  (lcmt_allegro_status, 100 Hz);
* plays a human: ``TRACKER_WRIST_POSE`` (100 Hz) along a sampled approach to a side wrap grasp of the
  object (``sample_wrist_trajectory``, :mod:`systems.human_task`), then the lift test's hold-rise-hold; ``OBJECT_CLOUD`` is
  captured once and re-sent every 0.5 s with the same utime for late subscribers;
* optionally injects faults into its own outgoing messages (``--fault CHANNEL:KIND:START:END``,
  :mod:`systems.fault_injection`).

Like a real UR10e driver, the simulator takes joint commands: the last valid UR10E_COMMAND goes
straight into the station's ``arm_position_commanded`` input (the scenario's ``arm_command`` is
forced to ``joint_position``, whatever the YAML says), which the arm's PD tracks as
[q_cmd; finite-difference velocity] sampled every ``arm_command_period`` (5 ms). There is no
wrist pose and no IK on the robot side.

The plant's state is checked finite every 10 ms of simulated time: a diverged simulation stops
with one line naming the part and the time (exit 1) instead of publishing NaN statuses.

``--log PATH`` records all traffic to an LCM log; ``--replay PATH`` republishes a log instead of
simulating. utimes are the simulated clock plus ``CLOCK_OFFSET`` (1 s), so none is the reserved 0.
"""

from __future__ import annotations

import logging

import numpy as np

from systems.cli import DATA, CliError, Parser, check_object_name, run
# The simulator's pieces, importable from here as before (each lives in its own module).
from systems.fault_injection import FAULT_KINDS, Fault  # noqa: F401
from systems.hardware_drivers import (CLOCK_OFFSET, ArmCommandReceiver, HandCommandReceiver,  # noqa: F401
                                      sim_utime)
from systems.hardware_sim_diagram import HardwareSim, build_hardware_sim  # noqa: F401
from systems.human_task import HumanTask, sample_human_task, side_grasp_wrist_pose  # noqa: F401
from systems.lcm_interface import URL_POLICY, LcmUrlError, check_lcm_url
from systems.station import SimulationDiverged

log = logging.getLogger("graspgf.hardware_sim")


CHECK_PERIOD = 0.01  # s of simulated time between checks that the plant's state is finite


def advance_checked(sim, hw: HardwareSim, t_end: float, period: float = CHECK_PERIOD) -> None:
    """``sim.AdvanceTo(t_end)`` in steps of ``period``, the plant's state checked finite after each
    (:class:`systems.station.SimulationDiverged`), so a diverged simulation stops within one period
    instead of publishing NaN statuses for the rest of the run."""
    if not period > 0:
        raise ValueError(f"advance_checked: period {period} s must be > 0")
    t = sim.get_context().get_time()
    while t < t_end - 1e-12:
        t = min(t_end, t + period)
        sim.AdvanceTo(t)
        hw.station.check_finite(sim.get_context(), f"at t = {t:.3f} s of the simulated robot")


def _parser() -> Parser:
    p = Parser(prog="python -m systems.hardware_sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default="memq://", help=f"LCM URL (default memq://, in-process only). {URL_POLICY}")
    p.add_argument("--allow-robot-network", action="store_true",
                   help="allow an LCM URL that can reach other machines")
    p.add_argument("--scenario", default="ur10e.yaml", help="scenario YAML (ur10e variant)")
    p.add_argument("--object", default="cylinder_000", help="object name in the library")
    p.add_argument("--cache-dir", default=".cache/objects", help="object library cache")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled human approach")
    p.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    p.add_argument("--realtime", type=float, default=1.0, help="target realtime rate (0: as fast as possible)")
    p.add_argument("--fault", action="append", default=[], help="CHANNEL:KIND:START[:END], kinds " + ", ".join(FAULT_KINDS))
    p.add_argument("--log", help="record all LCM traffic to this LCM log file")
    p.add_argument("--replay", help="republish this LCM log (recorded spacing) instead of simulating")
    return p


def _main(args) -> int:
    from pydrake.systems.analysis import Simulator

    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import ScenarioError, load_scenario
    from systems.lcm_interface import LcmRecorder, open_lcm, replay_log

    for name in ("duration", "realtime"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v >= 0):
            raise CliError(f"--{name} {v}: must be a finite number >= 0")
    try:
        faults = [Fault.parse(f) for f in args.fault]
    except ValueError as e:
        raise CliError(str(e)) from None
    try:
        check_lcm_url(args.lcm_url, args.allow_robot_network)
    except LcmUrlError as e:
        raise CliError(f"--lcm-url: {e}") from None
    if args.replay:
        from systems import lcm_messages as lm
        try:
            lm.read_lcm_log(args.replay)
        except (OSError, ValueError, UnicodeDecodeError) as e:
            raise CliError(f"--replay {args.replay}: not a readable LCM log ({e})", DATA) from None
        lcm = open_lcm(args.lcm_url, args.allow_robot_network)
        n = replay_log(args.replay, lcm, speed=args.realtime)
        log.info("replayed %d messages from %s", n, args.replay)
        return 0
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as e:
        raise CliError(f"--scenario: {e}", DATA) from None
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    check_object_name(lib, args.object)
    lcm = open_lcm(args.lcm_url, args.allow_robot_network)
    try:
        recorder = LcmRecorder(lcm, args.log) if args.log else None
    except OSError as e:
        raise CliError(f"--log {e}", DATA) from None
    obj = lib.get(args.object)
    task = sample_human_task(obj, np.random.default_rng(args.seed))
    hw = build_hardware_sim(scenario, obj, lcm, task, faults)
    sim = Simulator(hw.diagram)
    hw.initialise(sim.get_mutable_context())
    sim.set_target_realtime_rate(args.realtime)
    sim.Initialize()
    try:
        advance_checked(sim, hw, args.duration)
    except SimulationDiverged as e:
        raise CliError(f"{e}; the simulator stopped", DATA) from None
    z = hw.diagram.GetOutputPort("object_pose").Eval(sim.get_context())[2]
    log.info("done: object height %.3f m (rest %.3f m), %d rejected commands", z, obj.rest_height,
             len(hw.rejected_commands()))
    if recorder is not None:
        recorder.close()
        log.info("recorded %d messages to %s", recorder.count, args.log)
    return 0


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    return run(_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
