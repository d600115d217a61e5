"""The firmware's PID controller (``controller_pid.c``, ``position_controller_pid.c``,
``attitude_pid_controller.c``) with its default gains (``platform_defaults_cf2.h``), vectorised.

Two rates, as onboard: :meth:`FirmwarePid.position_tick` at POSITION_RATE (100 Hz) runs the
position PID (body-yaw-aligned x, y; world z; output = velocity setpoint, limited to 1.0 m/s
× velMaxOverhead 1.1) and the velocity PID (roll/pitch setpoints in degrees, limited to 20°;
thrust = 1000 × vz-PID output + thrustBase 36000, at least thrustMin 20000, at most 65535);
:meth:`FirmwarePid.attitude_tick` at ATTITUDE_RATE (500 Hz) runs the attitude PID (deg →
deg/s) and the rate PID (deg/s → int16 commands) and returns the legacy control.

In ``position`` mode the position PID overwrites the velocity setpoint, so the velocity and
acceleration of the setpoint are ignored: the PID has no feed-forward and lags a moving
reference by roughly 1/Kp = 0.5 s (docs/reference.md §6).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cdeform_env.flight.control.pid_law import PidAxes, wrap_degrees
from cdeform_env.flight.control.power import INT16_MAX, PWM_MAX
from cdeform_env.flight.control.setpoint import FirmwareState, FloatArray, Setpoint

# platform_defaults_cf2.h / position_controller_pid.c defaults
POS_KP, POS_KI = (2.0, 2.0, 2.0), (0.0, 0.0, 0.5)
VEL_MAX, VEL_MAX_OVERHEAD = 1.0, 1.10
VEL_KP, VEL_KI = (25.0, 25.0, 25.0), (1.0, 1.0, 15.0)
RP_LIMIT, RP_LIMIT_OVERHEAD = 20.0, 1.10  # deg
THRUST_SCALE, THRUST_BASE, THRUST_MIN_PWM = 1000.0, 36000.0, 20000.0
ATT_KP, ATT_KI, ATT_KD = (6.0, 6.0, 6.0), (3.0, 3.0, 1.0), (0.0, 0.0, 0.35)
ATT_I_LIMIT = (20.0, 20.0, 360.0)
RATE_KP, RATE_KI, RATE_KD = (250.0, 250.0, 120.0), (500.0, 500.0, 16.7), (2.5, 2.5, 0.0)
RATE_I_LIMIT = (33.3, 33.3, 166.7)


class FirmwarePid:
    """The PID controller of N Crazyflies; state of every integrator kept per drone."""

    name = "pid"

    def __init__(self, n: int, position_hz: float = 100.0, attitude_hz: float = 500.0) -> None:
        self.n = int(n)
        pdt, adt = 1.0 / position_hz, 1.0 / attitude_hz
        vlim = VEL_MAX * VEL_MAX_OVERHEAD
        self.pos = PidAxes(n, pdt, POS_KP, POS_KI, output_limit=vlim)
        self.vel = PidAxes(
            n,
            pdt,
            VEL_KP,
            VEL_KI,
            output_limit=(RP_LIMIT * RP_LIMIT_OVERHEAD,) * 2 + (PWM_MAX / 2 / THRUST_SCALE,),
        )
        self.att = PidAxes(n, adt, ATT_KP, ATT_KI, ATT_KD, i_limit=ATT_I_LIMIT, yaw_axes=(2,))
        self.rate = PidAxes(n, adt, RATE_KP, RATE_KI, RATE_KD, i_limit=RATE_I_LIMIT)
        self.attitude_dt = adt
        self.thrust = np.zeros(n)  # actuatorThrust (PWM), updated at the position rate
        self.att_desired = np.zeros((n, 3))  # attitudeDesired: roll, pitch (legacy), yaw, deg

    def reset(self, state: FirmwareState, rows: NDArray[np.bool_] | None = None) -> None:
        """``controllerPidReinitialize``: integrators zeroed, filters at the current state
        (of the drones ``rows`` (N,) bool only, when given)."""
        self.pos.reset(_body_position(state.position, state.attitude[:, 2]), mask=rows)
        self.vel.reset(mask=rows)
        self.att.reset(state.attitude, mask=rows)
        self.rate.reset(mask=rows)
        if rows is None:
            self.att_desired = state.attitude.copy()
            self.thrust = np.zeros(self.n)
        else:
            self.att_desired[rows] = state.attitude[rows]
            self.thrust[rows] = 0.0

    def position_tick(self, sp: Setpoint, state: FirmwareState) -> None:
        """``positionController`` + ``velocityController``: thrust and roll/pitch setpoints."""
        yaw = np.radians(state.attitude[:, 2])
        c, s = np.cos(yaw), np.sin(yaw)
        if sp.mode == "position":
            body_sp = _body_position(sp.position, state.attitude[:, 2])
            body = _body_position(state.position, state.attitude[:, 2])
            vel_sp = self.pos.update(body_sp, body)
        else:  # modeVelocity: the world velocity rotated into the yaw-aligned frame
            v = sp.velocity
            vel_sp = np.stack([v[:, 0] * c + v[:, 1] * s, v[:, 1] * c - v[:, 0] * s, v[:, 2]], 1)
        v = state.velocity
        body_vel = np.stack([v[:, 0] * c + v[:, 1] * s, -v[:, 0] * s + v[:, 1] * c, v[:, 2]], 1)
        out = self.vel.update(vel_sp, body_vel)
        self.att_desired[:, 1] = np.clip(-out[:, 0], -RP_LIMIT, RP_LIMIT)  # pitch
        self.att_desired[:, 0] = np.clip(-out[:, 1], -RP_LIMIT, RP_LIMIT)  # roll
        thrust = out[:, 2] * THRUST_SCALE + THRUST_BASE
        self.thrust = np.clip(np.maximum(thrust, THRUST_MIN_PWM), 0.0, PWM_MAX)

    def attitude_tick(
        self, sp: Setpoint, state: FirmwareState
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Attitude and rate PIDs: ``(thrust, roll, pitch, yaw)`` legacy control (PWM, int16)."""
        if sp.mode == "position":
            self.att_desired[:, 2] = wrap_degrees(sp.yaw)
        else:  # yaw modeVelocity: the yaw setpoint integrates the commanded rate
            self.att_desired[:, 2] = wrap_degrees(
                self.att_desired[:, 2] + sp.yaw_rate * self.attitude_dt
            )
        thrust = self.thrust
        if sp.mode == "attitude":  # z modeDisable, x/y disabled: raw thrust and angles
            thrust = np.clip(sp.thrust, 0.0, PWM_MAX)
            self.att_desired[:, 0] = sp.roll
            self.att_desired[:, 1] = sp.pitch
        rate_sp = self.att.update(self.att_desired, state.attitude)
        gyro = state.gyro * np.array([1.0, -1.0, 1.0])  # legacy pitch rate is -gyro.y
        out = self.rate.update(rate_sp, gyro)
        out = np.trunc(np.clip(out, -INT16_MAX, INT16_MAX))  # saturateSignedInt16
        off = thrust == 0.0
        if off.any():  # motors off: no attitude output, the controller reinitialised
            out[off] = 0.0
            self.pos.reset(_body_position(state.position, state.attitude[:, 2]), mask=off)
            self.vel.reset(mask=off)
            self.att.reset(state.attitude, mask=off)
            self.rate.reset(mask=off)
            self.att_desired[off, :2] = state.attitude[off, :2]
        return thrust, out[:, 0], out[:, 1], -out[:, 2]


def _body_position(pos: FloatArray, yaw_deg: FloatArray) -> FloatArray:
    """World x, y rotated into the yaw-aligned frame; z unchanged (position_controller_pid.c)."""
    yaw = np.radians(yaw_deg)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([pos[:, 0] * c + pos[:, 1] * s, -pos[:, 0] * s + pos[:, 1] * c, pos[:, 2]], 1)
