"""The parametric path of the parameter table: PTH_ terms, SPD_ profile, YAW_ reference -> the
reference the navigator flies when no mission is stored, and its checks. No I/O.

The path r_d(rho) is stored as, per axis X/Y/Z, a constant ``PTH_<A>_C0`` plus up to
``fcu.params.MAX_TERMS`` terms ``a * f(b * rho + c)`` (fcu.reference.path); the speed
assignment as SPD_MODE/AMP/OMEGA/PHASE/BIAS (fcu.reference.profiles.SpeedProfile); the yaw
reference as YAW_AMP/OMEGA/PHASE/BIAS.

Checks, both over rho in [MAN_RHO0 - PTH_CHK_SPAN, MAN_RHO0 + PTH_CHK_SPAN]:
``path_problem``: Assumption 1 where v_s divides by |r_d^rho| (speed mode);
``path_flyability``: the feed-forward demand within LIM_TILT, LIM_THR_MAX (mass 1/MAN_KHAT0) and
LIM_FZ_MIN over one period of the speed profile (fcu.reference.flyability).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache

from fcu import params as ptable
from fcu.reference.flyability import flyability_problem
from fcu.reference.path import Axis, Path, Term, min_tangent_norm
from fcu.reference.profiles import SpeedProfile, YawReference
from fcu.reference.reference import PathReference

Values = Mapping[str, float]


def _full(values: Values) -> dict[str, float]:
    v = ptable.defaults()
    v.update(values)
    return v


def path_from_params(values: Values) -> Path:
    """r_d(rho) from the PTH_ parameters (missing names take their table defaults)."""
    v = _full(values)
    axes = []
    for axis in ptable.AXES:
        A = axis.upper()
        terms = []
        for n in range(1, ptable.MAX_TERMS + 1):
            code = int(v[f"PTH_{A}{n}_F"])
            if code == 0:
                continue
            terms.append(Term(ptable.FUNCTION_NAMES[code], float(v[f"PTH_{A}{n}_A"]),
                              float(v[f"PTH_{A}{n}_B"]), float(v[f"PTH_{A}{n}_C"])))
        axes.append(Axis(float(v[f"PTH_{A}_C0"]), tuple(terms)))
    return Path(*axes)


def speed_from_params(values: Values) -> SpeedProfile:
    """v_s(rho, t) from the SPD_ parameters."""
    v = _full(values)
    return SpeedProfile(ptable.SPEED_MODE_NAMES[int(v["SPD_MODE"])], v["SPD_AMP"],
                        v["SPD_OMEGA"], v["SPD_PHASE"], v["SPD_BIAS"])


def yaw_from_params(values: Values) -> YawReference:
    """psi_d(t) from the YAW_ parameters."""
    v = _full(values)
    return YawReference(v["YAW_AMP"], v["YAW_OMEGA"], v["YAW_PHASE"], v["YAW_BIAS"])


def param_reference(values: Values) -> PathReference:
    """The reference of the parameter path: PTH_ path, SPD_ profile, YAW_ reference."""
    return PathReference(path_from_params(values), speed_from_params(values),
                         yaw_from_params(values))


#: the parameters each check depends on: a check is computed once per set of their values
#: (a campaign's runs mostly share their path; the sampling costs milliseconds)
_PATH = tuple(p.name for p in ptable.PARAMS if p.name.startswith("PTH_"))
_PROBLEM_INPUTS = (*_PATH, "SPD_MODE", "MAN_RHO0")
_FLY_INPUTS = (*_PATH, "SPD_MODE", "SPD_AMP", "SPD_OMEGA", "SPD_PHASE", "SPD_BIAS", "MAN_RHO0",
               "MAN_G", "MAN_KHAT0", "LIM_TILT", "LIM_THR_MAX", "LIM_FZ_MIN")


def path_problem(values: Values) -> str | None:
    """Assumption 1 check: a reason if |r_d^rho| can fall below PTH_MIN_DRHO where v_s divides
    by it (speed mode), over rho in [rho0 - PTH_CHK_SPAN, rho0 + PTH_CHK_SPAN]; else None."""
    v = _full(values)
    return _path_problem(tuple(v[k] for k in _PROBLEM_INPUTS))


@lru_cache(maxsize=256)
def _path_problem(key: tuple[float, ...]) -> str | None:
    v = dict(zip(_PROBLEM_INPUTS, key))
    if ptable.SPEED_MODE_NAMES[int(v["SPD_MODE"])] != "speed":
        return None
    rho0, span = v["MAN_RHO0"], v["PTH_CHK_SPAN"]
    bound, where = min_tangent_norm(path_from_params(v), rho0 - span, rho0 + span)
    if bound < v["PTH_MIN_DRHO"]:
        return (f"|r_d^rho| may fall to {max(bound, 0.0):.3g} (near rho={where:.4g}), below "
                f"PTH_MIN_DRHO={v['PTH_MIN_DRHO']:g}, but the speed mode divides v_s by it")
    return None


def path_flyability(values: Values) -> str | None:
    """Flyability of the PTH_ path with the SPD_ profile (fcu.reference.flyability): a reason if
    its feed-forward demand over rho in [MAN_RHO0 - PTH_CHK_SPAN, MAN_RHO0 + PTH_CHK_SPAN] and
    one period of the speed profile needs more tilt than LIM_TILT, more thrust than LIM_THR_MAX
    (mass 1/MAN_KHAT0) or mu_dz + g below LIM_FZ_MIN; else None. Call after ``path_problem``
    (Assumption 1) has passed."""
    v = _full(values)
    return _path_flyability(tuple(v[k] for k in _FLY_INPUTS))


@lru_cache(maxsize=256)
def _path_flyability(key: tuple[float, ...]) -> str | None:
    v = dict(zip(_FLY_INPUTS, key))
    rho0, span = v["MAN_RHO0"], v["PTH_CHK_SPAN"]
    return flyability_problem(path_from_params(v), speed_from_params(v), rho0 - span,
                              rho0 + span, v["MAN_G"], 1.0 / v["MAN_KHAT0"], v["LIM_TILT"],
                              v["LIM_THR_MAX"], v["LIM_FZ_MIN"])


def path_input(name: str) -> bool:
    """True if parameter ``name`` can change the outcome of ``path_problem`` (one of its inputs)."""
    return name.startswith("PTH_") or name in ("SPD_MODE", "MAN_RHO0")


def table_problem(values: Values, changed: str | None) -> str | None:
    """The parameter server's whole-table check beyond ranges: Assumption 1 of the path, when
    ``changed`` (None: a whole table, as loaded from storage) is one of its inputs."""
    if changed is None or path_input(changed):
        return path_problem(values)
    return None


def path_verdict(values: Values) -> str | None:
    """Why the parameter path cannot be flown (``path_problem``, then ``path_flyability``), or
    None."""
    return path_problem(values) or path_flyability(values)
