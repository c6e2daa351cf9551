"""The outputs every flight writes: telemetry.csv, Figures 3-6, summary.json, stdout summary.

``gcs simulate`` and ``gcs sitl`` both end here, so a SITL flight and an in-process one are
written, drawn and summarised by the same code.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from groundstation.analysis import figures, telemetry


def write_outputs(out: Path, rows: Sequence[Sequence[float]], true_mass: float | None,
                  transient: float, extra: dict,
                  until: float | None = None) -> tuple[dict, list[str]]:
    """Write DIR/telemetry.csv, fig3..fig6.png and summary.json; return (summary, names of
    columns holding non-finite values). ``until`` [s]: the summary's window ends there (the
    rows after it, a landing, are written all the same)."""
    cols = {c: [r[i] for r in rows] for i, c in enumerate(telemetry.COLUMNS)}
    bad = [c for c, v in cols.items() if not all(math.isfinite(x) for x in v)]
    s = telemetry.summary(cols, true_mass, transient, until)
    s.update(extra)
    s["rows"] = len(rows)
    out.mkdir(parents=True, exist_ok=True)
    telemetry.write_csv(out / "telemetry.csv", rows)
    figures.draw_all(cols, true_mass, out)
    telemetry.atomic_write_bytes(out / "summary.json",
                                 (json.dumps(s, indent=2, sort_keys=True) + "\n").encode())
    return s, bad


def print_summary(s: dict, wall: float, out: Path, stream=sys.stdout,
                  extra_files: str = "") -> None:
    """The short stdout summary: final m_hat, errors after the transient, wall time, RTF."""
    m_true = s.get("m_true")
    mt = f" (true {m_true:g} kg)" if m_true is not None else ""
    rtf = s["t_end"] / wall if wall > 0 else float("inf")
    lines = [
        f"flew {s['t_end']:g} s in {wall:.2f} s wall time, real-time factor {rtf:.1f}x",
        f"final m_hat           {s['m_hat_final']:.4f} kg{mt}" + (
            f" at t = {s['until']:g} s" if "until" in s else ""),
        (f"after t >= {s['transient']:g} s" + (
            f" until t <= {s['until']:g} s (the landing left out):" if "until" in s else ":"))
        if s["t_end"] >= s["transient"] else
        f"the flight ended before the transient (t = {s['transient']:g} s); its last row:",
        f"  position error |r - r_d|     rms {s['pos_err_rms']:.4g} m, max {s['pos_err_max']:.4g} m"
        f", final |r~|^2 {s['pos_err_sq_final']:.4g} m^2",
        f"  attitude error |eta - eta_d| rms {s['att_err_rms']:.4g} rad, max "
        f"{s['att_err_max']:.4g} rad",
        f"  speed error |rho_dot - v_s|  max {s['speed_err_max']:.4g} 1/s",
        f"outputs in {out}/: telemetry.csv, fig3.png .. fig6.png, summary.json{extra_files}",
    ]
    print("\n".join(lines), file=stream)
