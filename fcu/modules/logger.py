"""The firmware's onboard flight log, as PX4's logger writes a ulog: one binary row per control
step while a maneuver runs, with the telemetry columns (groundstation.analysis.telemetry.COLUMNS
order).

Format: the 8-byte magic ``MSITLOG1``, a little-endian uint32 header length, a UTF-8 JSON header
({"columns": [...], "meta": {...}}), then rows of little-endian float64. The file is written as
``NAME.part`` and renamed to ``NAME`` when the maneuver ends, so a complete log is never confused
with one cut short. Packing a row costs about a microsecond: the control loop never formats text.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

MAGIC = b"MSITLOG1"

COLUMNS: tuple[str, ...] = (
    "t", "x", "y", "z", "x_d", "y_d", "z_d", "phi", "theta", "psi", "phi_d", "theta_d", "psi_d",
    "rho", "rho_dot", "v_s", "m_hat", "u", "tau_x", "tau_y", "tau_z",
)


class LogWriter:
    """Append rows to ``path.part``; ``close()`` makes ``path`` appear complete."""

    def __init__(self, path: Path, meta: dict | None = None) -> None:
        self.path = Path(path)
        self.part = self.path.with_name(self.path.name + ".part")
        self._row = struct.Struct(f"<{len(COLUMNS)}d")
        self._f = open(self.part, "wb", buffering=1 << 20)
        header = json.dumps({"columns": list(COLUMNS), "meta": meta or {}}).encode()
        self._f.write(MAGIC + struct.pack("<I", len(header)) + header)
        self.rows = 0

    def write(self, row: tuple[float, ...]) -> None:
        self._f.write(self._row.pack(*row))
        self.rows += 1

    def close(self) -> Path:
        """Flush, fsync, rename to the final name; returns the final path."""
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        os.replace(self.part, self.path)
        return self.path


class Logger:
    """The onboard logger: one log per maneuver in ``log_dir`` (None: no logging), named
    ``maneuver_<pid>_<n>.bin``; ``write`` appends a row while a log is open."""

    def __init__(self, log_dir: Path | None) -> None:
        self.log_dir = Path(log_dir) if log_dir else None
        self.count = 0
        self.log: LogWriter | None = None

    def open(self, meta: dict) -> None:
        if self.log_dir is None:
            return
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.count += 1
        self.log = LogWriter(self.log_dir / f"maneuver_{os.getpid()}_{self.count:03d}.bin", meta)

    def write(self, row: tuple[float, ...]) -> None:
        if self.log is not None:
            self.log.write(row)

    def close(self) -> tuple[Path, int] | None:
        """Close the open log; returns (its path, rows) or None if none was open."""
        if self.log is None:
            return None
        log, self.log = self.log, None
        return log.close(), log.rows


def read_log(path: Path) -> tuple[list[tuple[float, ...]], dict]:
    """Read a log; returns (rows, meta). Raises ValueError if it is not one."""
    data = Path(path).read_bytes()
    if data[:8] != MAGIC or len(data) < 12:
        raise ValueError(f"{path}: not an onboard log (bad magic)")
    (n,) = struct.unpack_from("<I", data, 8)
    header = json.loads(data[12:12 + n])
    cols = header.get("columns")
    if tuple(cols) != COLUMNS:
        raise ValueError(f"{path}: unexpected columns {cols}")
    row = struct.Struct(f"<{len(COLUMNS)}d")
    body = data[12 + n:]
    usable = len(body) - len(body) % row.size
    return [row.unpack_from(body, i) for i in range(0, usable, row.size)], header.get("meta", {})
