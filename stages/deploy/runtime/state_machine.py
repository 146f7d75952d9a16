"""The runtime's modes: zero torque -> 2 s ramp to the default pose -> stand -> policy; damping on stop or trip.

Events: START (zero torque -> ramp), POLICY (stand -> policy), STOP (-> damping), ESTOP (-> damping,
logged as a trip). The ramp ends in stand by itself. Damping is final: restart the runtime to go on.
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass, field

log = logging.getLogger("deploy.runtime")


class Mode(enum.StrEnum):
    ZERO_TORQUE = "zero_torque"
    RAMP = "ramp"
    STAND = "stand"
    POLICY = "policy"
    DAMPING = "damping"


_NEXT = {("START", Mode.ZERO_TORQUE): Mode.RAMP, ("POLICY", Mode.STAND): Mode.POLICY}


@dataclass
class StateMachine:
    """Current mode, when it began, and every transition and trip with its reason."""

    ramp_s: float = 2.0
    mode: Mode = Mode.ZERO_TORQUE
    since: float = 0.0
    transitions: list[dict] = field(default_factory=list)
    trips: list[dict] = field(default_factory=list)

    def _go(self, mode: Mode, now: float, reason: str) -> None:
        self.transitions.append({"t": now, "from": str(self.mode), "to": str(mode), "reason": reason})
        log.info("%s -> %s (%s)", self.mode, mode, reason)
        self.mode, self.since = mode, now

    def event(self, name: str, now: float) -> bool:
        """Apply an operator event; True if the mode changed."""
        if name == "ESTOP":
            return self.trip("e-stop", now)
        if name == "STOP":
            if self.mode is Mode.DAMPING:
                return False
            self._go(Mode.DAMPING, now, "stop")
            return True
        nxt = _NEXT.get((name, self.mode))
        if nxt is None:
            log.info("event %s ignored in %s", name, self.mode)
            return False
        self._go(nxt, now, name.lower())
        return True

    def trip(self, cause: str, now: float) -> bool:
        """A safety trip: log the cause, go to damping (the first trip is the one that counts)."""
        self.trips.append({"t": now, "cause": cause, "mode": str(self.mode)})
        log.error("SAFETY TRIP in %s: %s -> damping", self.mode, cause)
        if self.mode is Mode.DAMPING:
            return False
        self._go(Mode.DAMPING, now, f"trip: {cause}")
        return True

    def update(self, now: float) -> None:
        """Timed transitions: the ramp ends in stand."""
        if self.mode is Mode.RAMP and now - self.since >= self.ramp_s:
            self._go(Mode.STAND, now, "ramp done")

    def ramp_fraction(self, now: float) -> float:
        """Progress of the ramp in [0, 1]."""
        return min(max((now - self.since) / self.ramp_s, 0.0), 1.0)
