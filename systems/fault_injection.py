"""Faults the hardware simulator injects into its own outgoing messages (``--fault CHANNEL:KIND:START[:END]``).

A :class:`Fault` corrupts what one channel sends while ``start <= t < end``; :func:`apply_faults`
applies the active ones to a message's values and utime just before it is encoded.
"""

from __future__ import annotations

from dataclasses import dataclass

from systems import lcm_messages as lm

#: silent: send nothing; nan: first value NaN; wrong_length: one value short; old_utime: utime 0.5 s
#: in the past; jump: wrist pose +0.5 m in x (tracker only); restart: the sender's clock restarted at
#: START (stamps count again from the simulator's clock offset); future: stamps one hour ahead.
FAULT_KINDS = ("silent", "nan", "wrong_length", "old_utime", "jump", "restart", "future")
FAULT_CHANNELS = (lm.TRACKER_WRIST_POSE, lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS)


@dataclass(frozen=True)
class Fault:
    """Corrupt the messages the simulator sends on ``channel`` while ``start <= t < end``."""

    channel: str
    kind: str
    start: float
    end: float = float("inf")

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r} is not one of {FAULT_KINDS}")
        if self.channel not in FAULT_CHANNELS:
            raise ValueError(f"faults can be injected on the tracker and status channels, not {self.channel!r}")
        if not self.start <= self.end:
            raise ValueError(f"fault {self.channel}:{self.kind}: START {self.start} is after END {self.end}")

    @staticmethod
    def parse(text: str) -> "Fault":
        """``CHANNEL:KIND:START[:END]``, e.g. ``TRACKER_WRIST_POSE:silent:0.6:0.9``."""
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise ValueError(f"--fault {text!r}: expected CHANNEL:KIND:START[:END]")
        try:
            times = [float(x) for x in parts[2:]]
        except ValueError:
            raise ValueError(f"--fault {text!r}: START and END must be numbers of seconds") from None
        return Fault(parts[0], parts[1], times[0], times[1] if len(times) == 2 else float("inf"))


def apply_faults(faults, channel: str, t: float, values: list, utime: int):
    """(values, utime) after the faults active on ``channel`` at ``t``, or None to stay silent."""
    for f in faults:
        if f.channel != channel or not f.start <= t < f.end:
            continue
        if f.kind == "silent":
            return None
        values = list(values)
        if f.kind == "nan":
            values[0] = float("nan")
        elif f.kind == "wrong_length":
            values = values[:-1]
        elif f.kind == "old_utime":
            utime -= 500_000
        elif f.kind == "jump":
            values[0] += 0.5
        elif f.kind == "restart":
            utime -= int(round(f.start * 1e6))
        elif f.kind == "future":
            utime += 3_600_000_000
    return values, utime
