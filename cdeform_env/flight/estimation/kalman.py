"""The onboard position/velocity estimate: the firmware's Kalman filter, reduced to what it
does to position and velocity, vectorised over drones and axes.

crazyflie-firmware (``estimator_kalman.c``, ``kalman_core.c``, ``mm_position.c``;
docs/reference.md §6, §7): the filter predicts at PREDICT_RATE = 100 Hz from the IMU
(accelerometer) and fuses each external position measurement as three scalar updates with
the measurement's standard deviation (``extPosStdDev`` = 0.01 m for motion capture). Its
process noise adds ``(procNoiseAcc · dt²)²`` to each position variance and
``(procNoiseAcc · dt)²`` to each velocity variance per prediction (procNoiseAcc_xy 0.5,
procNoiseAcc_z 1.0, procNoiseVel = procNoisePos = 0). Measurements are fused when they arrive,
``latency`` seconds after they were taken, WITHOUT compensating the delay (the firmware does
not), so the estimate lags the truth by about the latency.

Reduction: the firmware's filter also estimates attitude errors and keeps velocity in the
body frame; here attitude is taken from the IMU directly and the state per axis is
``[p, v]`` in the world frame, predicted with the measured world acceleration (true
acceleration + accelerometer noise + a per-episode bias). With one measurement rate and one
noise level for all drones the covariance (2×2 per axis) is the same for every drone, so it
is propagated once and the gains applied to all drones at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: estimator_kalman.c PREDICT_RATE (Hz).
PREDICT_RATE = 100
#: kalman_core_params_defaults.h procNoiseAcc_xy, procNoiseAcc_z (m/s²).
PROC_NOISE_ACC = (0.5, 0.5, 1.0)
#: kalman_core_params_defaults.h stdDevInitialPosition_xy/_z (m), stdDevInitialVelocity (m/s).
INITIAL_STD_POSITION = (100.0, 100.0, 1.0)
INITIAL_STD_VELOCITY = 0.01


class MeasurementNoise(Protocol):
    """A positioning system's measurements (positioning.PositioningNoise)."""

    def reset(self, rng: np.random.Generator, n: int) -> None:
        """Start an episode for ``n`` drones."""

    def sample(self, true_position: NDArray[np.float64], rng: np.random.Generator) -> NDArray:
        """One measurement (N, 3) of the true positions."""


@dataclass(frozen=True)
class EstimatorConfig:
    """How measurements reach the filter and what the filter assumes of them."""

    measurement_hz: float  # rate of external position measurements
    latency: float  # s, from sampling to fusion (mocap/radio or UWB pipeline)
    measurement_std: float  # m, the filter's assumed std (extPosStdDev for mocap)
    accel_noise: float  # m/s², white accelerometer noise per prediction
    accel_bias: float  # m/s², per-episode accelerometer bias std (world frame)


class OnboardEstimator:
    """Position and velocity estimates of N drones as their onboard filters give them."""

    def __init__(
        self, n: int, physics_hz: int, config: EstimatorConfig, noise: MeasurementNoise
    ) -> None:
        self.n, self.physics_hz, self.config, self.noise = int(n), int(physics_hz), config, noise
        if physics_hz % PREDICT_RATE:
            raise ValueError(f"physics_hz must be a multiple of {PREDICT_RATE}, got {physics_hz}")
        self.predict_every = physics_hz // PREDICT_RATE
        self.measure_every = max(1, round(physics_hz / config.measurement_hz))
        self.delay_steps = int(round(config.latency * physics_hz))
        self.dt = 1.0 / PREDICT_RATE
        self.position = np.zeros((self.n, 3))
        self.velocity = np.zeros((self.n, 3))
        self._history = np.zeros((self.delay_steps + 1, self.n, 3))
        self._step = 0

    def reset(self, rng: np.random.Generator, position: FloatArray, velocity: FloatArray) -> None:
        """Start at rest at the initial position (the take-off state), history filled with it.

        The covariance starts at the firmware's initial values and is run to its steady state
        over a simulated hover (prediction + fusion without data), as a real flight would have
        done before its trajectory starts.
        """
        self._rng = rng
        self.noise.reset(rng, self.n)
        self.position = np.array(position, dtype=float)
        self.velocity = np.array(velocity, dtype=float)
        self._history[:] = self.position
        self._v_prev = self.velocity.copy()
        cfg = self.config
        self._bias = cfg.accel_bias * rng.normal(size=(self.n, 3)) if cfg.accel_bias else 0.0
        self._P = np.zeros((3, 2, 2))
        self._P[:, 0, 0] = np.square(INITIAL_STD_POSITION)
        self._P[:, 1, 1] = INITIAL_STD_VELOCITY**2
        fusions = max(1, round(self.predict_every / self.measure_every))
        for _ in range(10 * PREDICT_RATE):  # 10 s of hover: the covariance settles
            self._predict_cov()
            self._fuse_cov(fusions)
        self._step = 0

    def _predict_cov(self) -> None:
        dt = self.dt
        f = np.array([[1.0, dt], [0.0, 1.0]])
        p = f @ self._P @ f.T
        q = np.asarray(PROC_NOISE_ACC)
        p[:, 0, 0] += (q * dt * dt) ** 2
        p[:, 1, 1] += (q * dt) ** 2
        self._P = p

    def _fuse_cov(self, count: int = 1) -> NDArray[np.float64]:
        """Scalar position updates on the shared covariance; returns the last gains (3, 2)."""
        r = self.config.measurement_std**2
        k = np.zeros((3, 2))
        for _ in range(count):
            p = self._P
            s = p[:, 0, 0] + r
            k = p[:, :, 0] / s[:, None]
            self._P = p - k[:, :, None] * p[:, None, 0, :]
        return k

    def reset_rows(
        self,
        rows: NDArray[np.bool_],
        rng: np.random.Generator,
        position: FloatArray,
        velocity: FloatArray,
    ) -> None:
        """Restart the drones ``rows`` (N,) bool at ``position``, ``velocity`` (N, 3; only those
        rows read) with fresh accelerometer biases and positioning noise drawn from ``rng``;
        the other drones, the shared covariance and the loop ticks go on (a vector env
        resetting some of its teams)."""
        k = int(np.count_nonzero(rows))
        self.position = self.position.copy()
        self.velocity = self.velocity.copy()
        self.position[rows] = position[rows]
        self.velocity[rows] = velocity[rows]
        self._history[:, rows] = position[rows]
        self._v_prev = np.array(self._v_prev, dtype=float)
        self._v_prev[rows] = velocity[rows]
        cfg = self.config
        if cfg.accel_bias:
            self._bias = np.array(self._bias, dtype=float)
            self._bias[rows] = cfg.accel_bias * rng.normal(size=(k, 3))
        self.noise.reset_rows(rows, rng)

    def step(self, true_position: FloatArray, true_velocity: FloatArray) -> None:
        """Advance one physics step: record the truth, predict at 100 Hz, fuse measurements."""
        self._step += 1
        hist = self._history  # ring buffer: slot step % len holds the truth of that step
        slot = self._step % len(hist)
        hist[slot] = true_position
        if self._step % self.predict_every == 0:
            acc = (true_velocity - self._v_prev) / self.dt
            self._v_prev = np.array(true_velocity, dtype=float)
            cfg = self.config
            if cfg.accel_noise:
                acc = acc + cfg.accel_noise * self._rng.normal(size=(self.n, 3))
            acc = acc + self._bias
            dt = self.dt
            self.position = self.position + self.velocity * dt + 0.5 * acc * dt * dt
            self.velocity = self.velocity + acc * dt
            self._predict_cov()
        if self._step % self.measure_every == 0:
            z = self.noise.sample(hist[(slot + 1) % len(hist)], self._rng)  # delay_steps ago
            k = self._fuse_cov()  # (3 axes, [pos, vel])
            innov = z - self.position
            self.position = self.position + k[:, 0] * innov
            self.velocity = self.velocity + k[:, 1] * innov
