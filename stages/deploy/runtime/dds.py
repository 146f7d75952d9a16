"""DDS participants on the loopback interface only, with the project's own CycloneDDS config.

Every participant the runtime, the sim bridge, the tests and the benchmark create comes from
``participant()``: it writes the loopback config (interface ``lo``, multicast off, the one peer
127.0.0.1; FACTS §8b) into ``CYCLONEDDS_URI`` and hands the same XML to the ``Domain`` it opens,
so whatever the user's environment says, no packet can leave the machine. ``--live`` on the robot
replaces the interface name (the robot's wired NIC) and nothing else.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import quoteattr

from cyclonedds.core import Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

LOOPBACK = "lo"
LOOPBACK_PEER = "127.0.0.1"


def loopback_config(interface: str = LOOPBACK, peer: str | None = LOOPBACK_PEER, trace_file: str | None = None) -> str:
    """The CycloneDDS XML: one interface, no multicast, unicast discovery to ``peer`` only.

    ``trace_file`` adds config-level tracing (CycloneDDS logs the settings it applied), which is how
    the tests prove the config is the one in force.
    """
    peers = f"<Peers><Peer address={quoteattr(peer)}/></Peers>" if peer else ""
    trace = (f"<Tracing><Verbosity>config</Verbosity><OutputFile>{trace_file}</OutputFile></Tracing>"
             if trace_file else "")
    return ("<CycloneDDS><Domain id=\"any\"><General><Interfaces>"
            f"<NetworkInterface name={quoteattr(interface)}/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General>"
            f"<Discovery><ParticipantIndex>auto</ParticipantIndex>{peers}</Discovery>{trace}"
            "</Domain></CycloneDDS>")


_domains: dict[int, tuple[str, Domain]] = {}


ROBOT_PEER = "192.168.123.161"
"""The G1's motion-control board: the one unicast peer of ``--live``."""


def participant(domain_id: int = 0, interface: str = LOOPBACK, peer: str | None = None,
                trace_file: str | None = None) -> DomainParticipant:
    """A participant on ``domain_id`` with the project's config: loopback and 127.0.0.1, unless ``--live``
    names the robot's interface (then its one peer is ``peer``, the robot; multicast stays off)."""
    if not 0 <= domain_id <= 230:
        raise ValueError(f"domain_id: must be in [0, 230], got {domain_id}")
    if interface == LOOPBACK:
        peer = LOOPBACK_PEER
    elif peer is None:
        raise ValueError(f"interface {interface!r}: a non-loopback participant needs its robot peer address")
    xml = loopback_config(interface, peer, trace_file)
    os.environ["CYCLONEDDS_URI"] = xml  # before the C library opens the domain, overriding the user's
    held = _domains.get(domain_id)
    if held is None:
        _domains[domain_id] = (xml, Domain(domain_id, xml))
    elif held[0] != xml:
        raise RuntimeError(f"DDS domain {domain_id} is already open with another config in this process")
    return DomainParticipant(domain_id)


def config_in_force(domain_id: int) -> str | None:
    """The XML this process opened ``domain_id`` with (None if not opened here)."""
    held = _domains.get(domain_id)
    return held[0] if held else None


def _qos(reliable: bool) -> Qos:
    rel = Policy.Reliability.Reliable(0) if reliable else Policy.Reliability.BestEffort
    return Qos(rel, Policy.History.KeepLast(1), Policy.Durability.Volatile)


@dataclass
class Channel:
    """One topic's reader or writer (best effort, keep last 1: only the newest sample matters)."""

    topic: Topic
    datatype: type
    reader: DataReader | None = None
    writer: DataWriter | None = None

    def write(self, msg: Any) -> None:
        """Publish ``msg``."""
        assert self.writer is not None
        self.writer.write(msg)

    def take_latest(self) -> Any | None:
        """The newest unread sample, or None."""
        assert self.reader is not None
        # a writer going away delivers an InvalidSample (no data): skip it
        samples = [s for s in self.reader.take(1) if isinstance(s, self.datatype)]
        return samples[-1] if samples else None


def open_writer(dp: DomainParticipant, name: str, datatype: type) -> Channel:
    """A best-effort writer of ``datatype`` on topic ``name``."""
    topic = Topic(dp, name, datatype)
    return Channel(topic, datatype, writer=DataWriter(dp, topic, qos=_qos(False)))


def open_reader(dp: DomainParticipant, name: str, datatype: type) -> Channel:
    """A best-effort keep-last-1 reader of ``datatype`` on topic ``name``."""
    topic = Topic(dp, name, datatype)
    return Channel(topic, datatype, reader=DataReader(dp, topic, qos=_qos(False)))
