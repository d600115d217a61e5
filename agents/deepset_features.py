"""The `deepset` follower's inputs and its residual: own tracking features + a neighbour set.

Own features (fixed scales, no running statistics, so a policy file is self-contained): tracking
error, velocity error, the reference's velocity and acceleration, attitude, height, a leaky
integral of the tracking error (the residual's memory of slow biases such as an unknown mass)
and the residual sent at the previous step. Neighbour features: one row per neighbour of the
observation's ``neighbors`` field (relative position and velocity, scaled, plus the horizontal
distance) and a mask that is 0 for the zero-padded rows. The policy pools the rows with a sum
after a shared per-neighbour network (Neural-Swarm's deep set, Shi et al., ICRA 2020), so its
output does not depend on the order of the neighbours, and sums add like interaction forces.

The action is a bounded RESIDUAL on the firmware setpoint: ``[ref_pos + RES_POS a[0:3],
ref_vel, ref_acc + RES_ACC a[3:6], yaw 0]`` for a in [-1, 1]^6, flown by the onboard Mellinger
controller. a = 0 is exactly the `mellinger` follower.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACTION_DIM",
    "NEIGHBOR_DIM",
    "OWN_DIM",
    "OWN_FEATURES",
    "RES_ACC",
    "RES_POS",
    "FeatureState",
    "flat_dim",
    "neighbor_rows",
    "residual_setpoints",
    "split_flat",
]

#: Residual bounds: position offset (m) and acceleration feed-forward (m/s^2) per axis. The z
#: acceleration bound covers a downwash push of one body weight (9.8 m/s^2 would; a Crazyflie
#: 2.1 has about 0.5 g of thrust to spare, so more than 6 m/s^2 cannot be flown anyway).
RES_POS = np.array([0.10, 0.10, 0.10])
RES_ACC = np.array([2.0, 2.0, 6.0])
ACTION_DIM = 6

#: Leaky-integral time constant (s) of the tracking-error memory.
INTEGRAL_TAU = 2.0

#: (name, size, scale): each own feature is divided by its scale.
OWN_FEATURES: tuple[tuple[str, int, float], ...] = (
    ("pos_error", 3, 0.05),
    ("vel_error", 3, 0.2),
    ("ref_vel", 3, 1.0),
    ("ref_acc", 3, 1.0),
    ("rpy", 3, 0.2),
    ("height", 1, 1.0),
    ("error_integral", 3, 0.05),
    ("last_residual", ACTION_DIM, 1.0),
)
OWN_DIM = sum(size for _, size, _ in OWN_FEATURES)
#: Per neighbour: relative position (3), relative velocity (3), horizontal distance (1) and the
#: wake features (4, see :func:`neighbor_rows`).
NEIGHBOR_DIM = 11
_REL_POS_SCALE = np.array([0.25, 0.25, 0.5])
_REL_VEL_SCALE = 0.5
#: Wake shape of the wake features: a Gaussian of this horizontal width (m), as the downwash model
#: (gym-pybullet-drones' fit, widened to the 0.12 m xy radius of the downwash ellipsoid used in
#: multi-Crazyflie planning, reference.md section 3) and a 1/dz^2 strength, 1 within WAKE_DZ (m).
WAKE_WIDTH = 0.12
WAKE_DZ = 0.5


def flat_dim(k: int) -> int:
    """Length of the flat feature vector for k neighbours (own + k rows + k mask values)."""
    return OWN_DIM + k * (NEIGHBOR_DIM + 1)


def neighbor_rows(
    neighbors: NDArray[np.floating],
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(M, 6k) observation field -> rows (M, k, NEIGHBOR_DIM) and mask (M, k) (1 = a neighbour).

    A row: relative position and velocity (scaled), horizontal distance, then the wake features:
    w = exp(-0.5 (dxy / WAKE_WIDTH)^2) min(1, (WAKE_DZ / dz)^2) (how much one of the two flies
    in the other's wake), w sign(dz) (the neighbour above: +, below: -) and w times the
    horizontal unit vector towards the neighbour (the way out of the wake is the other way).
    """
    m = neighbors.shape[0]
    rel = np.asarray(neighbors, dtype=np.float64).reshape(m, -1, 6)
    mask = np.any(rel != 0.0, axis=2)
    dxy = np.hypot(rel[:, :, 0], rel[:, :, 1])
    dz = rel[:, :, 2]
    wake = np.exp(-0.5 * (dxy / WAKE_WIDTH) ** 2) * np.minimum(
        1.0, (WAKE_DZ / np.maximum(np.abs(dz), 0.05)) ** 2
    )
    unit = rel[:, :, 0:2] / (dxy + 0.01)[:, :, None]
    rows = np.concatenate(
        [
            rel[:, :, 0:3] / _REL_POS_SCALE,
            rel[:, :, 3:6] / _REL_VEL_SCALE,
            dxy[:, :, None] / _REL_POS_SCALE[0],
            wake[:, :, None],
            (wake * np.sign(dz))[:, :, None],
            wake[:, :, None] * unit,
        ],
        axis=2,
    )
    rows[~mask] = 0.0
    return rows.astype(np.float32), mask.astype(np.float32)


def split_flat(flat: NDArray[np.floating], k: int) -> tuple[NDArray, NDArray, NDArray]:
    """Flat features (M, flat_dim(k)) -> own (M, OWN_DIM), rows (M, k, NEIGHBOR_DIM), mask
    (M, k)."""
    own = flat[:, :OWN_DIM]
    rows = flat[:, OWN_DIM : OWN_DIM + k * NEIGHBOR_DIM].reshape(-1, k, NEIGHBOR_DIM)
    mask = flat[:, OWN_DIM + k * NEIGHBOR_DIM :]
    return own, rows, mask


class FeatureState:
    """Per-drone memory of the features (error integral, last residual) for N drones.

    The controller and the training env both keep one, so the policy sees the same inputs in
    training and in flight.
    """

    def __init__(self, n_drones: int, dt: float) -> None:
        self.n, self.dt = int(n_drones), float(dt)
        self.decay = math.exp(-self.dt / INTEGRAL_TAU)
        self.reset()

    def reset(self) -> None:
        """Zero the memory (start of an episode)."""
        self.integral = np.zeros((self.n, 3))
        self.last = np.zeros((self.n, ACTION_DIM))

    def features(
        self, obs: NDArray[np.floating], layout: dict[str, slice], idx: NDArray[np.intp]
    ) -> NDArray[np.float32]:
        """Flat features (M, flat_dim(k)) of the drones ``idx`` (rows of ``obs``); advances
        their error integral by one control step."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        err = obs[:, layout["pos_error"]]
        self.integral[idx] = self.integral[idx] * self.decay + err * self.dt
        ref_vel = obs[:, layout["ref_vel"]]
        parts = {
            "pos_error": err,
            "vel_error": obs[:, layout["vel"]] - ref_vel,
            "ref_vel": ref_vel,
            "ref_acc": obs[:, layout["ref_acc"]],
            "rpy": obs[:, layout["rpy"]],
            "height": obs[:, layout["pos"]][:, 2:3],
            "error_integral": self.integral[idx],
            "last_residual": self.last[idx],
        }
        own = np.concatenate([parts[name] / scale for name, _, scale in OWN_FEATURES], axis=1)
        rows, mask = neighbor_rows(obs[:, layout["neighbors"]])
        m = len(obs)
        return np.concatenate(
            [own.astype(np.float32), rows.reshape(m, -1), mask], axis=1, dtype=np.float32
        )

    def remember(self, residual: NDArray[np.floating], idx: NDArray[np.intp]) -> None:
        """Store the residual actions (M, 6) just sent by the drones ``idx``."""
        self.last[idx] = np.clip(residual, -1.0, 1.0)


def residual_setpoints(
    obs: NDArray[np.floating], layout: dict[str, slice], residual: NDArray[np.floating]
) -> NDArray[np.float64]:
    """Setpoints (M, 10) ``[pos, vel, acc, yaw]``: the reference plus the bounded residual."""
    obs = np.atleast_2d(obs)
    a = np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0)
    out = np.zeros((len(obs), 10))
    out[:, 0:3] = obs[:, layout["ref_pos"]] + RES_POS * a[:, 0:3]
    out[:, 3:6] = obs[:, layout["ref_vel"]]
    out[:, 6:9] = obs[:, layout["ref_acc"]] + RES_ACC * a[:, 3:6]
    return out
