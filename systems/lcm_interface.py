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


URL_POLICY = ("memq:// (in-process) and udpm://GROUP:PORT?ttl=0 (multicast that never leaves this machine) "
              "are allowed; any other LCM URL (a robot network: udpm with ttl > 0, tcpq://, ...) only with "
              "--allow-robot-network, and an empty URL never (LCM would fall back to its default multicast "
              "or $LCM_DEFAULT_URL)")


class LcmUrlError(ValueError):
    """An LCM URL that is not allowed (see URL_POLICY)."""


def check_lcm_url(url: str, allow_network: bool = False) -> str:
    """``url`` if :data:`URL_POLICY` allows it, else LcmUrlError saying why."""
    from urllib.parse import parse_qs, urlsplit

    if not url or not url.strip():
        raise LcmUrlError("an empty LCM URL falls back to LCM's default (multicast or $LCM_DEFAULT_URL); "
                          "give memq:// or udpm://GROUP:PORT?ttl=0")
    if url.startswith("memq://"):
        return url
    parts = urlsplit(url)
    if parts.scheme == "udpm" and parse_qs(parts.query).get("ttl") == ["0"]:
        return url
    if allow_network:
        log.warning("LCM URL %s may reach other machines (--allow-robot-network)", url)
        return url
    raise LcmUrlError(f"LCM URL {url!r} may reach other machines; {URL_POLICY}")


def open_lcm(url: str, allow_network: bool = False) -> DrakeLcm:
    """A DrakeLcm for ``url`` if :func:`check_lcm_url` allows it (LcmUrlError otherwise)."""
    return DrakeLcm(check_lcm_url(url, allow_network))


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


class LcmInbox:
    """Every message that arrives on ``channels``, as raw bytes, in arrival order, until drained.

    Unlike an LcmSubscriberSystem (which keeps only the latest message, already decoded), nothing
    is coalesced: an e-stop followed by anything else within one control period is still seen, and
    bytes that do not decode reach the safety layer as a rejection instead of raising inside the
    Simulator. At most ``capacity`` messages are kept per channel; when more arrive between two
    drains the oldest are dropped and ``overflowed`` says so (the safety layer stops on an e-stop
    channel overflow).
    """

    def __init__(self, lcm, channels, capacity: int = 1000):
        from collections import deque
        from itertools import count
        self.channels = tuple(channels)
        self.capacity = capacity
        self._queues = {ch: deque(maxlen=capacity) for ch in self.channels}
        self._seq = count()
        self._overflowed: set[str] = set()
        self.closed = False
        for ch in self.channels:  # pydrake's Subscribe gives no handle to unsubscribe: see close()
            lcm.Subscribe(ch, lambda data, ch=ch: self._on_message(ch, data))

    def _on_message(self, channel: str, data: bytes) -> None:
        if self.closed:
            return
        q = self._queues[channel]
        if len(q) == q.maxlen:
            self._overflowed.add(channel)
        q.append((next(self._seq), channel, bytes(data)))

    def drain(self) -> tuple[list[tuple[str, bytes]], set[str]]:
        """(all queued (channel, bytes) in arrival order, the channels that overflowed since the last drain)."""
        items = sorted(m for q in self._queues.values() for m in q)
        for q in self._queues.values():
            q.clear()
        over, self._overflowed = self._overflowed, set()
        return [(ch, data) for _, ch, data in items], over

    def close(self) -> None:
        """Stop queueing (the subscriptions stay on the LCM object but do nothing)."""
        self.closed = True
        for q in self._queues.values():
            q.clear()

    def __deepcopy__(self, memo):  # shared, not copied, with the Context that refers to it
        return self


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
        try:  # DrakeLcm's file provider only logs a failure to open: find out here, before any traffic
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "wb"):
                pass
        except OSError as e:
            raise OSError(f"{path}: cannot write an LCM log there ({e.strerror or e})") from e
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
