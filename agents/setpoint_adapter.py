"""Fly a world-velocity follower through ``setpoint`` actions (the env's default action type).

A follower trained on ``velocity`` actions (cflib's world velocity setpoint, through the
onboard PID's velocity, attitude and rate loops) can fly an env whose actions are full-state
setpoints: with the onboard PID selected, the firmware's position loop turns a position
setpoint into the velocity setpoint ``Kp (p_sp - p) + Ki integral(p_sp - p)`` (its feed-forward
fields are ignored), so the setpoint

    p_sp = p_est + (v - Ki I) / Kp,   I = sum over control steps of (p_sp - p_est) dt

asks the onboard PID for the velocity v the follower wanted, with the adapter's running copy I
of the firmware's position integral cancelling its Ki term (z only: the firmware's x, y Ki is
0). Residual differences: the drone moves during the control step while the setpoint stays
(a few % of v at 50 Hz), and the firmware's 1.1 m/s clamp (velocity actions are within 1 m/s).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from cdeform_env.flight.control.pid_controller import POS_KI, POS_KP
from cdeform_env.flight.env.actions import VELOCITY_MAX

__all__ = ["VelocityToSetpoint"]

FloatArray = NDArray[np.float64]


class VelocityToSetpoint:
    """Velocity actions in [-1, 1] (x VELOCITY_MAX m/s) -> ``setpoint`` actions (M, 10)."""

    def __init__(self, env: Any, n_agents: int) -> None:
        env.onboard_controller = "pid"  # its position loop is what turns p_sp into v
        self.kp = np.asarray(POS_KP, dtype=float)
        self.ki = np.asarray(POS_KI, dtype=float)
        self.dt = float(env.control_dt)
        self.integral = np.zeros((n_agents, 3))
        self.last = np.zeros((n_agents, 3))  # the follower's own last velocity action

    def reset(self) -> None:
        """New episode: the firmware's integrators restart at zero."""
        self.integral[:] = 0.0
        self.last[:] = 0.0

    def setpoints(
        self, velocity: FloatArray, position: FloatArray, idx: NDArray[np.intp]
    ) -> FloatArray:
        """Setpoints (M, 10) for velocity actions (M, 3) of the agents ``idx`` at their
        estimated positions (M, 3); remembers them as the agents' last velocity actions."""
        v = np.clip(velocity, -1.0, 1.0) * VELOCITY_MAX
        offset = (v - self.ki * self.integral[idx]) / self.kp
        self.integral[idx] += offset * self.dt
        self.last[idx] = np.clip(velocity, -1.0, 1.0)
        out = np.zeros((len(v), 10))
        out[:, 0:3] = position + offset
        out[:, 3:6] = v  # ignored by the PID; a true statement of the intended velocity
        return out
