"""Waypoint-mission paths: a natural cubic spline r_d(rho) and its speed assignment v_s(rho, t).

``SplinePath`` interpolates N >= 2 waypoints (ENU metres) with one natural cubic spline per axis,
parametrized by cumulative chord length: rho_0 = 0, rho_i = sum_{j<i} |w_{j+1} - w_j|, so rho is
(approximately) arc length in metres and |r_d^rho| is close to 1 on gentle paths. The spline is
C² on [0, rho_end]; outside it is extended linearly with the end tangent. Because the natural end
conditions make r_d^rho rho = 0 at both ends, the extension keeps the path C² on all of R.

On every segment [rho_i, rho_{i+1}] each axis is the cubic a + b u + c u² + d u³, u = rho - rho_i;
the coefficients are built once (tridiagonal solve, Thomas algorithm) and stored as plain floats,
so ``SplinePath.eval`` is pure Python: one ``bisect`` and a few multiply-adds (the hot path of the
controller, same tuple shape as ``fcu.reference.path.path_eval``).

``MissionSpeed`` is the speed assignment of a mission (the dynamic task, Section 2):

    v_s(rho, t) = s(rho) e(rho) / |r_d^rho(rho)|      [1/s, a rate of rho]

with s the commanded along-path speed [m/s] (piecewise constant, blended with a C¹ smoothstep
across each change) and e the end-of-path ramp (C² smootherstep from 1 to 0 over the last
``end_ramp`` metres), so the path variable comes to rest at the last waypoint.

Assumption 1 of the paper asks for bounded r_d, r_d^rho, r_d^rho rho and bounded v_s, v_s^rho:
``SplinePath.min_tangent_norm`` / ``max_tangent_norm`` / ``max_curvature_accel`` and
``MissionSpeed.bounds`` give the constants an upload check needs. (r_d itself is bounded on
[0, rho_end]; the linear extension is unbounded, but e = 0 beyond rho_end stops v_s there.)
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np

from fcu.contracts import Vec3
from fcu.xp import SCALAR, Namespace

#: Relative safety margin subtracted by ``SplinePath.min_tangent_norm`` (times max |r_d^rho|) to
#: cover floating-point rounding of the otherwise exact per-segment minimum.
TANGENT_MARGIN = 1e-9


def _thomas(sub: Sequence[float], diag: Sequence[float], sup: Sequence[float],
            rhs: Sequence[float]) -> list[float]:
    """Solve a tridiagonal system (Thomas algorithm; the matrix must be diagonally dominant).

    ``sub[i]`` multiplies x[i-1] in row i (sub[0] unused), ``sup[i]`` multiplies x[i+1]
    (sup[-1] unused).
    """
    n = len(diag)
    cp = [0.0] * n
    dp = [0.0] * n
    cp[0] = sup[0] / diag[0] if n > 1 else 0.0
    dp[0] = rhs[0] / diag[0]
    for i in range(1, n):
        m = diag[i] - sub[i] * cp[i - 1]
        cp[i] = sup[i] / m if i < n - 1 else 0.0
        dp[i] = (rhs[i] - sub[i] * dp[i - 1]) / m
    x = [0.0] * n
    x[-1] = dp[-1]
    for i in range(n - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]
    return x


def _natural_second_derivatives(h: Sequence[float], y: Sequence[float]) -> list[float]:
    """Knot second derivatives M_0..M_n of the natural cubic spline (M_0 = M_n = 0).

    Interior rows: h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1}
    = 6 ((y_{i+1} - y_i) / h_i - (y_i - y_{i-1}) / h_{i-1}),  i = 1..n-1.
    """
    n = len(h)  # number of segments
    if n < 2:
        return [0.0, 0.0]
    sub = [h[i - 1] for i in range(1, n)]
    diag = [2.0 * (h[i - 1] + h[i]) for i in range(1, n)]
    sup = [h[i] for i in range(1, n)]
    rhs = [6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]) for i in range(1, n)]
    return [0.0, *_thomas(sub, diag, sup, rhs), 0.0]


def _checked_points(waypoints: Sequence[Sequence[float]]) -> list[Vec3]:
    """The waypoints as 3-float tuples; ValueError naming the index of a bad one."""
    pts: list[Vec3] = []
    for i, w in enumerate(waypoints):
        if len(w) != 3:
            raise ValueError(f"waypoint {i} has {len(w)} coordinates, "
                             "expected 3 (x, y, z in ENU metres)")
        p = (float(w[0]), float(w[1]), float(w[2]))
        if not all(math.isfinite(c) for c in p):
            raise ValueError(f"waypoint {i} has a non-finite coordinate: {p}")
        pts.append(p)
    if len(pts) < 2:
        raise ValueError(f"a spline path needs at least 2 waypoints (indices 0 and 1), "
                         f"got {len(pts)}")
    return pts


def _chords(pts: list[Vec3]) -> list[float]:
    """The chord lengths between consecutive waypoints; ValueError for a zero one."""
    h: list[float] = []
    for i in range(1, len(pts)):
        chord = math.dist(pts[i - 1], pts[i])
        if not chord > 0.0:
            raise ValueError(f"waypoint {i} duplicates waypoint {i - 1} "
                             f"(zero chord length at {pts[i]})")
        h.append(chord)
    return h


class SplinePath:
    """A C² natural cubic spline r_d(rho) through waypoints, rho = cumulative chord length [m].

    Build with ``SplinePath(waypoints)``; ``waypoints`` is a sequence of N >= 2 (x, y, z) points
    in ENU metres, no two consecutive ones equal. Raises ValueError (naming the waypoint index)
    on fewer than 2 waypoints, a point that is not 3 finite numbers, or a zero-length chord.
    """

    __slots__ = ("_knots", "_waypoints", "_coef", "_n", "_end", "_w0", "_t0", "_wn", "_tn", "_m")

    def __init__(self, waypoints: Sequence[Sequence[float]]) -> None:
        pts = _checked_points(waypoints)
        h = _chords(pts)
        knots = [0.0]
        for hi in h:
            knots.append(knots[-1] + hi)
        n = len(h)
        # Per axis: second derivatives at the knots, then the segment coefficients.
        per_axis: list[list[tuple[float, float, float, float]]] = []
        m_axes: list[list[float]] = []
        for k in range(3):
            y = [p[k] for p in pts]
            m = _natural_second_derivatives(h, y)
            m_axes.append(m)
            segs = []
            for i in range(n):
                b = (y[i + 1] - y[i]) / h[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0
                segs.append((y[i], b, 0.5 * m[i], (m[i + 1] - m[i]) / (6.0 * h[i])))
            per_axis.append(segs)
        coef = []
        for i in range(n):
            (ax, bx, cx, dx), (ay, by, cy, dy), (az, bz, cz, dz) = (
                per_axis[0][i], per_axis[1][i], per_axis[2][i])
            coef.append((ax, bx, cx, dx, ay, by, cy, dy, az, bz, cz, dz))
        self._coef: tuple[tuple[float, ...], ...] = tuple(coef)
        self._knots: tuple[float, ...] = tuple(knots)
        self._waypoints: tuple[Vec3, ...] = tuple(pts)
        self._n = n
        self._end = knots[-1]
        self._m: tuple[Vec3, ...] = tuple((m_axes[0][i], m_axes[1][i], m_axes[2][i])
                                          for i in range(n + 1))
        self._w0 = pts[0]
        self._wn = pts[-1]
        c0 = coef[0]
        self._t0: Vec3 = (c0[1], c0[5], c0[9])
        cl, hl = coef[-1], h[-1]
        tn = [cl[4 * k + 1] + hl * (2.0 * cl[4 * k + 2] + 3.0 * cl[4 * k + 3] * hl)
              for k in range(3)]
        self._tn: Vec3 = (tn[0], tn[1], tn[2])

    # ---------------------------------------------------------------------------- properties

    @property
    def knots(self) -> tuple[float, ...]:
        """rho_i of each waypoint [m] (cumulative chord length, knots[0] = 0)."""
        return self._knots

    @property
    def length(self) -> float:
        """rho_end = total chord length [m]."""
        return self._end

    @property
    def waypoints(self) -> tuple[Vec3, ...]:
        """The waypoints as given (ENU metres)."""
        return self._waypoints

    @property
    def start_tangent(self) -> Vec3:
        """r_d^rho at rho = 0 (and for all rho < 0) [m/m]."""
        return self._t0

    @property
    def end_tangent(self) -> Vec3:
        """r_d^rho at rho = rho_end (and for all rho > rho_end) [m/m]."""
        return self._tn

    def __repr__(self) -> str:
        return f"SplinePath({len(self._waypoints)} waypoints, length={self._end:.6g} m)"

    # ---------------------------------------------------------------------------- evaluation

    def eval(self, rho: float, xp: Namespace = SCALAR) -> tuple[Vec3, Vec3, Vec3]:
        """Return (r_d [m], r_d^rho [m/m], r_d^rho rho [1/m]) at ``rho`` [m], ENU 3-vectors.

        O(log N): bisect on the knots. Linear extension with the end tangents outside
        [0, rho_end]; waypoint i is returned exactly at rho = knots[i]. Floats only (``xp`` is
        SCALAR: a mission is flown one vehicle at a time).
        """
        if xp is not SCALAR:
            raise TypeError("a waypoint spline evaluates floats only (xp = SCALAR)")
        if rho < 0.0:
            w, t = self._w0, self._t0
            return ((w[0] + t[0] * rho, w[1] + t[1] * rho, w[2] + t[2] * rho), t,
                    (0.0, 0.0, 0.0))
        if rho >= self._end:
            w, t = self._wn, self._tn
            u = rho - self._end
            return ((w[0] + t[0] * u, w[1] + t[1] * u, w[2] + t[2] * u), t, (0.0, 0.0, 0.0))
        i = bisect_right(self._knots, rho) - 1
        if i >= self._n:  # only reachable for NaN rho: propagate NaN rather than raise
            i = self._n - 1
        return self._poly(i, rho - self._knots[i])

    def eval_segment(self, i: int, rho: float) -> tuple[Vec3, Vec3, Vec3]:
        """Evaluate segment i's cubic at ``rho`` [m] (any rho; for one-sided limits at knots)."""
        if not 0 <= i < self._n:
            raise ValueError(f"segment index {i} out of range 0..{self._n - 1}")
        return self._poly(i, rho - self._knots[i])

    def _poly(self, i: int, u: float) -> tuple[Vec3, Vec3, Vec3]:
        ax, bx, cx, dx, ay, by, cy, dy, az, bz, cz, dz = self._coef[i]
        return (
            (ax + u * (bx + u * (cx + u * dx)),
             ay + u * (by + u * (cy + u * dy)),
             az + u * (bz + u * (cz + u * dz))),
            (bx + u * (2.0 * cx + 3.0 * dx * u),
             by + u * (2.0 * cy + 3.0 * dy * u),
             bz + u * (2.0 * cz + 3.0 * dz * u)),
            (2.0 * cx + 6.0 * dx * u, 2.0 * cy + 6.0 * dy * u, 2.0 * cz + 6.0 * dz * u),
        )

    # ---------------------------------------------------------------------------- bounds

    def _tangent_quartic(self, i: int) -> np.ndarray:
        """Coefficients (highest power first) of |r_d^rho|²(u) on segment i, u = rho - rho_i."""
        q = np.zeros(5)
        c = self._coef[i]
        for k in range(3):
            b, cc, d = c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]
            # (b + 2c u + 3d u²)², highest power first
            q += (9.0 * d * d, 12.0 * cc * d, 4.0 * cc * cc + 6.0 * b * d, 4.0 * b * cc, b * b)
        return q

    def _tangent_extrema(self) -> list[tuple[float, float, float]]:
        """Per segment: (min |r'|², rho at min, max |r'|²) over the closed segment.

        |r'|² is a quartic in u; its extrema on [0, h] are at u = 0, u = h or a real root of the
        cubic derivative. Roots come from numpy.roots (companion eigenvalues), each polished by
        Newton steps on the cubic; the real part of EVERY root (clipped to [0, h]) is a candidate,
        so a real root pushed off the axis by rounding is still examined. Evaluating the quartic
        at all candidates gives the exact extrema up to rounding.
        """
        out = []
        for i in range(self._n):
            h = self._knots[i + 1] - self._knots[i]
            q = self._tangent_quartic(i)
            dq = np.polyder(q)
            d2q = np.polyder(dq)
            cands = [0.0, h]
            if np.any(dq != 0.0):
                for z in np.roots(dq):
                    u = float(np.clip(z.real, 0.0, h))
                    for _ in range(3):
                        slope = float(np.polyval(d2q, u))
                        if slope == 0.0:
                            break
                        un = u - float(np.polyval(dq, u)) / slope
                        if not 0.0 <= un <= h:
                            break
                        u = un
                    cands.append(u)
                    cands.append(float(np.clip(z.real, 0.0, h)))
            vals = [float(np.polyval(q, u)) for u in cands]
            j = int(np.argmin(vals))
            out.append((max(vals[j], 0.0), self._knots[i] + cands[j], max(vals)))
        return out

    def min_tangent_norm(self) -> tuple[float, float]:
        """A certified lower bound of |r_d^rho| over [0, rho_end], and the rho [m] of the minimum.

        Exact per-segment minimum of the quartic |r_d^rho|² (endpoints and the real roots of its
        cubic derivative, see ``_tangent_extrema``), minus TANGENT_MARGIN * max |r_d^rho| for
        rounding, floored at 0. Outside [0, rho_end] |r_d^rho| equals its end values, so the
        bound holds for every rho.
        """
        ext = self._tangent_extrema()
        i = min(range(len(ext)), key=lambda k: ext[k][0])
        q_min, where, _ = ext[i]
        q_max = max(e[2] for e in ext)
        bound = math.sqrt(q_min) - TANGENT_MARGIN * math.sqrt(q_max)
        return max(bound, 0.0), where

    def max_tangent_norm(self) -> float:
        """sup over rho of |r_d^rho| [m/m] (exact up to rounding, plus TANGENT_MARGIN)."""
        q_max = max(e[2] for e in self._tangent_extrema())
        return math.sqrt(q_max) * (1.0 + TANGENT_MARGIN)

    def max_curvature_accel(self) -> float:
        """sup over rho of |r_d^rho rho| [1/m].

        r_d^rho rho is linear in rho on each segment, so |r_d^rho rho|² is a convex quadratic and
        its maximum is at a knot: the max over knots of |(M_x, M_y, M_z)|; 0 on the extensions.
        """
        return max(math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]) for m in self._m)


# -------------------------------------------------------------------------------- speed


def _smoothstep(x: float) -> tuple[float, float]:
    """C¹ smoothstep S(x) = 3x² - 2x³ on [0, 1] (0 below, 1 above) and dS/dx."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


def _smootherstep(x: float) -> tuple[float, float]:
    """C² smootherstep P(x) = 6x⁵ - 15x⁴ + 10x³ on [0, 1] (0 below, 1 above) and dP/dx."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    x2 = x * x
    return x2 * x * (10.0 + x * (6.0 * x - 15.0)), 30.0 * x2 * (1.0 - x) * (1.0 - x)


#: max |dS/dx| of the smoothstep and max |dP/dx| of the smootherstep.
_SMOOTHSTEP_SLOPE = 1.5
_SMOOTHERSTEP_SLOPE = 1.875


class MissionSpeed:
    """v_s(rho, t) = s(rho) e(rho) / |r_d^rho(rho)| for a waypoint mission [1/s].

    s(rho) [m/s]: ``cruise`` until the first change; ``changes`` is a sequence of
    (rho_break [m], speed [m/s]) with non-decreasing rho_break; each change starts at rho_break
    and completes ``blend`` metres later (C¹ smoothstep). Written as a convex combination of the
    set speeds, s always lies between the smallest and the largest of them, even when blend
    windows overlap.

    e(rho) [-]: 1 for rho <= rho_end - L (including rho < 0), C² smootherstep down to 0 at
    rho_end, 0 beyond; L = min(end_ramp, length) [m].

    ``length`` is the path's rho_end [m]; ``MissionSpeed.at_waypoints`` builds one from a
    SplinePath and speed changes keyed by waypoint index (DO_CHANGE_SPEED semantics).
    """

    __slots__ = ("_length", "_cruise", "_breaks", "_ends", "_levels", "_deltas", "_blend",
                 "_ramp", "_ramp_start", "_tail")

    def __init__(self, length: float, cruise: float,
                 changes: Sequence[tuple[float, float]] = (), blend: float = 0.5,
                 end_ramp: float = 1.0, tail: str = "smooth") -> None:
        if not (math.isfinite(length) and length > 0.0):
            raise ValueError(f"path length must be finite and > 0 m, got {length}")
        if not (math.isfinite(cruise) and cruise >= 0.0):
            raise ValueError(f"cruise speed must be finite and >= 0 m/s, got {cruise}")
        if not (math.isfinite(blend) and blend > 0.0):
            raise ValueError(f"blend must be finite and > 0 m, got {blend}")
        if not (math.isfinite(end_ramp) and end_ramp > 0.0):
            raise ValueError(f"end_ramp must be finite and > 0 m, got {end_ramp}")
        breaks: list[float] = []
        levels = [float(cruise)]
        for k, (b, v) in enumerate(changes):
            b, v = float(b), float(v)
            if not math.isfinite(b):
                raise ValueError(f"speed change {k}: breakpoint rho {b} is not finite")
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"speed change {k}: speed must be finite and >= 0 m/s, got {v}")
            if breaks and b < breaks[-1]:
                raise ValueError(f"speed change {k}: breakpoint rho {b} is before the previous "
                                 f"one ({breaks[-1]}); breakpoints must be non-decreasing")
            breaks.append(b)
            levels.append(v)
        self._length = float(length)
        self._cruise = float(cruise)
        self._breaks: tuple[float, ...] = tuple(breaks)
        self._ends: tuple[float, ...] = tuple(b + blend for b in breaks)
        self._levels: tuple[float, ...] = tuple(levels)
        self._deltas: tuple[float, ...] = tuple(levels[k + 1] - levels[k]
                                                for k in range(len(breaks)))
        self._blend = float(blend)
        self._ramp = min(float(end_ramp), self._length)
        self._ramp_start = self._length - self._ramp
        if tail not in ("smooth", "linear"):
            raise ValueError(f"tail must be 'smooth' or 'linear', got {tail!r}")
        self._tail = tail

    @classmethod
    def at_waypoints(cls, path: SplinePath, cruise: float,
                     changes: Sequence[tuple[int, float]] = (), blend: float = 0.5,
                     end_ramp: float = 1.0, tail: str = "smooth") -> MissionSpeed:
        """Speed changes (waypoint index, speed [m/s]) taking effect from that waypoint's knot."""
        knots = path.knots
        brk = []
        for idx, v in changes:
            if not 0 <= idx < len(knots):
                raise ValueError(f"speed change at waypoint {idx}: no such waypoint "
                                 f"(path has {len(knots)})")
            brk.append((knots[idx], v))
        brk.sort(key=lambda bv: bv[0])  # stable: same-waypoint changes keep their order
        return cls(path.length, cruise, brk, blend, end_ramp, tail)

    # ---------------------------------------------------------------------------- properties

    @property
    def length(self) -> float:
        """rho_end of the path [m]."""
        return self._length

    @property
    def blend(self) -> float:
        """Width of each speed-change blend window [m of rho]."""
        return self._blend

    @property
    def end_ramp(self) -> float:
        """Effective end-ramp length L = min(end_ramp, length) [m of rho]."""
        return self._ramp

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """rho [m] at which each speed change starts."""
        return self._breaks

    @property
    def speeds(self) -> tuple[float, ...]:
        """The set speeds [m/s]: cruise, then one per change."""
        return self._levels

    # ---------------------------------------------------------------------------- evaluation

    def speed(self, rho: float) -> tuple[float, float]:
        """s(rho) [m/s] and ds/drho [1/s per m of rho]. O(log K) in the number of changes."""
        j = bisect_right(self._ends, rho)  # changes 0..j-1 are complete
        s = self._levels[j]
        s_r = 0.0
        breaks, deltas, inv_b = self._breaks, self._deltas, 1.0 / self._blend
        k = j
        while k < len(breaks) and breaks[k] < rho:
            w, w_x = _smoothstep((rho - breaks[k]) * inv_b)
            s += deltas[k] * w
            s_r += deltas[k] * w_x * inv_b
            k += 1
        return s, s_r

    def end_factor(self, rho: float) -> tuple[float, float]:
        """e(rho) [-] and de/drho [1/m]: 1 before the end ramp, 0 at and beyond rho_end.

        tail "smooth": the C2 smootherstep, e ~ (rho_end - rho)^3 at the end (rho creeps the
        last centimetres); "linear": e = 1 - 3x^3 + 2x^4 (e' = e'' = 0 at the start of the
        ramp), e ~ (rho_end - rho) / L at the end, so rho closes in exponentially, with time
        constant L / s, and arrives."""
        if rho <= self._ramp_start:
            return 1.0, 0.0
        if rho >= self._length:
            return 0.0, 0.0
        x = (rho - self._ramp_start) / self._ramp
        if self._tail == "linear":
            x2 = x * x
            return 1.0 - x2 * x * (3.0 - 2.0 * x), -x2 * (9.0 - 8.0 * x) / self._ramp
        p, p_x = _smootherstep(x)
        return 1.0 - p, -p_x / self._ramp

    def along_path_speed(self, rho: float) -> tuple[float, float]:
        """s(rho) e(rho) [m/s], the commanded speed along the path, and its rho-derivative."""
        s, s_r = self.speed(rho)
        e, e_r = self.end_factor(rho)
        return s * e, s_r * e + s * e_r

    def eval(self, rho: float, r1: Vec3, r2: Vec3, t: float,
             xp: Namespace = SCALAR) -> tuple[float, float, float]:
        """Return (v_s [1/s], v_s^rho [1/(s m)], v_s^t [1/s²]) at rho [m] and time t [s]
        (floats only, as SplinePath.eval).

        ``r1``, ``r2`` are r_d^rho and r_d^rho rho at the same rho (from SplinePath.eval).
        v_s^rho = (s e)' / |r1| - s e (r1 . r2) / |r1|³; v_s^t = 0 (no explicit time
        dependence). Returns (0, 0, 0) if |r1| == 0 (upload checks keep |r1| away from 0).
        """
        if xp is not SCALAR:
            raise TypeError("a mission's speed assignment evaluates floats only (xp = SCALAR)")
        n2 = r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2]
        if n2 == 0.0:
            return 0.0, 0.0, 0.0
        g, g_r = self.along_path_speed(rho)
        inv_n = 1.0 / math.sqrt(n2)
        dot12 = r1[0] * r2[0] + r1[1] * r2[1] + r1[2] * r2[2]
        return g * inv_n, g_r * inv_n - g * dot12 * inv_n * inv_n * inv_n, 0.0

    # ---------------------------------------------------------------------------- bounds

    def bounds(self, path: SplinePath) -> tuple[float, float]:
        """Upper bounds (K_vs [1/s], K_vs_rho [1/(s m)]) of |v_s| and |v_s^rho| over all rho, t.

        With n_min = path.min_tangent_norm()[0] and K = path.max_curvature_accel():
        |v_s| <= s_max / n_min and
        |v_s^rho| <= (|s'|_max + s_max |e'|_max) / n_min + s_max K / n_min²,
        |s'|_max <= 1.5 sum|delta_k| / blend, |e'|_max = 1.875 / L (1.6875 / L with the linear
        tail). Infinite if n_min == 0.
        """
        n_min = path.min_tangent_norm()[0]
        k2 = path.max_curvature_accel()
        s_max = max(self._levels)
        if n_min <= 0.0:
            return math.inf, math.inf
        s_r_max = _SMOOTHSTEP_SLOPE * sum(abs(d) for d in self._deltas) / self._blend
        e_r_max = (_SMOOTHERSTEP_SLOPE if self._tail == "smooth" else 1.6875) / self._ramp
        return (s_max / n_min,
                (s_r_max + s_max * e_r_max) / n_min + s_max * k2 / (n_min * n_min))
