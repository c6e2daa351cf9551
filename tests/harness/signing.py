"""What the signing tests share: the parameter they write, a PARAM_SET of it, bad key files, and
the forms in which a key could leak into a file."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as M

PARAM = "MAN_P"  # a REAL32 parameter in [0, 100] that nothing here depends on
REAL32 = 9

BAD_KEYS = {
    "short": "ab" * 31 + "\n",  # 62 characters
    "long": "cd" * 33,
    "nonhex": "ef" * 31 + "gz",
    "inner-space": "12" * 16 + " " + "34" * 16,
    "zeros": "00" * 32,
    "empty": "  \n",
}


def param_set(value: float) -> M.MAVLink_message:
    """A PARAM_SET of PARAM to ``value``."""
    return M.MAVLink_param_set_message(1, 1, PARAM.encode(), value, REAL32)


def secret_forms(key: bytes) -> list[bytes]:
    """Every way the key could leak into a file: hex (either case) and the raw bytes."""
    h = bytes(key).hex()
    return [h.encode(), h.upper().encode(), bytes(key)]
