"""Deploy Diagram + hardware simulator in one process on one LCM (memq://), stepped in lockstep.

Two Simulators, not one: the deploy side must start as on hardware, after the robots reported (its
differential IK is seeded from the first UR10E_STATUS at ``Simulator.Initialize``). Each step the
hardware simulator advances first, then the deploy Diagram; LCM traffic is dispatched between them,
so a message published in one step is seen in the next. Every command on the wire is recorded
(``arm_commands``, ``hand_commands``: (utime, values)) for checks against the limits;
``restart_deploy`` replaces the deploy side by a fresh one (a restarted deploy process). A simulated
robot whose state goes NaN stops the loopback with :class:`systems.station.SimulationDiverged`.
"""

from __future__ import annotations

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from systems import lcm_messages as lm
from systems.deploy_diagram import build_deploy
from systems.hardware_sim_diagram import build_hardware_sim
from systems.human_task import HumanTask


class Loopback:
    def __init__(self, scenario, obj, task: HumanTask, policy, lcm=None, faults=(), safety=None, lifecycle=None,
                 step: float | None = None):
        self.lcm = lcm if lcm is not None else DrakeLcm("memq://")
        self.scenario, self.policy, self.safety, self.lifecycle = scenario, policy, safety, lifecycle
        self.step_size = step if step is not None else scenario.deploy_control_period
        self.hw = build_hardware_sim(scenario, obj, self.lcm, task, faults, lcm_interface=False)
        self.dep = build_deploy(scenario, self.lcm, policy, safety, lifecycle, lcm_interface=False)
        self.arm_commands: list[tuple[int, np.ndarray]] = []   # (utime, joint positions) as sent
        self.hand_commands: list[tuple[int, np.ndarray]] = []
        self.arm_command_times: list[float] = []  # loopback time each arm command was dispatched
        self.undecodable: list[str] = []
        self.restarts: list[float] = []            # loopback times the deploy side was restarted
        self.lcm.Subscribe(lm.UR10E_COMMAND, lambda d: self._record(d, lm.UR10E_COMMAND))
        self.lcm.Subscribe(lm.SHADOW_HAND_COMMAND, lambda d: self._record(d, lm.SHADOW_HAND_COMMAND))
        self.hw_sim = Simulator(self.hw.diagram)
        self.hw.initialise(self.hw_sim.get_mutable_context())
        self.hw_sim.Initialize()  # publishes the first statuses, tracker pose and cloud
        self.lcm.HandleSubscriptions(0)
        self.time = 0.0
        self._dep_t0 = 0.0
        self._restart_pending = False
        self._start_deploy()

    def _start_deploy(self) -> None:
        self.dep_sim = Simulator(self.dep.diagram)
        self.dep_sim.Initialize()
        self.dep.prepare(self.dep_sim.get_mutable_context())
        self._dep_t0 = self.time

    def _record(self, data: bytes, channel: str) -> None:
        try:
            if channel == lm.UR10E_COMMAND:
                self.arm_commands.append(lm.decode_arm_command(lm.CHANNEL_TYPES[channel].decode(data)))
                self.arm_command_times.append(self.time)
            else:
                self.hand_commands.append(lm.decode_hand_command(lm.CHANNEL_TYPES[channel].decode(data)))
        except (lm.MessageError, ValueError) as e:
            self.undecodable.append(f"{channel}: {e}")

    def step(self) -> None:
        self.time += self.step_size
        self.lcm.HandleSubscriptions(0)
        self.hw_sim.AdvanceTo(self.time)
        self.hw.station.check_finite(self.hw_sim.get_context(), f"at t = {self.time:.4f} s of the loopback's robot")
        self.lcm.HandleSubscriptions(0)
        if self._restart_pending:  # the robots reported into the new inbox: start as on hardware
            self._restart_pending = False
            self._start_deploy()
        else:
            self.dep_sim.AdvanceTo(self.time - self._dep_t0)

    def run_until(self, t: float, callback=None) -> None:
        """Step to time ``t``; ``callback(self)`` after every step (fault injection, probes)."""
        while self.time < t - 1e-9:
            self.step()
            if callback is not None:
                callback(self)

    def restart_deploy(self, policy=None) -> None:
        """A fresh deploy Diagram (new clock from 0, new inbox) in place of the running one."""
        self.dep.supervisor.inbox.close()
        self.dep = build_deploy(self.scenario, self.lcm, policy or self.policy, self.safety, self.lifecycle,
                                lcm_interface=False)
        self.restarts.append(self.time)
        self._restart_pending = True  # started at the next step, once the robots reported again

    # --- probes ----------------------------------------------------------------------------------
    def runtime(self):
        return self.dep.runtime(self.dep_sim.get_context())

    def object_pose(self) -> np.ndarray:
        return self.hw.diagram.GetOutputPort("object_pose").Eval(self.hw_sim.get_context())

    def wrist_pose(self) -> np.ndarray:
        return self.hw.diagram.GetOutputPort("wrist_pose_measured").Eval(self.hw_sim.get_context())

    def arm_position(self) -> np.ndarray:
        return self.hw.diagram.GetOutputPort("arm_position_measured").Eval(self.hw_sim.get_context())

    def publish(self, channel: str, msg) -> None:
        """Inject a message (as another process on the bus would); ``msg`` an lcmt_* or raw bytes."""
        self.lcm.Publish(channel, msg if isinstance(msg, (bytes, bytearray)) else msg.encode())
