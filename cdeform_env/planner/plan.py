"""A deformation plan: every drone's reference position, velocity and acceleration at any time.

r_i(t) = c + Q(t) (r_i0 - c) + d(t), Q = R(t) E(t). E's principal strains and shear angles, R's
3-2-1 angles and d move from identity to their final values along the minimum-jerk beta(tau),
tau = (t - t0) / T. Derivatives are exact (chain rule through beta), not finite differences.
A plan may start from another shape than the identity (``start_*``): that is one segment of a
keyframed plan (planner.keyframes), which goes from the previous keyframe to the next.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from cdeform_env.planner.deformation import min_jerk, rotation_path, strain_path

FloatArray = NDArray[np.float64]

# Kinematic limits of a Crazyflie under its firmware's cascaded PID (reference.md §3): the
# position loop caps the velocity setpoint at 1 m/s and the velocity loop caps tilt at 20 deg.
FIRMWARE_V_MAX = 1.0
FIRMWARE_TILT_LIMIT = np.deg2rad(20.0)
GRAVITY = 9.8
FIRMWARE_A_MAX = GRAVITY * float(np.tan(FIRMWARE_TILT_LIMIT))


@dataclass(frozen=True)
class PlanSample:
    """The plan evaluated at one time (scalar t) or K times (leading axis K on every field)."""

    t: FloatArray
    tau: FloatArray
    E: FloatArray
    Q: FloatArray
    d: FloatArray
    strains: FloatArray  # principal strains, descending
    angles: FloatArray  # shear-deformation angles (phi, theta, psi)
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray


class SampleShortcuts:
    """``positions``, ``velocities``, ``accelerations`` (t) of any plan with ``sample(t)``."""

    def positions(self, t: ArrayLike) -> FloatArray:
        """Reference positions (..., N, 3) at time(s) t."""
        return self.sample(t).positions

    def velocities(self, t: ArrayLike) -> FloatArray:
        """Reference velocities (..., N, 3) at time(s) t, exact."""
        return self.sample(t).velocities

    def accelerations(self, t: ArrayLike) -> FloatArray:
        """Reference accelerations (..., N, 3) at time(s) t, exact."""
        return self.sample(t).accelerations


@dataclass(frozen=True)
class DeformationPlan(SampleShortcuts):
    """Homogeneous deformation of N particles from identity to (E_f, R_f, d_f) over [t0, t0 + T]."""

    initial_positions: FloatArray
    final_strains: FloatArray
    final_angles: FloatArray
    duration: float
    t0: float = 0.0
    rotation: FloatArray = field(default_factory=lambda: np.zeros(3))
    translation: FloatArray = field(default_factory=lambda: np.zeros(3))
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    start_strains: FloatArray = field(default_factory=lambda: np.ones(3))
    start_angles: FloatArray = field(default_factory=lambda: np.zeros(3))
    start_rotation: FloatArray = field(default_factory=lambda: np.zeros(3))
    start_translation: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in (
            "initial_positions",
            "final_strains",
            "final_angles",
            "rotation",
            "translation",
            "center",
            "start_strains",
            "start_angles",
            "start_rotation",
            "start_translation",
        ):
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.initial_positions.ndim != 2 or self.initial_positions.shape[1] != 3:
            raise ValueError(
                f"initial_positions: got shape {self.initial_positions.shape}, expected (N, 3)"
            )
        if not self.duration > 0:
            raise ValueError(f"duration: got {self.duration!r}, expected a positive number")

    @property
    def n_drones(self) -> int:
        """Number of particles (drones)."""
        return int(self.initial_positions.shape[0])

    @property
    def end_time(self) -> float:
        """t0 + T: after this the final shape holds."""
        return float(self.t0 + self.duration)

    def _tau_path(self, tau: FloatArray) -> tuple[FloatArray, ...]:
        """Q, d and the positions with their tau-derivatives (unscaled by T)."""
        beta, db, ddb = min_jerk(tau)
        e0, e1, e2, eps = strain_path(
            self.final_angles, self.final_strains, beta, self.start_angles, self.start_strains
        )
        r0, r1, r2 = rotation_path(self.rotation, beta, self.start_rotation)
        d0, dd = self.start_translation, self.translation - self.start_translation
        # Q(beta) = R E, then chain rule to tau: dQ/dtau = Q' b', d2Q/dtau2 = Q'' b'^2 + Q' b''
        q0 = r0 @ e0
        q1 = r1 @ e0 + r0 @ e1
        q2 = r2 @ e0 + 2.0 * r1 @ e1 + r0 @ e2
        dq = q1 * db[..., None, None]
        ddq = q2 * (db**2)[..., None, None] + q1 * ddb[..., None, None]
        rel = self.initial_positions - self.center  # (N, 3)
        pos = (
            self.center
            + np.einsum("...ij,nj->...ni", q0, rel)
            + (d0 + beta[..., None] * dd)[..., None, :]
        )
        vel = np.einsum("...ij,nj->...ni", dq, rel) + (db[..., None] * dd)[..., None, :]
        acc = np.einsum("...ij,nj->...ni", ddq, rel) + (ddb[..., None] * dd)[..., None, :]
        return e0, q0, beta, eps, pos, vel, acc

    def sample(self, t: ArrayLike) -> PlanSample:
        """Evaluate the plan at time(s) t (s): E, Q, d, strains, angles, each drone's r, r', r''."""
        t = np.asarray(t, dtype=float)
        tau = (t - self.t0) / self.duration
        e0, q0, beta, eps, pos, vel, acc = self._tau_path(tau)
        return PlanSample(
            t=t,
            tau=np.clip(tau, 0.0, 1.0),
            E=e0,
            Q=q0,
            d=self.start_translation
            + beta[..., None] * (self.translation - self.start_translation),
            strains=-np.sort(-eps, axis=-1),
            angles=self.start_angles + beta[..., None] * (self.final_angles - self.start_angles),
            positions=pos,
            velocities=vel / self.duration,
            accelerations=acc / self.duration**2,
        )

    def min_strain(self) -> float:
        """Smallest principal strain over the whole plan.

        Each strain moves monotonically from its start (1) to its final value and E(t)'s
        eigenvalues are those strains (L is orthogonal), so the minimum over time is
        min(min eps_start, min eps_f) exactly.
        """
        return float(min(self.start_strains.min(), self.final_strains.min()))

    def with_duration(self, duration: float) -> DeformationPlan:
        """The same path flown in a different time T (the path depends on tau only)."""
        return replace(self, duration=duration)

    def with_times(self, t0: float, duration: float) -> DeformationPlan:
        """The same path started at ``t0`` and flown in ``duration`` (a keyframe's segment)."""
        return replace(self, t0=t0, duration=duration)

    def with_positions(self, positions: ArrayLike) -> DeformationPlan:
        """The same deformation applied to other initial positions (N', 3)."""
        return replace(self, initial_positions=np.asarray(positions, dtype=float))

    def peak_tau_derivatives(self, samples: int = 2001) -> tuple[float, float]:
        """max over drones and tau of |dr/dtau| and |d2r/dtau2| (sampled, then refined locally)."""
        tau = np.linspace(0.0, 1.0, samples)
        _, _, _, _, _, vel, acc = self._tau_path(tau)
        peaks = []
        for arr, order in ((vel, 5), (acc, 6)):
            norms = np.linalg.norm(arr, axis=-1)  # (K, N)
            k, n = np.unravel_index(int(np.argmax(norms)), norms.shape)
            best = float(norms[k, n])
            lo, hi = tau[max(k - 1, 0)], tau[min(k + 1, samples - 1)]

            def neg(x: float, n: int = int(n), order: int = order) -> float:
                out = self._tau_path(np.array(x))[order]
                return -float(np.linalg.norm(out[n]))

            if hi > lo:
                res = minimize_scalar(
                    neg, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
                )
                best = max(best, -float(res.fun))
            peaks.append(best)
        return peaks[0], peaks[1]

    def min_duration(self, v_max: float = FIRMWARE_V_MAX, a_max: float = FIRMWARE_A_MAX) -> float:
        """Kinematic T* = max(max|r'|/v_max, sqrt(max|r''|/a_max)): the fastest feasible flight.

        Because r' = dr/dtau / T and r'' = d2r/dtau2 / T^2, no bisection is needed.
        """
        if not (v_max > 0 and a_max > 0):
            raise ValueError(f"v_max, a_max: got {v_max!r}, {a_max!r}, expected positive numbers")
        dv, da = self.peak_tau_derivatives()
        return float(max(dv / v_max, np.sqrt(da / a_max)))
