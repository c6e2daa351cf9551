"""The control allocator module: the controller's wrench -> normalized motor commands, with
the allocation's saturation counted. No I/O.

As PX4's control_allocator module wraps its allocation library, this wraps
fcu.control.allocation: the rotor geometry and coefficients come from the parameter table
(``mixer_from_params``, the one place CA_ and THR_MDL_FAC names become a mixer), the commands
go to whichever plant link speaks motor commands (the PX4 simulator link always; the native
link when CA_OUT_MODE = 1). PX4's parameters are body FRD (CA_ROTORn_PY positive right,
CA_ROTORn_KM positive for a counter-clockwise rotor); they become FLU here, through fcu.frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from fcu import frames
from fcu import params as ptable
from fcu.contracts import Wrench
from fcu.control.allocation import (
    SAT_CA_ROLL_PITCH,
    SAT_CA_THRUST,
    SAT_CA_YAW,
    Allocation,
    AllocationError,
    Mixer,
    Rotor,
    allocate,
    make_mixer,
)

#: The allocation's saturation bits by the names the firmware counts them under (sat_count).
SAT_NAMES = {SAT_CA_THRUST: "ca_thrust", SAT_CA_ROLL_PITCH: "ca_roll_pitch",
             SAT_CA_YAW: "ca_yaw"}
#: Parameters the mixer is built from (a change rebuilds it; checked as a whole table).
ALLOCATION_PREFIXES = ("CA_", "THR_MDL_FAC")


def rotors_from_params(values: Mapping[str, float]) -> tuple[Rotor, ...]:
    """The CA_ROTOR_COUNT rotors of the table (PX4's FRD values) as FLU rotors."""
    v = ptable.defaults()
    v.update(values)
    rotors = []
    for i in range(int(v["CA_ROTOR_COUNT"])):
        x, y, _ = frames.frd_to_flu((v[f"CA_ROTOR{i}_PX"], v[f"CA_ROTOR{i}_PY"], 0.0))
        _, _, km = frames.frd_to_flu((0.0, 0.0, v[f"CA_ROTOR{i}_KM"]))
        rotors.append(Rotor(x, y, km, v[f"CA_ROTOR{i}_CT"]))
    return tuple(rotors)


def mixer_from_params(values: Mapping[str, float]) -> Mixer:
    """The mixer of the table's rotors and THR_MDL_FAC; AllocationError if it cannot allocate."""
    v = ptable.defaults()
    v.update(values)
    return make_mixer(rotors_from_params(v), v["THR_MDL_FAC"])


def allocation_problem(values: Mapping[str, float]) -> str | None:
    """Why the table's rotors cannot allocate the four controls, or None."""
    try:
        mixer_from_params(values)
    except AllocationError as e:
        return f"CA_ROTOR*: {e}"
    return None


def allocation_input(name: str) -> bool:
    """True if parameter ``name`` is one the mixer is built from."""
    return name.startswith(ALLOCATION_PREFIXES)


def motor_output(values: Mapping[str, float]) -> bool:
    """True if the native plant link sends motor commands (CA_OUT_MODE = 1)."""
    return ptable.OUTPUT_MODE_NAMES[int(values.get("CA_OUT_MODE", 0))] == "motors"


@dataclass
class AllocatorCounters:
    """Allocations run and the steps on which each axis was given up."""

    allocations: int = 0
    saturations: dict[str, int] = field(default_factory=lambda: {n: 0 for n in SAT_NAMES.values()})


class ControlAllocator:
    """The allocation with its parameters; counts what saturates."""

    def __init__(self, values: Mapping[str, float]) -> None:
        self.mixer: Mixer | None = None
        self.c = AllocatorCounters()
        self.last: Allocation | None = None
        self.configure(values)

    def configure(self, values: Mapping[str, float]) -> None:
        """Take a new (validated) parameter set; a table that cannot allocate leaves no mixer
        (then every command is 0, and the table check has said why)."""
        try:
            self.mixer = mixer_from_params(values)
        except AllocationError:
            self.mixer = None

    @property
    def count(self) -> int:
        return self.mixer.count if self.mixer is not None else 0

    def idle(self) -> tuple[float, ...]:
        """Every motor stopped (disarmed)."""
        return (0.0,) * self.count

    def commands(self, w: Wrench) -> tuple[float, ...]:
        """Normalized motor commands [0, 1] for the wrench ``w`` (thrust [N], FLU torque
        [N m]); the axes given up are counted."""
        if self.mixer is None:
            return ()
        a = allocate(self.mixer, w.u, w.tau)
        self.last = a
        c = self.c
        c.allocations += 1
        if a.sat:
            for bit, name in SAT_NAMES.items():
                if a.sat & bit:
                    c.saturations[name] += 1
        return a.commands
