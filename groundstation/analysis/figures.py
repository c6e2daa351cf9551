"""Redraw the paper's Figures 3-6 from a telemetry table (groundstation.analysis.telemetry columns).

Figure 3: speed signal rho_dot against v_s, the mass estimate m_hat and |k~|^2 (k = 1/m).
Figure 4: control u and torques tau_1..tau_3.
Figure 5: position r against the desired r_d(rho), and |r~|^2.
Figure 6: Euler angles eta against the desired eta_d, and |eta~|^2.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from groundstation.analysis.telemetry import (  # noqa: E402
    atomic_write_bytes,
    attitude_error_sq,
    position_error_sq,
)


def _save(fig, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def figure3(c: dict[str, list[float]], true_mass: float | None, path: Path) -> None:
    t = c["t"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    ax[0].plot(t, c["rho_dot"], label=r"$\dot\varrho$")
    ax[0].plot(t, c["v_s"], "--", label=r"$v_s$")
    ax[0].set_ylabel("speed signal [1/s]")
    ax[0].legend(loc="upper right")
    ax[1].plot(t, c["m_hat"], label=r"$\hat m = 1/\hat k$")
    if true_mass is not None:
        ax[1].axhline(true_mass, color="k", ls="--", lw=0.8, label=f"$m$ = {true_mass:g} kg")
    ax[1].set_ylabel("mass [kg]")
    ax[1].legend(loc="lower right")
    if true_mass is not None:
        k = 1.0 / true_mass
        ax[2].plot(t, [(k - 1.0 / m) ** 2 for m in c["m_hat"]])
        ax[2].set_ylabel(r"$|\tilde k|^2$ [1/kg$^2$]")
    else:
        ax[2].text(0.5, 0.5, "true mass unknown: |k~|^2 not shown", ha="center",
                   transform=ax[2].transAxes)
    ax[2].set_xlabel("t [s]")
    fig.suptitle("Figure 3. Speed signal and adaptive law")
    fig.tight_layout()
    _save(fig, path)


def figure4(c: dict[str, list[float]], path: Path) -> None:
    t = c["t"]
    fig, ax = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(t, c["u"])
    ax[0].set_ylabel("$u$ [N]")
    for i, (col, lab) in enumerate((("tau_x", r"$\tau_1$"), ("tau_y", r"$\tau_2$"),
                                    ("tau_z", r"$\tau_3$")), start=1):
        ax[i].plot(t, c[col])
        ax[i].set_ylabel(lab + " [N m]")
    ax[-1].set_xlabel("t [s]")
    fig.suptitle("Figure 4. Control and torque")
    fig.tight_layout()
    _save(fig, path)


def _tracking(c: dict[str, list[float]], axes: tuple[tuple[str, str, str], ...],
              err2: list[float], err_label: str, title: str, path: Path) -> None:
    """Three signals against their desired values, then the squared error (Figures 5, 6).
    ``axes``: (column, TeX symbol, unit) per row; the desired column is column + "_d"."""
    t = c["t"]
    fig, ax = plt.subplots(4, 1, figsize=(7, 8.5), sharex=True)
    for i, (col, sym, unit) in enumerate(axes):
        ax[i].plot(t, c[col], label=f"${sym}$")
        ax[i].plot(t, c[col + "_d"], "--", label=f"${sym}_d$")
        ax[i].set_ylabel(f"${sym}$ [{unit}]")
        ax[i].legend(loc="upper right")
    ax[3].plot(t, err2)
    ax[3].set_ylabel(err_label)
    ax[3].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def figure5(c: dict[str, list[float]], path: Path) -> None:
    _tracking(c, (("x", "x", "m"), ("y", "y", "m"), ("z", "z", "m")), position_error_sq(c),
              r"$|\tilde r|^2$ [m$^2$]", "Figure 5. Position and position error", path)


def figure6(c: dict[str, list[float]], path: Path) -> None:
    _tracking(c, (("phi", r"\phi", "rad"), ("theta", r"\theta", "rad"), ("psi", r"\psi", "rad")),
              attitude_error_sq(c), r"$|\tilde\eta|^2$ [rad$^2$]",
              "Figure 6. Euler angles and attitude error", path)


def draw_all(c: dict[str, list[float]], true_mass: float | None, out: Path) -> list[Path]:
    """Write fig3.png ... fig6.png into ``out``; return their paths."""
    out = Path(out)
    paths = [out / f"fig{i}.png" for i in (3, 4, 5, 6)]
    figure3(c, true_mass, paths[0])
    figure4(c, paths[1])
    figure5(c, paths[2])
    figure6(c, paths[3])
    return paths
