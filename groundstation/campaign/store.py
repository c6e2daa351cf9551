"""Where a campaign keeps its finished runs as they finish, so that a killed campaign loses at
most the runs in flight and the same spec on the same folder goes on where it stopped.

    DIR/campaign.json   the spec and the scenario document as read (which campaign this is)
    DIR/rows.jsonl      one JSON row per finished run, appended (flushed and fsynced) as runs
                        finish, in the order they finish

A torn last line (the process killed while writing it) is dropped when the store is opened.
Floats are written in their shortest round-trip form (NaN as NaN), so a stored row reads back
bit for bit.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from fcu.platform.atomic import atomic_write_bytes
from groundstation.errors import UsageError

IDENTITY = "campaign.json"
ROWS = "rows.jsonl"


def _canonical(identity: dict) -> str:
    return json.dumps(identity, sort_keys=True)


def check(out: Path, identity: dict) -> None:
    """Raise UsageError if ``out`` holds the store of another campaign (another spec or
    scenario), before anything is written."""
    f = out / IDENTITY
    if not f.exists():
        return
    try:
        stored = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise UsageError(f"--out {out}: {IDENTITY} is unreadable ({e}); choose another "
                         "folder") from None
    if _canonical(stored) != _canonical(identity):
        raise UsageError(f"--out {out} holds the runs of another campaign (its {IDENTITY} "
                         "differs from this spec and scenario): choose another folder")


class RowStore:
    """The finished rows of one campaign in ``out`` (``check`` first)."""

    def __init__(self, out: Path, identity: dict) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        if not (out / IDENTITY).exists():
            atomic_write_bytes(out / IDENTITY, (json.dumps(identity, indent=1, sort_keys=True)
                                                + "\n").encode())
        self.path = out / ROWS
        self.rows: dict[int, dict[str, Any]] = self._read()

    def _read(self) -> dict[int, dict[str, Any]]:
        if not self.path.exists():
            return {}
        data = self.path.read_bytes()
        good = data[: data.rfind(b"\n") + 1]  # a torn last line is dropped
        if len(good) != len(data):
            with open(self.path, "r+b") as f:
                f.truncate(len(good))
        rows = {}
        for line in good.splitlines():
            row = json.loads(line)
            rows[row["run"]] = row
        return rows

    def append(self, rows: list[dict[str, Any]]) -> None:
        """Store finished rows (durably: flushed and fsynced before this returns)."""
        if not rows:
            return
        text = "".join(json.dumps(r) + "\n" for r in rows).encode()
        with open(self.path, "ab") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        for r in rows:
            self.rows[r["run"]] = r
