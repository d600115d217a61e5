"""The flight stack each Crazyflie runs onboard, for N drones, at the firmware's loop rates.

One :meth:`OnboardStack.step` is one physics step. Onboard, ``stabilizer.c`` ticks at 1 kHz
and runs the estimator every tick, the controller's attitude part at ATTITUDE_RATE (500 Hz)
and its position part at POSITION_RATE (100 Hz) (``stabilizer_types.h`` RATE_DO_EXECUTE),
the power distribution every tick on the last control. Here the physics rate must be a
multiple of 500 Hz; the loops run on the same ticks as onboard, the motors hold the last
command in between. The selected controller (``stabilizer.controller``: ``pid`` or
``mellinger``) flies ``position`` setpoints; ``velocity`` and ``attitude`` setpoints go
through the PID's loops whatever is selected (the Mellinger controller would only hover on
them).

The controllers read a :class:`~cdeform_env.flight.control.setpoint.FirmwareState`: position
and velocity from the estimator (:class:`~cdeform_env.flight.estimation.kalman.OnboardEstimator`,
or the truth with ``perfect`` positioning), attitude and body rates from the IMU (taken as
exact: the onboard attitude estimate is within about a degree). The env runs the estimator and
hands its output to :meth:`OnboardStack.step`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cdeform_env.flight.control.mellinger import (
    GRAVITY_MAGNITUDE,
    FirmwareMellinger,
    MellingerGains,
)
from cdeform_env.flight.control.pid_controller import THRUST_BASE, FirmwarePid
from cdeform_env.flight.control.power import (
    legacy_power_distribution,
    pwm_to_thrust,
    thrust_per_pwm,
    thrust_to_rpm,
)
from cdeform_env.flight.control.setpoint import (
    SETPOINT_MODES,
    FirmwareState,
    FloatArray,
    Setpoint,
)
from cdeform_env.flight.drone_models import DroneModel

__all__ = ["ATTITUDE_RATE", "ONBOARD_CONTROLLERS", "POSITION_RATE", "OnboardStack"]

#: stabilizer_types.h rates (Hz).
ATTITUDE_RATE = 500
POSITION_RATE = 100
ONBOARD_CONTROLLERS = ("pid", "mellinger")


class OnboardStack:
    """Controller + power distribution of N drones at the firmware rates (a physics step a call)."""

    def __init__(
        self,
        model: DroneModel,
        n: int,
        physics_hz: int,
        controller: str = "mellinger",
    ) -> None:
        if physics_hz % ATTITUDE_RATE:
            raise ValueError(
                f"physics_hz must be a multiple of the firmware's {ATTITUDE_RATE} Hz attitude "
                f"rate to run the onboard loops, got {physics_hz}"
            )
        self.model, self.n, self.physics_hz = model, int(n), int(physics_hz)
        self.attitude_every = physics_hz // ATTITUDE_RATE
        self.position_every = physics_hz // POSITION_RATE
        gains = MellingerGains(
            mass=model.firmware_mass,
            mass_thrust=MellingerGains.mass_thrust * 0.12 / model.max_thrust_per_motor,
        )
        self.controllers = {"pid": FirmwarePid(n), "mellinger": FirmwareMellinger(n, gains)}
        self.select(controller)
        self.setpoint = Setpoint.hover(np.zeros((n, 3)))
        self.rpm = np.zeros((n, 4))
        self.pwm = np.zeros((n, 4))
        self._tick = 0

    def select(self, controller: str) -> None:
        """Choose the onboard controller (the firmware's ``stabilizer.controller`` parameter)."""
        if controller not in ONBOARD_CONTROLLERS:
            raise ValueError(
                f"onboard controller: got {controller!r}, expected one of {ONBOARD_CONTROLLERS}"
            )
        self.controller_name = controller

    @property
    def controller(self) -> FirmwarePid | FirmwareMellinger:
        """The controller flying the current setpoint."""
        if self.setpoint.mode != "position":
            return self.controllers["pid"]
        return self.controllers[self.controller_name]

    def reset(
        self, state: FirmwareState, hover_pwm: FloatArray, rows: NDArray[np.bool_] | None = None
    ) -> None:
        """Start hovering at ``state.position`` after take-off, integrators settled.

        ``hover_pwm`` (N,) is each drone's true hover command (its mass and thrust constant as
        the world has them): the integrators take the values a hover of a few seconds leaves
        them with (the PID's z-velocity integral, the Mellinger z integral within its range),
        as a real flight's trajectory starts after take-off and hover. ``rows`` (N,) bool
        restarts only those drones (a vector env resetting some teams; the loop ticks go on).
        """
        hover_pwm = np.asarray(hover_pwm, dtype=float)
        pid, mel = self.controllers["pid"], self.controllers["mellinger"]
        sel = slice(None) if rows is None else rows
        if rows is None:
            self.setpoint = Setpoint.hover(state.position)
        else:
            fresh, old = vars(Setpoint.hover(state.position, self.setpoint.mode)), self.setpoint
            for name, value in fresh.items():
                if name != "mode":  # copies: the old arrays may be the caller's action rows
                    kept = np.array(getattr(old, name), dtype=float)
                    kept[rows] = value[rows]
                    fresh[name] = kept
            self.setpoint = Setpoint(**fresh)
        pid.reset(state, rows)
        mel.reset(state, rows)
        # PID: 1000 * (Ki_vz * integ) + thrustBase = hover PWM
        pid.vel.integ[sel, 2] = (hover_pwm[sel] - THRUST_BASE) / (1000.0 * pid.vel.ki[2])
        pid.thrust[sel] = hover_pwm[sel]
        # Mellinger: massThrust * (m g + ki_z i_z) = hover PWM, i_z within its range
        g = mel.g
        force = hover_pwm[sel] / g.mass_thrust
        mel.i_error[sel, 2] = np.clip(
            (force - g.mass * GRAVITY_MAGNITUDE) / g.ki_z, -g.i_range_z, g.i_range_z
        )
        pwm = np.repeat(hover_pwm[:, None], 4, axis=1)
        rpm = thrust_to_rpm(pwm_to_thrust(pwm, self.model), self.model)
        if rows is None:
            self.pwm, self.rpm = pwm, rpm
            self._tick = 0
        else:
            self.pwm, self.rpm = self.pwm.copy(), self.rpm.copy()
            self.pwm[rows], self.rpm[rows] = pwm[rows], rpm[rows]

    def command(self, setpoint: Setpoint) -> None:
        """The setpoint to fly from the next step on (as a radio packet sets it)."""
        if setpoint.mode not in SETPOINT_MODES:
            raise ValueError(
                f"setpoint mode: got {setpoint.mode!r}, expected one of {SETPOINT_MODES}"
            )
        self.setpoint = setpoint

    def step(self, state: FirmwareState) -> FloatArray:
        """One physics step: the controller loops due at this tick, motors. Rotor speeds (N, 4).

        ``state`` is what the firmware knows (the estimate); it is read only on due ticks.
        """
        tick = self._tick
        self._tick += 1
        due_pos = tick % self.position_every == 0
        due_att = tick % self.attitude_every == 0
        if not (due_pos or due_att):
            return self.rpm
        ctrl, sp = self.controller, self.setpoint
        if due_pos:
            ctrl.position_tick(sp, state)
        if due_att:
            thrust, roll, pitch, yaw = ctrl.attitude_tick(sp, state)
            self.pwm = legacy_power_distribution(thrust, roll, pitch, yaw)
            self.rpm = thrust_to_rpm(pwm_to_thrust(self.pwm, self.model), self.model)
        return self.rpm

    def hover_pwm(self, mass: FloatArray, kf_scale: FloatArray) -> FloatArray:
        """Per-motor PWM that holds drones of ``mass`` (N,) and thrust scale ``kf_scale`` up."""
        return mass * self.model.g / (4.0 * thrust_per_pwm(self.model) * kf_scale)
