"""LCM plumbing shared by the deploy Diagram and the hardware simulator: subscribers, a publisher
that can stay silent, and traffic logging / replay.

Why :class:`GatedLcmPublisher` next to Drake's LcmPublisherSystem: LcmPublisherSystem sends its
input every period, whatever it holds. A safety layer must be able to send *nothing* (before both
robots reported, the deploy side has no safe command), and the hardware simulator's fault injection
must be able to fall silent; so messages that may be withheld go through this publisher, whose
input holds an ``lcmt_*`` message or None. Everything else uses LcmPublisherSystem.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.lcm import LcmSubscriberSystem

from systems import lcm_messages as lm

log = logging.getLogger("graspgf.lcm")



def open_lcm(url: str) -> DrakeLcm:
    """A DrakeLcm for ``url``, refusing multicast ``udpm://`` (traffic must stay on this machine)."""
    if url.startswith("udpm"):
        raise SystemExit("refusing a multicast udpm:// LCM URL; use memq:// or a loopback-only provider")
    return DrakeLcm(url)

class GatedLcmPublisher(LeafSystem):
    """Publishes its ``message`` input on ``channel`` every ``period`` (at ``offset``) unless it is None."""

    def __init__(self, channel: str, lcm, period: float, offset: float = 0.0):
        super().__init__()
        if not period > 0:
            raise ValueError(f"GatedLcmPublisher({channel}): period must be > 0, got {period}")
        self.channel = channel
        self._lcm = lcm
        self._in = self.DeclareAbstractInputPort("message", AbstractValue.Make(None))
        self.DeclarePeriodicPublishEvent(period, offset, self._publish)

    def _publish(self, context) -> EventStatus:
        msg = self._in.Eval(context)
        if msg is not None:
            self._lcm.Publish(self.channel, msg.encode())
        return EventStatus.Succeeded()


def add_subscribers(builder: DiagramBuilder, lcm, channels) -> dict:
    """One LcmSubscriberSystem per channel (its type from CHANNEL_TYPES), named ``sub_<channel>``."""
    subs = {}
    for ch in channels:
        subs[ch] = builder.AddNamedSystem(f"sub_{ch}", LcmSubscriberSystem.Make(ch, lm.CHANNEL_TYPES[ch], lcm))
    return subs


def pump_until(lcm, ready, timeout: float, poll_ms: int = 5) -> bool:
    """Handle LCM traffic until ``ready()`` is true or ``timeout`` s passed; returns ``ready()``."""
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            return False
        lcm.HandleSubscriptions(poll_ms)
    return True


class LcmRecorder:
    """Copies every message seen on ``lcm`` into an LCM log file (standard lcm-logger format).

    Messages are recorded when ``lcm.HandleSubscriptions`` dispatches them (a Simulator with an
    LcmInterfaceSystem does that every step), with the wall-clock receive time.
    """

    def __init__(self, lcm, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._log = DrakeLcm(f"file://{self.path.resolve()}?mode=w")
        self.count = 0
        lcm.SubscribeAllChannels(self._record)

    def _record(self, channel: str, data: bytes) -> None:
        self._log.Publish(channel, data)
        self.count += 1

    def close(self) -> None:
        self._log = None  # the file provider flushes and closes when destroyed


def replay_log(path, lcm, speed: float = 1.0, channels=None) -> int:
    """Republish a log's messages on ``lcm`` with their recorded spacing divided by ``speed``
    (``speed <= 0``: as fast as possible). Returns the number of messages sent."""
    events = lm.read_lcm_log(path)
    if not events:
        return 0
    t0_log, t0 = events[0][0], time.monotonic()
    sent = 0
    for ts, ch, data in events:
        if channels is not None and ch not in channels:
            continue
        if speed > 0:
            delay = (ts - t0_log) * 1e-6 / speed - (time.monotonic() - t0)
            if delay > 0:
                time.sleep(delay)
        lcm.Publish(ch, data)
        sent += 1
    return sent
