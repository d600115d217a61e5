"""Unmodelled disturbances of a real flight, as one calibrated random force per drone.

A real Crazyflie hovering under motion capture does not sit still: room air, propeller and motor
imbalance, vibration in the IMU and the onboard attitude estimate's error push it around. None
of these is modelled one by one here; their sum is a force through each drone's centre of mass,
a first-order Gauss-Markov process per axis (stationary std ``sigma`` N, correlation time
``tau`` s, exact discretisation, independent between drones), added to the wind.

``sigma`` is CALIBRATED, not measured: the crazyflie profile's value makes one Crazyflie 2.1
hovering under the onboard Mellinger controller with motion capture show Crazyswarm's published
hover error, 0.58 cm (mean Euclidean error) at 100 Hz position updates (Preiss et al., ICRA
2017, Table II; docs/reference.md §7); ``python bench/fidelity.py`` shows the resulting figure.
``tau`` is an ASSUMPTION (room air and estimate errors wander over about a second).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CALIBRATED_SIGMA", "DEFAULT_TAU", "Disturbance"]

#: N per axis (0.6 % of a Crazyflie 2.1's weight): one drone hovering 20 s under the onboard
#: Mellinger with mocap then shows a mean error of 0.59 cm over seeds 0-3 (0.54 cm at 0.0018 N,
#: 0.24 cm without), against Crazyswarm's 0.58 cm (see the module docstring)
CALIBRATED_SIGMA = 0.002
DEFAULT_TAU = 1.0  # s, ASSUMPTION


class Disturbance:
    """Gauss-Markov force (N, 3) of N drones, one value per control step."""

    def __init__(self, sigma: float, n_drones: int, dt: float, tau: float = DEFAULT_TAU) -> None:
        self.sigma, self.n, self.dt, self.tau = float(sigma), int(n_drones), float(dt), float(tau)
        self._a = math.exp(-self.dt / self.tau)
        self._rng: np.random.Generator | None = None
        self.value = np.zeros((self.n, 3))
        self._first = True

    def reset(self, rng: np.random.Generator) -> None:
        """Draw a stationary initial force from ``rng``."""
        self._rng = rng
        self.value = self.sigma * rng.normal(size=(self.n, 3))
        self._first = True

    def reset_rows(self, rows: np.ndarray, rng: np.random.Generator) -> None:
        """A fresh stationary force for the drones ``rows`` (N,) bool; the others go on."""
        self.value = self.value.copy()
        self.value[rows] = self.sigma * rng.normal(size=(int(np.count_nonzero(rows)), 3))

    def force(self) -> np.ndarray:
        """This control step's force (N, 3) in the world frame; advances the process."""
        if self._rng is None:
            raise RuntimeError("Disturbance.reset(rng) must be called first")
        if not self._first:
            a = self._a
            noise = self._rng.normal(size=(self.n, 3))
            self.value = a * self.value + self.sigma * math.sqrt(1.0 - a * a) * noise
        self._first = False
        return self.value
