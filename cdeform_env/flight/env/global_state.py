"""The global state ``env.state()``: what a centralised critic (MAPPO, QMIX) sees of the team.

PettingZoo's ``state()`` / ``state_space`` convention. Unlike an observation it is the TRUE
state (no estimate, no noise), for every possible agent in ``possible_agents`` order, so its
size is fixed; rows of drones that ended stay frozen at their last values with ``alive`` 0.
Per drone (float32, world frame, SI units):

=============  ====  =======================================================================
name           size  meaning
=============  ====  =======================================================================
``pos``        3     true position (m)
``vel``        3     true velocity (m/s)
``rpy``        3     roll, pitch, yaw (rad)
``ang_vel``    3     body rates (rad/s)
``ref_pos``    3     reference position (m)
``ref_vel``    3     reference velocity (m/s)
``ref_acc``    3     reference acceleration (m/s^2)
``alive``      1     1 while the drone flies, 0 once it ended
=============  ====  =======================================================================

then one shared entry, ``tau`` (phase of the manoeuvre in [0, 1]). Bounds: as the
observation's (``OBS_LIMIT``, rpy in [-pi, pi], alive and tau in [0, 1]); values are clipped
into the box.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from cdeform_env.flight.env.observation import OBS_LIMIT

__all__ = ["STATE_FIELDS", "GlobalState"]

#: (name, size) of each drone's block, in order.
STATE_FIELDS: tuple[tuple[str, int], ...] = (
    ("pos", 3),
    ("vel", 3),
    ("rpy", 3),
    ("ang_vel", 3),
    ("ref_pos", 3),
    ("ref_vel", 3),
    ("ref_acc", 3),
    ("alive", 1),
)
_PER_DRONE = sum(size for _, size in STATE_FIELDS)


class GlobalState:
    """Builds the flat global state of N drones and its Box."""

    def __init__(self, n_drones: int) -> None:
        self.n = int(n_drones)
        self.dim = self.n * _PER_DRONE + 1
        block_low = np.full(_PER_DRONE, -OBS_LIMIT, dtype=np.float32)
        block_high = np.full(_PER_DRONE, OBS_LIMIT, dtype=np.float32)
        i = 0
        for name, size in STATE_FIELDS:
            if name == "rpy":
                block_low[i : i + size], block_high[i : i + size] = -np.pi, np.pi
            elif name == "alive":
                block_low[i : i + size], block_high[i : i + size] = 0.0, 1.0
            i += size
        self.low = np.append(np.tile(block_low, self.n), np.float32(0.0))
        self.high = np.append(np.tile(block_high, self.n), np.float32(1.0))

    @property
    def layout(self) -> dict[str, slice]:
        """Name -> slice within one drone's block (drone i's block starts at i x block size)."""
        out, i = {}, 0
        for name, size in STATE_FIELDS:
            out[name] = slice(i, i + size)
            i += size
        return out

    @property
    def block_size(self) -> int:
        """Entries per drone."""
        return _PER_DRONE

    def space(self) -> spaces.Box:
        """The Box of :meth:`build`'s vectors."""
        return spaces.Box(self.low, self.high, dtype=np.float32)

    def build(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        rpy: np.ndarray,
        ang_vel: np.ndarray,
        ref_pos: np.ndarray,
        ref_vel: np.ndarray,
        ref_acc: np.ndarray,
        alive: np.ndarray,
        tau: float,
    ) -> np.ndarray:
        """The (dim,) float32 state from (N, 3) arrays, the (N,) alive mask and tau."""
        per = np.concatenate(
            [pos, vel, rpy, ang_vel, ref_pos, ref_vel, ref_acc, alive[:, None]], axis=1
        )
        out = np.append(per.reshape(-1), tau).astype(np.float32)
        return np.clip(out, self.low, self.high, out=out)
