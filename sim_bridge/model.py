"""The true vehicle the bridge and ``gcs simulate`` integrate: the paper's rigid body (2.1), or
the rotor plant (sim_bridge.rotors), either with body drag in the wind (sim_bridge.wind). Pure.

    model "rigid"    the outputs' wrench (u [N], tau [N m] FLU) acts directly: (2.1); with
                     no drag and no wind this is sim_bridge.plant's integration, unchanged
                     (the same floating-point operations: the paper's runs stay bit for bit)
    model "rotors"   the outputs' normalized motor commands drive four lagged rotors

Body drag (``drag``: RotorPy's c_D per body axis [N/(m/s)^2]) acts on the airspeed v - wind;
without drag the wind has nothing to act on (the scenario refuses a wind then). Every step is
followed by the ground plane (sim_bridge.plant.ground_contact), which stops the rotors' body
but not the rotors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fcu.contracts import ActuatorOutputs, Vec3
from fcu.control.kinematics import rotation
from sim_bridge import rotors as rotor_plant
from sim_bridge.plant import (
    GROUND_Z,
    VEHICLE,
    PlantParams,
    VehicleState,
    derivatives,
    ground_contact,
)
from sim_bridge.plant import rk4_step as rigid_rk4_step
from sim_bridge.rotors import RotorParams, drag_force
from sim_bridge.wind import WindField, WindSpec

MODELS = ("rigid", "rotors")


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """The true vehicle: mass, gravity and inertia (``params``), the model, its rotors (model
    "rotors") and its body drag coefficients [N/(m/s)^2] per body axis (FLU)."""

    params: PlantParams = field(default_factory=PlantParams.default)
    model: str = "rigid"
    rotors: RotorParams = field(default_factory=RotorParams)
    drag: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")

    @classmethod
    def from_values(cls, values: dict[str, float] | None = None) -> VehicleSpec:
        """From ``{SIM_*: value}`` of sim_bridge.plant.VEHICLE; missing names take its
        defaults."""
        v = {p.name: p.default for p in VEHICLE}
        v.update(values or {})
        return cls(PlantParams.from_values(v), MODELS[int(v["SIM_MODEL"])],
                   RotorParams(v["SIM_ROT_XY"], v["SIM_K_ETA"], v["SIM_K_M"], v["SIM_TAU_M"],
                               v["SIM_W_MIN"], v["SIM_W_MAX"]),
                   (v["SIM_CDX"], v["SIM_CDY"], v["SIM_CDZ"]))

    @property
    def motors(self) -> bool:
        """True if the vehicle takes motor commands (the rotor model)."""
        return self.model == "rotors"

    @property
    def dragged(self) -> bool:
        return any(self.drag)


def _rigid_drag_derivatives(s, u: float, tau: Vec3, P: PlantParams, c_d: Vec3,
                            wind: Vec3) -> list[float]:
    """(2.1) with the body drag force added (rotated to ENU, over m)."""
    ds = list(derivatives(s, u, tau, P))
    R = rotation(s[6], s[7], s[8])
    a = (s[3] - wind[0], s[4] - wind[1], s[5] - wind[2])
    a_body = tuple(R[0][i] * a[0] + R[1][i] * a[1] + R[2][i] * a[2] for i in range(3))
    D = drag_force(a_body, c_d)
    for i in range(3):
        ds[3 + i] += (R[i][0] * D[0] + R[i][1] * D[1] + R[i][2] * D[2]) / P.m
    return ds


def _rigid_drag_rk4(s: VehicleState, u: float, tau: Vec3, P: PlantParams, c_d: Vec3,
                    wind: Vec3, dt: float, substeps: int) -> VehicleState:
    h = dt / substeps
    hh, h6 = 0.5 * h, h / 6.0
    for _ in range(substeps):
        k1 = _rigid_drag_derivatives(s, u, tau, P, c_d, wind)
        k2 = _rigid_drag_derivatives([x + hh * k for x, k in zip(s, k1)], u, tau, P, c_d, wind)
        k3 = _rigid_drag_derivatives([x + hh * k for x, k in zip(s, k2)], u, tau, P, c_d, wind)
        k4 = _rigid_drag_derivatives([x + h * k for x, k in zip(s, k3)], u, tau, P, c_d, wind)
        s = VehicleState._make(x + h6 * (a + 2.0 * b + 2.0 * c + d)
                               for x, a, b, c, d in zip(s, k1, k2, k3, k4))
    return s


class PlantModel:
    """The true vehicle's state and how one step moves it. ``dt`` [s] is the step the wind is
    sampled at (one sample per step, held over it)."""

    def __init__(self, spec: VehicleSpec, initial: VehicleState, wind: WindSpec | None = None,
                 dt: float = 0.002) -> None:
        self.spec = spec
        self.initial = initial
        self.wind_spec = wind if wind is not None and wind.active else None
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: rotors at hover speed when the vehicle starts in the air,
        stopped on the ground; the wind's turbulence from its seed again."""
        self.state: VehicleState = self.initial
        s = self.spec
        spin = s.rotors.hover_speed(s.params.m, s.params.g) if self.initial.z > GROUND_Z else 0.0
        self.rotor_speeds: tuple[float, ...] = (spin,) * rotor_plant.ROTORS if s.motors else ()
        self.wind = WindField(self.wind_spec, self.dt) if self.wind_spec is not None else None
        self.air: Vec3 = self.wind_spec.mean if self.wind_spec is not None else (0.0, 0.0, 0.0)

    def step(self, out: ActuatorOutputs, dt: float, substeps: int = 1) -> VehicleState:
        """Integrate dt [s] with the outputs held; returns (and keeps) the new state. The
        rigid model reads the wrench, the rotor model the motor commands."""
        spec = self.spec
        if self.wind is not None:
            self.air = self.wind.step()
        if spec.motors:
            s16 = rotor_plant.rk4_step(
                [*self.state, *self.rotor_speeds], spec.rotors.speed_commands(out.motors),
                self.air, spec.params.m, spec.params.g, spec.params.J, spec.rotors, spec.drag,
                dt, substeps)
            self.rotor_speeds = tuple(s16[12:16])
            self.state = ground_contact(VehicleState._make(s16[:12]))
            return self.state
        w = out.wrench
        if spec.dragged:
            s = _rigid_drag_rk4(self.state, w.u, w.tau, spec.params, spec.drag, self.air, dt,
                                substeps)
        else:  # the paper's (2.1), exactly as it always was
            s = rigid_rk4_step(self.state, w.u, w.tau, spec.params, dt, substeps)
        self.state = ground_contact(s)
        return self.state
