"""The CRC32 the G1 checks on LowCmd (unitree_sdk2 ``crc32_core``) and the struct it runs over.

The robot packs LowCmd into its C struct (``LOWCMD_STRUCT``: little-endian, natural alignment,
1004 bytes = 251 words) and runs ``crc32_core`` over the first 250 uint32 words: polynomial
0x04C11DB7, init 0xFFFFFFFF, each word fed most significant bit first, no final xor. Fed MSB-first,
a little-endian word is its big-endian bytes, so this is CRC-32/MPEG-2 over the byte-swapped words.
MPEG-2 = BZIP2 without the final xor, and BZIP2 is zlib's CRC-32 with every bit order reversed, so
``lowcmd_crc`` runs in C through ``zlib.crc32`` (a Python bit loop costs ~1 ms, half the 2 ms tick).
``crc32_core`` below is the literal bitwise transcription the tests check it against.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

LOWCMD_STRUCT = struct.Struct("<2B2x" + "B3x5fI" * 35 + "5I")
"""The C LowCmd: mode_pr, mode_machine, pad; 35 x (mode, pad, q, dq, tau, kp, kd, reserve); reserve[4], crc."""
_REV8 = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))


def crc32_core(words: list[int] | np.ndarray) -> int:
    """unitree_sdk2's crc32_core over uint32 ``words``, bit by bit (reference, slow)."""
    crc = 0xFFFFFFFF
    poly = 0x04C11DB7
    for data in words:
        data = int(data)
        for bit in range(31, -1, -1):
            top = crc & 0x80000000
            crc = (crc << 1) & 0xFFFFFFFF
            if top:
                crc ^= poly
            if (data >> bit) & 1:
                crc ^= poly
    return crc


def _bitrev32(x: int) -> int:
    return int(f"{x:032b}"[::-1], 2)


def crc32_words(words_le: bytes) -> int:
    """crc32_core over the little-endian uint32 words in ``words_le`` (len a multiple of 4), via zlib."""
    if len(words_le) % 4:
        raise ValueError(f"CRC input: {len(words_le)} bytes is not a whole number of 32-bit words")
    big = np.frombuffer(words_le, dtype="<u4").astype(">u4").tobytes()
    return _bitrev32(zlib.crc32(big.translate(_REV8))) ^ 0xFFFFFFFF


def pack_lowcmd(mode_pr: int, mode_machine: int, motors: list[tuple[int, float, float, float, float, float, int]],
                reserve: tuple[int, int, int, int] = (0, 0, 0, 0), crc: int = 0) -> bytes:
    """The 1004-byte C struct of a LowCmd; ``motors`` is 35 x (mode, q, dq, tau, kp, kd, reserve)."""
    flat: list = [mode_pr, mode_machine]
    for m in motors:
        flat.extend(m)
    return LOWCMD_STRUCT.pack(*flat, *reserve, crc)


def lowcmd_crc(msg) -> int:
    """The crc field the robot expects for LowCmd_ ``msg`` (its own crc field is not covered)."""
    motors = [(m.mode, m.q, m.dq, m.tau, m.kp, m.kd, m.reserve) for m in msg.motor_cmd]
    packed = pack_lowcmd(msg.mode_pr, msg.mode_machine, motors, tuple(msg.reserve))
    return crc32_words(packed[:-4])
