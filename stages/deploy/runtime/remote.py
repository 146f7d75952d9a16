"""Operator input: the Unitree wireless remote inside LowState, and the keyboard in sim.

``wireless_remote`` (40 bytes, unitree_sdk2 layout): bytes 2-3 a little-endian uint16 of key bits
(R1 0, L1 1, start 2, select 3, R2 4, L2 5, F1 6, F2 7, A 8, B 9, X 10, Y 11, up 12, right 13,
down 14, left 15), then float32 sticks lx [4:8], rx [8:12], ry [12:16], ly [20:24].
Events fire on a key's rising edge: start -> START, A -> POLICY, select -> STOP, B -> ESTOP.
"""

from __future__ import annotations

import select
import struct
import sys

import numpy as np

KEY_BITS = {"R1": 0, "L1": 1, "start": 2, "select": 3, "R2": 4, "L2": 5, "F1": 6, "F2": 7, "A": 8, "B": 9,
            "X": 10, "Y": 11, "up": 12, "right": 13, "down": 14, "left": 15}
EVENT_KEYS = {"start": "START", "A": "POLICY", "select": "STOP", "B": "ESTOP"}
KEYBOARD = {"s": "START", "p": "POLICY", "q": "STOP", "e": "ESTOP"}
"""Keyboard line -> event (sim only): type the letter and Enter."""


def encode_remote(keys: tuple[str, ...] = (), lx: float = 0.0, rx: float = 0.0, ry: float = 0.0,
                  ly: float = 0.0) -> list[int]:
    """The 40 wireless_remote bytes for pressed ``keys`` and stick positions in [-1, 1]."""
    buf = bytearray(40)
    bits = 0
    for k in keys:
        bits |= 1 << KEY_BITS[k]
    struct.pack_into("<H", buf, 2, bits)
    struct.pack_into("<3f", buf, 4, lx, rx, ry)
    struct.pack_into("<f", buf, 20, ly)
    return list(buf)


def decode_remote(raw) -> tuple[int, np.ndarray]:
    """(key bits, sticks [lx, rx, ry, ly]) from the 40 bytes."""
    buf = bytes(raw)
    if len(buf) != 40:
        raise ValueError(f"wireless_remote: expected 40 bytes, got {len(buf)}")
    bits = struct.unpack_from("<H", buf, 2)[0]
    lx, rx, ry = struct.unpack_from("<3f", buf, 4)
    ly = struct.unpack_from("<f", buf, 20)[0]
    return bits, np.array([lx, rx, ry, ly])


class Remote:
    """Rising-edge events and the stick command from successive wireless_remote readings."""

    def __init__(self, command_scale: np.ndarray):
        self.command_scale = np.asarray(command_scale, float)
        """[3] command at full stick deflection (vx, vy, yaw rate)."""
        self.bits = 0
        self.command = np.zeros(3)

    def update(self, raw) -> list[str]:
        """Events of keys pressed since the last reading; updates ``command`` from the sticks."""
        bits, sticks = decode_remote(raw)
        rising = bits & ~self.bits
        self.bits = bits
        lx, rx, _, ly = sticks
        if np.isfinite(sticks).all():
            self.command = np.array([ly, -lx, -rx]) * self.command_scale
        return [ev for key, ev in EVENT_KEYS.items() if rising & (1 << KEY_BITS[key])]


class Keyboard:
    """Events typed on stdin (non-blocking), for the sim."""

    def poll(self) -> list[str]:
        """Events of the lines typed since the last poll."""
        out = []
        while select.select([sys.stdin], [], [], 0)[0]:
            line = sys.stdin.readline()
            if not line:
                break
            ev = KEYBOARD.get(line.strip().lower())
            if ev:
                out.append(ev)
        return out
