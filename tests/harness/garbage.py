"""Hostile datagrams made from a valid MAVLink 2 frame (the fuzz test and the flooder)."""

from __future__ import annotations

import random
import struct


def garbage(rng: random.Random, good: bytes) -> list[bytes]:
    """Random bytes, a truncated frame, a bad CRC, a wrong length, an unknown id, MAVLink 1."""
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    wrong_len = bytearray(good)
    wrong_len[1] = (wrong_len[1] + 7) & 0xFF
    unknown = bytearray(good)
    unknown[7:10] = b"\xfe\xff\x00"
    v1 = struct.pack("<BBBBBB", 0xFE, 9, 0, 255, 0, 0) + bytes(9) + b"\x00\x00"
    return [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), good[:rng.randint(
        1, len(good) - 1)], bytes(bad_crc), bytes(wrong_len), bytes(unknown), v1, good * 3,
        b"\xfd" * 40]
