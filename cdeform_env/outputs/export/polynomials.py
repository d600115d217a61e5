"""Piecewise degree-7 polynomials of a plan: what the Crazyflie's high-level commander flies.

Each drone's reference over [t0, t0 + T] becomes one uav_trajectories CSV (reference.md §3): a
header row and one row per polynomial piece, 33 columns ``Duration, x^0..x^7, y^0..y^7,
z^0..z^7, yaw^0..yaw^7``, ascending powers of the time local to the piece (s, m, rad), yaw 0.

Exact case: when Q(beta) = I + beta (Q_f - I) (principal axes fixed and R = I: all final angles
and the rotation zero; isotropic strains too) every drone moves on a straight line along beta, so
each coordinate is exactly one quintic of duration T: c0 = r_i0, c3 = 10 D/T^3, c4 = -15 D/T^4,
c5 = 6 D/T^5 with D = r_i(T) - r_i0.

Fitted case (rotating axes or R != I): on n equal pieces, each piece is the quintic Hermite
interpolant of the plan's exact position, velocity and acceleration at both knots plus the two
degree-6/7 bubbles u^3 (1-u)^3 (a + b u) fitted by least squares to the plan at 16 Gauss points
inside the piece. Why: the knots are matched exactly, so the trajectory is C2 by construction
(no global solve, no drift), starts and ends at rest at the plan's exact states, and the bubbles
only lower the interior error. n grows per drone from 1 to max_pieces (31: the firmware's memory
for uncompressed pieces) until the largest deviation from the plan over 50 samples per piece is
below max_error; otherwise ExportError names the drone, the best error and the limit. Because
the path depends on tau only, the error does not depend on T.

A KeyframedPlan is fitted segment by segment (``fit_keyframed_plan``): each segment as above
(its own exact quintic or fewest fitted pieces), each non-zero hold one constant piece. Every
segment ends at rest, so the joined trajectory stays C2. The pieces of a drone must total at
most max_pieces; otherwise ExportError names the drone and what each segment needs.

A TrajectoryPlan (a scenario of CSV trajectories) is not fitted: ``copy_trajectory_plan``
writes its own pieces, shifted to absolute positions (error 0; at most max_pieces per drone).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdeform_env.common.errors import ExportError, ScenarioError
from cdeform_env.planner.deformation import min_jerk
from cdeform_env.planner.keyframes import KeyframedPlan
from cdeform_env.planner.plan import DeformationPlan
from cdeform_env.planner.poly7 import AXES, DEGREE, FIRMWARE_MAX_PIECES, polyval, read_poly7_csv
from cdeform_env.planner.trajectory import TrajectoryPlan

__all__ = [
    "DEGREE",
    "FIRMWARE_MAX_PIECES",
    "HEADER",
    "PolyTrajectory",
    "copy_trajectory_plan",
    "fit_keyframed_plan",
    "fit_plan",
    "is_affine_in_beta",
    "read_trajectory_csv",
]

FloatArray = NDArray[np.float64]

SAMPLES_PER_PIECE = 50  # error check: uniform samples per piece, both knots included
FIT_POINTS = 16  # Gauss-Legendre points per piece for the least-squares interior
KNOT_TOL = 1e-8  # allowed knot mismatch in position (m), velocity (m/s), acceleration (m/s^2)
EXACT_TOL = 1e-12  # Q(beta) affine in beta to this (relative) accuracy -> one exact quintic
HEADER = ",".join(["Duration"] + [f"{axis}^{k}" for axis in AXES for k in range(DEGREE + 1)])


@dataclass(frozen=True)
class PolyTrajectory:
    """A drone's piecewise polynomial: durations (n,), coefficients (n, 4, 8) for x, y, z, yaw."""

    agent: str
    durations: FloatArray
    coeffs: FloatArray
    max_error: float = 0.0  # largest sampled deviation from the plan (m)

    @property
    def n_pieces(self) -> int:
        """Number of polynomial pieces (CSV rows)."""
        return int(len(self.durations))

    @property
    def total_duration(self) -> float:
        """Sum of the piece durations (s): T."""
        return float(np.sum(self.durations))

    def evaluate(self, t: ArrayLike, order: int = 0) -> FloatArray:
        """x, y, z (K, 3) or their order-th time derivative at t (s from the start, clamped)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        knots = np.concatenate([[0.0], np.cumsum(self.durations)])
        t = np.clip(t, 0.0, knots[-1])
        k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, self.n_pieces - 1)
        s = t - knots[k]
        return polyval(self.coeffs[k, :3, :], s, order)

    def csv_text(self) -> str:
        """The uav_trajectories CSV: header, then Duration and 32 coefficients per piece."""
        rows = [HEADER]
        for d, c in zip(self.durations, self.coeffs, strict=True):
            values = [float(d), *(float(x) for x in c.reshape(-1))]
            rows.append(",".join(repr(v) for v in values))
        return "\n".join(rows) + "\n"


# ----- polynomial helpers -------------------------------------------------------------------
def _unit_basis() -> tuple[FloatArray, FloatArray]:
    """Monomial coefficients (8, 6) of the quintic Hermite basis on [0, 1], and the 2 bubbles.

    Columns of the first map (p0, p0', p0'', p1, p1', p1'') to coefficients; the bubbles
    u^3 (1-u)^3 and u^4 (1-u)^3 have zero value, slope and curvature at both ends.
    """
    cons = np.zeros((6, 6))  # conditions on degree-5 polynomials
    for k in range(6):
        cons[0, k] = 1.0 if k == 0 else 0.0
        cons[1, k] = 1.0 if k == 1 else 0.0
        cons[2, k] = 2.0 if k == 2 else 0.0
        cons[3, k] = 1.0
        cons[4, k] = k
        cons[5, k] = k * (k - 1)
    herm = np.zeros((DEGREE + 1, 6))
    herm[:6] = np.linalg.solve(cons, np.eye(6))
    cube = np.polynomial.polynomial.polypow([0.0, 1.0], 3)
    one_minus = np.polynomial.polynomial.polypow([1.0, -1.0], 3)
    b1 = np.polynomial.polynomial.polymul(cube, one_minus)
    b2 = np.polynomial.polynomial.polymul(b1, [0.0, 1.0])
    bubbles = np.zeros((DEGREE + 1, 2))
    bubbles[: len(b1), 0] = b1
    bubbles[: len(b2), 1] = b2
    return herm, bubbles


_HERMITE, _BUBBLES = _unit_basis()
_GAUSS_U = 0.5 * (np.polynomial.legendre.leggauss(FIT_POINTS)[0] + 1.0)
_CHECK_U = np.linspace(0.0, 1.0, SAMPLES_PER_PIECE)


def _vander(u: FloatArray) -> FloatArray:
    return u[:, None] ** np.arange(DEGREE + 1)


_FIT_PINV = np.linalg.pinv(_vander(_GAUSS_U) @ _BUBBLES)  # (2, FIT_POINTS)


def _fit_pieces(plan: DeformationPlan, n: int) -> tuple[FloatArray, FloatArray]:
    """Coefficients (N, n, 3, 8) in local time s for n equal pieces, and max error per drone."""
    T, t0 = plan.duration, plan.t0
    h = T / n
    knots = t0 + h * np.arange(n + 1)
    ks = plan.sample(knots)
    p, v, a = ks.positions, ks.velocities * h, ks.accelerations * h**2  # (n+1, N, 3), unit-u
    data = np.stack([p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:]], axis=-1)  # (n, N, 3, 6)
    unit = np.einsum("kc,...c->...k", _HERMITE, data)  # (n, N, 3, 8) coefficients in u
    tg = t0 + h * (np.arange(n)[:, None] + _GAUSS_U[None, :])  # (n, M)
    target = plan.positions(tg.reshape(-1)).reshape(n, FIT_POINTS, -1, 3)  # (n, M, N, 3)
    herm_vals = np.einsum("mk,pnck->pmnc", _vander(_GAUSS_U), unit)
    x = np.einsum("bm,pmnc->pncb", _FIT_PINV, target - herm_vals)  # (n, N, 3, 2)
    unit = unit + np.einsum("kb,pncb->pnck", _BUBBLES, x)
    coeffs = unit / h ** np.arange(DEGREE + 1)  # u = s / h
    coeffs = np.moveaxis(coeffs, 0, 1)  # (N, n, 3, 8)
    return coeffs, _max_error(plan, coeffs, np.full(n, h))


def _max_error(plan: DeformationPlan, coeffs: FloatArray, durations: FloatArray) -> FloatArray:
    """Largest distance (m) per drone between the polynomials and the plan, 50 samples/piece."""
    starts = plan.t0 + np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    s = durations[:, None] * _CHECK_U[None, :]  # (n, S)
    ref = plan.positions((starts[:, None] + s).reshape(-1))  # (n*S, N, 3)
    ref = ref.reshape(len(durations), len(_CHECK_U), -1, 3)
    got = np.einsum("qpck,psk->psqc", coeffs, s[..., None] ** np.arange(DEGREE + 1))
    return np.linalg.norm(got - ref, axis=-1).max(axis=(0, 1))


def is_affine_in_beta(plan: DeformationPlan) -> bool:
    """True when Q(beta) = Q_0 + beta (Q_f - Q_0) (Q_0 = I from the identity): every drone then
    moves on a straight line (a keyframe segment may start from another shape)."""
    t = plan.t0 + plan.duration * np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0])
    s = plan.sample(t)
    q0, qf = s.Q[0], s.Q[-1]
    beta = min_jerk(s.tau)[0][:, None, None]
    lin = q0 + beta * (qf - q0)
    return bool(np.abs(s.Q - lin).max() <= EXACT_TOL * max(1.0, float(np.abs(qf).max())))


def _exact_quintics(plan: DeformationPlan) -> FloatArray:
    """One quintic per drone and axis (N, 1, 3, 8): c0 = r0, c3..c5 = 10, -15, 6 times D/T^k."""
    T = plan.duration
    r0 = plan.positions(plan.t0)
    delta = plan.positions(plan.end_time) - r0  # D = r_i(T) - r_i0 = (Q_f - I)(r_i0 - c) + d
    coeffs = np.zeros((plan.n_drones, 1, 3, DEGREE + 1))
    coeffs[:, 0, :, 0] = r0
    coeffs[:, 0, :, 3] = 10.0 * delta / T**3
    coeffs[:, 0, :, 4] = -15.0 * delta / T**4
    coeffs[:, 0, :, 5] = 6.0 * delta / T**5
    return coeffs


def _check_knots(plan: DeformationPlan, traj: PolyTrajectory, index: int) -> None:
    """Position, velocity and acceleration agree at every knot, and with the plan at both ends."""
    c, d = traj.coeffs[:, :3, :], traj.durations
    for order in range(3):
        ends = polyval(c, d, order)  # (n, 3) at the end of each piece
        starts = polyval(c, np.zeros(len(d)), order)
        scale = max(1.0, float(np.abs(ends).max()))
        jump = np.abs(ends[:-1] - starts[1:]).max() if len(d) > 1 else 0.0
        plan_start = plan.sample(plan.t0)
        plan_end = plan.sample(plan.end_time)
        field_name = ("positions", "velocities", "accelerations")[order]
        err0 = np.abs(starts[0] - getattr(plan_start, field_name)[index]).max()
        err1 = np.abs(ends[-1] - getattr(plan_end, field_name)[index]).max()
        worst = max(float(jump), float(err0), float(err1))
        if worst > KNOT_TOL * scale:
            what = ("position", "velocity", "acceleration")[order]
            raise ExportError(
                f"{traj.agent}: {what} mismatch {worst:.3g} at a knot or an end of the trajectory "
                f"(limit {KNOT_TOL * scale:.3g}); this is a bug in the exporter"
            )


def fit_plan(
    plan: DeformationPlan,
    *,
    max_error: float = 1e-3,
    max_pieces: int = FIRMWARE_MAX_PIECES,
    agents: Sequence[str] | None = None,
) -> list[PolyTrajectory]:
    """Piecewise degree-7 polynomials of every drone's reference (see the module docstring)."""
    if not (np.isfinite(max_error) and max_error > 0):
        raise ExportError(f"max_error: got {max_error!r}, expected a positive length (m)")
    if not (isinstance(max_pieces, (int, np.integer)) and 1 <= max_pieces <= FIRMWARE_MAX_PIECES):
        raise ExportError(
            f"max_pieces: got {max_pieces!r}, expected an integer in 1..{FIRMWARE_MAX_PIECES} "
            "(the firmware stores 31 uncompressed pieces)"
        )
    n_drones = plan.n_drones
    names = list(agents) if agents is not None else [f"cf{i + 1}" for i in range(n_drones)]
    if len(names) != n_drones:
        raise ExportError(f"agents: got {len(names)} names, expected {n_drones}")
    chosen: list[tuple[FloatArray, float] | None] = [None] * n_drones
    if is_affine_in_beta(plan):
        coeffs = _exact_quintics(plan)
        err = _max_error(plan, coeffs, np.array([plan.duration]))
        for i in range(n_drones):
            if err[i] < max_error:
                chosen[i] = (coeffs[i], float(err[i]))
    best = np.full(n_drones, np.inf)
    for n in range(1, max_pieces + 1):
        todo = [i for i in range(n_drones) if chosen[i] is None]
        if not todo:
            break
        coeffs, err = _fit_pieces(plan, n)
        for i in todo:
            best[i] = min(best[i], err[i])
            if err[i] < max_error:
                chosen[i] = (coeffs[i], float(err[i]))
    failed = [i for i in range(n_drones) if chosen[i] is None]
    if failed:
        i = max(failed, key=lambda j: best[j])
        raise ExportError(
            f"{names[i]}: the best fit with {max_pieces} pieces deviates {best[i] * 1e3:.4g} mm "
            f"from the plan, above max_error = {max_error * 1e3:.4g} mm "
            f"({len(failed)} drone(s) fail); raise max_error (the error does not depend on T)"
        )
    out = []
    for i, item in enumerate(chosen):
        assert item is not None
        c, err_i = item
        n = c.shape[0]
        full = np.zeros((n, 4, DEGREE + 1))
        full[:, :3] = c  # yaw stays 0
        traj = PolyTrajectory(names[i], np.full(n, plan.duration / n), full, err_i)
        _check_knots(plan, traj, i)
        out.append(traj)
    return out


def fit_keyframed_plan(
    plan: KeyframedPlan,
    *,
    max_error: float = 1e-3,
    max_pieces: int = FIRMWARE_MAX_PIECES,
    agents: Sequence[str] | None = None,
) -> list[PolyTrajectory]:
    """Pieces of a keyframed plan: each segment fitted alone, a constant piece per hold."""
    names = list(agents) if agents is not None else [f"cf{i + 1}" for i in range(plan.n_drones)]
    n_holds = sum(1 for h in plan.holds if h > 0)
    budget = max_pieces - n_holds - (len(plan.segments) - 1)  # what one segment may take at most
    if budget < 1:
        raise ExportError(
            f"keyframes: {len(plan.segments)} segments and {n_holds} holds need at least "
            f"{len(plan.segments) + n_holds} pieces per drone, more than max_pieces = {max_pieces}"
        )
    fits = []
    for k, seg in enumerate(plan.segments):
        try:
            fits.append(fit_plan(seg, max_error=max_error, max_pieces=budget, agents=names))
        except ExportError as exc:
            raise ExportError(f"keyframes[{k}] (segment {k}): {exc}") from None
    out = []
    for i, name in enumerate(names):
        durations, coeffs, err = [], [], 0.0
        counts = []
        for k, seg in enumerate(plan.segments):
            traj = fits[k][i]
            durations.append(traj.durations)
            coeffs.append(traj.coeffs)
            counts.append(traj.n_pieces)
            err = max(err, traj.max_error)
            if plan.holds[k] > 0:
                rest = np.zeros((1, 4, DEGREE + 1))
                rest[0, :3, 0] = seg.positions(seg.end_time)[i]
                durations.append(np.array([plan.holds[k]]))
                coeffs.append(rest)
        total = sum(len(d) for d in durations)
        if total > max_pieces:
            need = ", ".join(f"segment {k}: {n}" for k, n in enumerate(counts))
            worst = int(np.argmax(counts))
            raise ExportError(
                f"{name}: {total} pieces ({need}; {n_holds} hold pieces) exceed max_pieces = "
                f"{max_pieces} within {max_error * 1e3:.4g} mm; segment {worst} needs the most: "
                "give it fewer strain/rotation changes, split differently or raise max_error"
            )
        out.append(PolyTrajectory(name, np.concatenate(durations), np.concatenate(coeffs), err))
    return out


def read_trajectory_csv(path: str | Path, agent: str | None = None) -> PolyTrajectory:
    """Parse a uav_trajectories CSV back into a PolyTrajectory (the planner's reader).

    Accepts this module's files and Crazyswarm's layout (lower-case or '#' header, trailing
    comma); every problem is an ExportError naming the file, the row and what was expected.
    """
    path = Path(path)
    name = agent or path.stem
    try:
        pieces = read_poly7_csv(path, agent=name)
    except ScenarioError as exc:
        raise ExportError(str(exc)) from None
    return PolyTrajectory(name, np.array(pieces.durations), np.array(pieces.coeffs))


def copy_trajectory_plan(
    plan: TrajectoryPlan, agents: Sequence[str], *, max_pieces: int = FIRMWARE_MAX_PIECES
) -> list[PolyTrajectory]:
    """A trajectory plan's own pieces at absolute positions (no fit: deviation 0)."""
    out = []
    for agent, pieces, offset in zip(agents, plan.pieces, plan.offsets, strict=True):
        if pieces.n_pieces > max_pieces:
            raise ExportError(
                f"{agent}: its trajectory has {pieces.n_pieces} pieces, more than max_pieces = "
                f"{max_pieces} (a Crazyflie's memory holds {FIRMWARE_MAX_PIECES} uncompressed)"
            )
        moved = pieces.shifted(offset)
        out.append(PolyTrajectory(agent, np.array(moved.durations), np.array(moved.coeffs), 0.0))
    return out
