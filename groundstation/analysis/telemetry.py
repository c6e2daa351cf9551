"""The telemetry table: one row per control step, the columns every output of this project uses.

Columns (SI units, radians, the paper's world frame ENU with z up):
t, x, y, z          time since the maneuver started [s], position [m]
x_d, y_d, z_d       r_d(rho) [m]
phi, theta, psi     measured ZYX Euler angles [rad]
phi_d, theta_d      the attitude planner's outputs (3.3) [rad]
psi_d               the yaw reference [rad]
rho, rho_dot, v_s   path variable, its rate v_s - w_s, and the speed assignment [1/s]
m_hat               1 / k_hat [kg]
u, tau_x..tau_z     thrust [N] and body torque (FLU) [N m] applied from t on
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from fcu.modules.logger import COLUMNS
from fcu.platform.atomic import atomic_write_bytes
from fcu.xp import SCALAR, Namespace

__all__ = ["COLUMNS", "atomic_write_bytes", "attitude_error_sq", "csv_bytes", "position_error_sq",
           "read_csv", "summary", "write_csv"]

IDX = {c: i for i, c in enumerate(COLUMNS)}


def csv_bytes(rows: Iterable[Sequence[float]]) -> bytes:
    """Render rows as CSV text; floats in repr form (shortest round-trip, deterministic)."""
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    for row in rows:
        buf.write(",".join(map(repr, row)) + "\n")
    return buf.getvalue().encode("ascii")


def write_csv(path: Path, rows: Iterable[Sequence[float]]) -> None:
    """Write the telemetry table atomically."""
    atomic_write_bytes(Path(path), csv_bytes(rows))


def read_csv(path: Path) -> dict[str, list[float]]:
    """Read a telemetry CSV into ``{column: values}``; raises ValueError on a wrong header."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(header) != COLUMNS:
            raise ValueError(f"{path}: header is not the telemetry header {','.join(COLUMNS)}")
        cols: list[list[float]] = [[] for _ in COLUMNS]
        for lineno, rec in enumerate(reader, start=2):
            if len(rec) != len(COLUMNS):
                raise ValueError(f"{path}:{lineno}: expected {len(COLUMNS)} fields")
            for c, x in zip(cols, rec):
                c.append(float(x))
    return dict(zip(COLUMNS, cols))


def pos_err_sq(x: Any, y: Any, z: Any, xd: Any, yd: Any, zd: Any) -> Any:
    """|r - r_d(rho)|^2 [m^2] of one row (floats, or arrays over a batch of vehicles)."""
    return (x - xd) ** 2 + (y - yd) ** 2 + (z - zd) ** 2


def att_err_sq(phi: Any, theta: Any, psi: Any, phi_d: Any, theta_d: Any, psi_d: Any) -> Any:
    """|eta - eta_d|^2 [rad^2] of one row, the yaw difference wrapped to [-pi, pi)."""
    return (phi - phi_d) ** 2 + (theta - theta_d) ** 2 + _wrap(psi - psi_d) ** 2


def tilt_cos(phi: Any, theta: Any, xp: Namespace = SCALAR) -> Any:
    """cos of the tilt (the angle between the body and world z axes): cos phi cos theta."""
    return xp.cos(phi) * xp.cos(theta)


def position_error_sq(cols: dict[str, list[float]]) -> list[float]:
    """|r - r_d(rho)|^2 [m^2] of every row."""
    x, y, z, xd, yd, zd = (cols[c] for c in ("x", "y", "z", "x_d", "y_d", "z_d"))
    return [pos_err_sq(x[i], y[i], z[i], xd[i], yd[i], zd[i]) for i in range(len(x))]


def attitude_error_sq(cols: dict[str, list[float]]) -> list[float]:
    """|eta - eta_d|^2 [rad^2] of every row, the yaw difference wrapped to [-pi, pi)."""
    f, th, p, fd, thd, pd = (cols[c] for c in ("phi", "theta", "psi", "phi_d", "theta_d",
                                               "psi_d"))
    return [att_err_sq(f[i], th[i], p[i], fd[i], thd[i], pd[i]) for i in range(len(f))]


def summary(cols: dict[str, list[float]], true_mass: float | None, transient: float,
            until: float | None = None) -> dict:
    """Headline numbers over t >= transient (and t <= ``until``, when given: a landing after
    the maneuver left out): final m_hat, position and attitude errors, the mean position error
    per axis, |rho_dot - v_s|; and over the whole flight the largest tilt of the vehicle [rad]
    (the angle of its thrust axis from the vertical, acos(cos phi cos theta)) and the largest
    thrust u [N]. Position error is |r - r_d(rho)|; attitude error |eta - eta_d|."""
    t = cols["t"]
    end = math.inf if until is None else until + 1e-9
    idx = [i for i, ti in enumerate(t) if transient <= ti <= end] or [len(t) - 1]
    r2_all, e2_all = position_error_sq(cols), attitude_error_sq(cols)
    r2 = [r2_all[i] for i in idx]
    e2 = [e2_all[i] for i in idx]
    sp = [abs(cols["rho_dot"][i] - cols["v_s"][i]) for i in idx]
    out = {
        "t_end": t[-1],
        "transient": transient,
        "m_hat_final": cols["m_hat"][idx[-1]],
        "pos_err_rms": math.sqrt(sum(r2) / len(r2)),
        "pos_err_max": math.sqrt(max(r2)),
        "pos_err_sq_final": r2[-1],
        # the mean of r - r_d(rho) per ENU axis [m]: the offsets (the sigma-modification's up,
        # a wind's downwind) apart from the motion about them
        "pos_err_mean": [sum(cols[a][i] - cols[f"{a}_d"][i] for i in idx) / len(idx)
                         for a in ("x", "y", "z")],
        "att_err_rms": math.sqrt(sum(e2) / len(e2)),
        "att_err_max": math.sqrt(max(e2)),
        "speed_err_max": max(sp),
        "tilt_max": tilt_max(cols),
        "thrust_max": max(cols["u"]),
    }
    if true_mass is not None:
        out["m_true"] = true_mass
    if until is not None:
        out["until"] = until
    return out


def tilt_max(cols: dict[str, list[float]]) -> float:
    """The largest angle [rad] between the body z axis and the world's over the rows."""
    return tilt_of_cos(min(tilt_cos(f, th) for f, th in zip(cols["phi"], cols["theta"])))


def tilt_of_cos(c: float) -> float:
    """The tilt [rad] of its cosine (``tilt_cos``)."""
    return math.acos(max(-1.0, min(1.0, c)))


def _wrap(a: Any) -> Any:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
