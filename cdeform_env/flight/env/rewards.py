"""Per-agent reward: tracking kernel + separation, crash and effort penalties (vectorised).

``reward_i = w_track exp(-|p_i - r_i| / s) - w_sep clip((d_safe - d_i) / (d_safe - 2r), 0, 1)
- w_crash [ended by collision/crash] - w_effort mean((a_i - a_hover)^2)``

with ``p`` the TRUE position, ``r`` the reference, ``s`` = ``tracking_scale`` (default: the
scenario's delta), ``d_i`` the distance to the nearest live drone, ``d_safe = 2 (r + delta)``
(the safety certificate's spacing, reference.md §1) and ``r`` the scenario's drone radius. The
tracking term is a positive kernel in [0, w_track], so staying alive always pays and crashing
early is never the best policy. ``a_hover`` is the action that hovers (see actions.py); the
``setpoint`` level has none and no effort term.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from cdeform_env.common.errors import OptionError

__all__ = ["RewardFunction", "RewardWeights"]

#: Largest weight and smallest tracking scale (m): rewards stay finite (no inf - inf, no 0 * inf).
MAX_WEIGHT = 1.0e6
MIN_TRACKING_SCALE = 1.0e-6


@dataclass(frozen=True)
class RewardWeights:
    """Reward weights; ``tracking_scale`` None means the scenario's delta (m)."""

    tracking: float = 1.0
    separation: float = 1.0
    crash: float = 10.0
    effort: float = 0.01
    tracking_scale: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None and f.name == "tracking_scale":
                continue
            ok = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
            if not ok or not math.isfinite(float(v)) or not 0 <= float(v) <= MAX_WEIGHT:
                raise OptionError(
                    f"reward_weights.{f.name}", v, f"a finite number in [0, {MAX_WEIGHT:g}]"
                )
            object.__setattr__(self, f.name, float(v))
        if self.tracking_scale is not None and self.tracking_scale < MIN_TRACKING_SCALE:
            raise OptionError(
                "reward_weights.tracking_scale",
                self.tracking_scale,
                f"a positive length (m) >= {MIN_TRACKING_SCALE:g}, or None",
            )

    @classmethod
    def parse(cls, value: Any) -> RewardWeights:
        """A RewardWeights from None (defaults), a mapping of some fields, or an instance."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, Mapping):
            raise OptionError("reward_weights", value, "a mapping of weights or RewardWeights")
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(value) - set(valid))
        if unknown:
            raise OptionError(
                "reward_weights", dict(value), f"keys among {valid} (unknown: {unknown})"
            )
        return cls(**value)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (metadata)."""
        return asdict(self)


class RewardFunction:
    """The reward of the module docstring with its constants precomputed (called every step)."""

    def __init__(
        self,
        weights: RewardWeights,
        delta: float,
        radius: float,
        hover_action: np.ndarray | None,
    ) -> None:
        self.weights = weights
        self.delta, self.radius = float(delta), float(radius)
        self.hover = None if hover_action is None else np.asarray(hover_action, dtype=float)
        self._neg_inv_scale = -1.0 / (weights.tracking_scale or self.delta)
        self._d_safe = 2.0 * (self.radius + self.delta)
        self._inv_band = 1.0 / (self._d_safe - 2.0 * self.radius)
        self._effort = 0.0 if self.hover is None else weights.effort / max(len(self.hover), 1)

    def __call__(
        self,
        tracking_error: np.ndarray,
        nearest_distance: np.ndarray,
        ended: np.ndarray | None,
        action: np.ndarray,
    ) -> np.ndarray:
        """Rewards (N,) from true tracking errors (N,), nearest distances (N,; inf when alone),
        0/1 crash-or-collision flags (N,) or None (nobody ended) and the actions (N, A)."""
        w = self.weights
        reward = np.exp(tracking_error * self._neg_inv_scale)
        if w.tracking != 1.0:
            reward *= w.tracking
        if w.separation:
            near = np.maximum(self._d_safe - nearest_distance, 0.0) * self._inv_band
            reward -= w.separation * np.minimum(near, 1.0)
        if w.crash and ended is not None:
            reward -= w.crash * ended
        if self._effort:
            d = action - self.hover
            reward -= self._effort * (d * d).sum(axis=1)
        return reward
