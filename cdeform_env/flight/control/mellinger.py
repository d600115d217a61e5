"""The firmware's Mellinger controller (``controller_mellinger.c``), vectorised over drones.

Its whole law runs at ATTITUDE_RATE (500 Hz) on the setpoint's position, velocity,
acceleration and yaw (Crazyswarm's cmdFullState or the high-level commander):

- force ``F = m (a_sp + g ẑ) + Kp e_p + Kd e_v + Ki ∫e_p`` (per-axis gains and integral
  ranges below, N), ``thrust = massThrust · (F · z_B)`` in PWM;
- desired axes ``z_des = F/|F|``, ``y_des = z_des × x_c / |…|`` with ``x_c`` the yaw heading,
  ``x_des = y_des × z_des``;
- ``e_R = vee(R_desᵀ R − Rᵀ R_des)`` (no ½, as the firmware), ``e_ω = ω_sp − ω`` (rad/s),
  moments ``M = −kR e_R + kω e_ω + ki_m ∫(−e_R) + kd_omega_rp d(e_ω)/dt`` (the last on roll
  and pitch only), in PWM units, each clamped to ±32000.

The firmware writes this in its legacy frame (pitch positive nose up: e_R.y and e_ω.y
negated, then the pitch command negated back); here it is written in the body frame (x
forward, y left, z up) and converted once: ``roll = M_x``, ``pitch = −M_y``, ``yaw = −M_z``,
the same commands the firmware hands to the legacy power distribution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cdeform_env.flight.control.setpoint import FirmwareState, FloatArray, Setpoint

#: physicalConstants.h GRAVITY_MAGNITUDE (the firmware's g; the world may use another).
GRAVITY_MAGNITUDE = 9.81
MOMENT_LIMIT = 32000.0


@dataclass(frozen=True)
class MellingerGains:
    """``controller_mellinger.c`` defaults (identical in Crazyswarm's crazyflieTypes.yaml)."""

    mass: float = 0.032  # kg (Crazyswarm's value for a Crazyflie 2.1 with a deck)
    mass_thrust: float = 132000.0  # PWM per N of collective thrust
    kp_xy: float = 0.4
    kd_xy: float = 0.2
    ki_xy: float = 0.05
    i_range_xy: float = 2.0
    kp_z: float = 1.25
    kd_z: float = 0.4
    ki_z: float = 0.05
    i_range_z: float = 0.4
    kR_xy: float = 70000.0
    kw_xy: float = 20000.0
    ki_m_xy: float = 0.0
    i_range_m_xy: float = 1.0
    kR_z: float = 60000.0
    kw_z: float = 12000.0
    ki_m_z: float = 500.0
    i_range_m_z: float = 1500.0
    kd_omega_rp: float = 200.0


class FirmwareMellinger:
    """The Mellinger controller of N Crazyflies (state: position and moment integrals)."""

    name = "mellinger"

    def __init__(self, n: int, gains: MellingerGains | None = None, attitude_hz: float = 500.0):
        self.n, self.g = int(n), gains or MellingerGains()
        self.dt = 1.0 / attitude_hz
        g = self.g
        self._kp = np.array([g.kp_xy, g.kp_xy, g.kp_z])
        self._kd = np.array([g.kd_xy, g.kd_xy, g.kd_z])
        self._ki = np.array([g.ki_xy, g.ki_xy, g.ki_z])
        self._i_range = np.array([g.i_range_xy, g.i_range_xy, g.i_range_z])
        self._kR = np.array([g.kR_xy, g.kR_xy, g.kR_z])
        self._kw = np.array([g.kw_xy, g.kw_xy, g.kw_z])
        self._ki_m = np.array([g.ki_m_xy, g.ki_m_xy, g.ki_m_z])
        self._i_range_m = np.array([g.i_range_m_xy, g.i_range_m_xy, g.i_range_m_z])
        self._kd_omega = np.array([g.kd_omega_rp, g.kd_omega_rp, 0.0])
        self._g_vec = np.array([0.0, 0.0, GRAVITY_MAGNITUDE])
        self.reset()

    def reset(
        self, state: FirmwareState | None = None, rows: NDArray[np.bool_] | None = None
    ) -> None:
        """``controllerMellingerReset``: integrals and the rate-derivative memory zeroed (of
        the drones ``rows`` (N,) bool only, when given: their rate memory becomes 0, the rate
        error of a drone at rest)."""
        n = self.n
        if rows is None:
            self.i_error = np.zeros((n, 3))
            self.i_error_m = np.zeros((n, 3))
            self.prev_ew: FloatArray | None = None
            return
        self.i_error[rows] = 0.0
        self.i_error_m[rows] = 0.0
        if self.prev_ew is not None:
            self.prev_ew = self.prev_ew.copy()
            self.prev_ew[rows] = 0.0

    def position_tick(self, sp: Setpoint, state: FirmwareState) -> None:
        """Nothing: the whole law runs at the attitude rate."""

    def attitude_tick(
        self, sp: Setpoint, state: FirmwareState
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """One 500 Hz step: ``(thrust, roll, pitch, yaw)`` legacy control (PWM units)."""
        g, dt = self.g, self.dt
        r_err = sp.position - state.position
        v_err = sp.velocity - state.velocity
        integ = np.maximum(self.i_error + r_err * dt, -self._i_range)
        self.i_error = np.minimum(integ, self._i_range)
        if sp.mode == "position":
            yaw_des = np.radians(sp.yaw)
            force = g.mass * (sp.acceleration + self._g_vec)
            force += self._kp * r_err + self._kd * v_err + self._ki * self.i_error
        else:  # unknown mode combination: hover on the z setpoint, current heading
            yaw_des = np.radians(state.attitude[:, 2])
            force = np.zeros((self.n, 3))
            force[:, 2] = (
                g.mass * GRAVITY_MAGNITUDE
                + g.kp_z * r_err[:, 2]
                + g.kd_z * v_err[:, 2]
                + g.ki_z * self.i_error[:, 2]
            )
        rot = state.rotation
        current = (force * rot[:, :, 2]).sum(axis=1)
        r_des = np.empty((self.n, 3, 3))  # columns x_des, y_des, z_des
        z_des = r_des[:, :, 2]
        np.divide(force, np.sqrt((force * force).sum(axis=1))[:, None], out=z_des)
        # y_des = z_des x (cos yaw, sin yaw, 0), normalised
        c, s = np.cos(yaw_des), np.sin(yaw_des)
        y_des = r_des[:, :, 1]
        y_des[:, 0] = -z_des[:, 2] * s
        y_des[:, 1] = z_des[:, 2] * c
        y_des[:, 2] = z_des[:, 0] * s - z_des[:, 1] * c
        y_des /= np.sqrt((y_des * y_des).sum(axis=1))[:, None]
        _cross(y_des, z_des, r_des[:, :, 0])
        m = np.matmul(r_des.transpose(0, 2, 1), rot)
        # vee(R_des^T R - R^T R_des)
        e_r = m[:, (2, 0, 1), (1, 2, 0)] - m[:, (1, 2, 0), (2, 0, 1)]
        omega = np.radians(state.gyro)
        e_w = -omega  # the attitude-rate setpoint of cmdFullState is taken as 0
        d_ew = np.zeros_like(e_w) if self.prev_ew is None else (e_w - self.prev_ew) / dt
        self.prev_ew = e_w
        self.i_error_m = np.minimum(
            np.maximum(self.i_error_m - e_r * dt, -self._i_range_m), self._i_range_m
        )
        moment = -self._kR * e_r + self._kw * e_w + self._ki_m * self.i_error_m
        moment += self._kd_omega * d_ew
        thrust = g.mass_thrust * current
        moment = np.minimum(np.maximum(moment, -MOMENT_LIMIT), MOMENT_LIMIT)
        off = thrust <= 0.0
        if off.any():  # no thrust: no moments, integrals reset
            moment[off] = 0.0
            self.i_error[off] = 0.0
            self.i_error_m[off] = 0.0
        return thrust, moment[:, 0], -moment[:, 1], -moment[:, 2]


def _cross(a: FloatArray, b: FloatArray, out: FloatArray) -> FloatArray:
    """Row-wise a × b into ``out`` (N, 3) (np.cross costs several times more per call)."""
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out
