"""The batched training env: an SB3 ``VecEnv`` whose sub-envs are the agents of batched teams.

``python -m train.ppo --backend batched`` trains on this instead of SuperSuit copies of
:class:`~train.randomized.RandomDeformationEnv`: every team flies a fresh random safe
deformation each episode (:func:`train.randomized.random_scenario`), on
:class:`~cdeform_env.flight.env.vector.BatchedVectorEnv` (the batched physics backend), with
the same velocity actions, training reward (plus the same wide tracking kernel) and learned
follower features. What the per-episode draw of :func:`~train.randomized.random_env_options`
does per team there (positioning, drone model, wind) is a fixed mix of option groups here
(:data:`OPTION_GROUPS`, roughly the same proportions), since one batched env shares its options
across its teams; mass and thrust spread stay per drone and per episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from agents.ppo_features import FEATURE_DIM, features
from cdeform_env.flight.env.vector import BatchedVectorEnv
from cdeform_env.flight.wind import wind_option
from train.randomized import TRAIN_REWARD, WIDE_SCALE, WIDE_WEIGHT, random_scenario

__all__ = ["OPTION_GROUPS", "AgentSlotsVecEnv", "build_batched_vec_env"]

#: The option groups teams are spread over, in turn (random_env_options' draws, made fixed).
OPTION_GROUPS: tuple[dict[str, Any], ...] = (
    {"positioning": "perfect", "drone_model": "cf2x"},
    {"positioning": "mocap", "drone_model": "cf2x"},
    {"positioning": "lps", "drone_model": "cf2x"},
    {"positioning": "mocap", "drone_model": "cf21_loco"},
    {"positioning": "perfect", "drone_model": "cf2x", "wind": wind_option((0.3, 0.2, 0.0), 0.1)},
    {"positioning": "lps", "drone_model": "cf21_loco"},
)
#: Options every group shares (train/randomized.py's).
COMMON_OPTIONS: dict[str, Any] = {
    "action_type": "velocity",
    "randomize": 0.1,
    "neighbors": 3,
    "reward_weights": TRAIN_REWARD,
}


class AgentSlotsVecEnv(VecEnv):
    """SB3 VecEnv over the slots of one or more BatchedVectorEnvs (concatenated, in order).

    Observations are the learned follower's features; ``dones`` are a slot's termination or
    truncation (its team's episode ended and was reset within the step), ``infos[i]`` carries
    ``terminal_observation`` (features of the last observation) and ``TimeLimit.truncated``.
    """

    def __init__(self, venvs: Sequence[BatchedVectorEnv]) -> None:
        self.venvs = list(venvs)
        self._sizes = [v.num_envs for v in self.venvs]
        self._layouts = [v.obs_layout for v in self.venvs]
        obs_space = spaces.Box(-np.inf, np.inf, (FEATURE_DIM,), np.float32)
        super().__init__(sum(self._sizes), obs_space, self.venvs[0].single_action_space)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None

    def _features(self, parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(
            [features(o, lay) for o, lay in zip(parts, self._layouts, strict=True)]
        )

    def reset(self) -> np.ndarray:
        """Reset every team (seeded by :meth:`seed`, once)."""
        seed, self._seed = self._seed, None
        parts = []
        for k, venv in enumerate(self.venvs):
            obs, _ = venv.reset(seed=None if seed is None else seed * 1000 + k)
            parts.append(obs)
        return self._features(parts)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        actions = self._actions
        if actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        parts, rews, dones, infos = [], [], [], []
        start = 0
        for venv, size, layout in zip(self.venvs, self._sizes, self._layouts, strict=True):
            obs, rew, term, trunc, info = venv.step(actions[start : start + size])
            start += size
            rew = rew + WIDE_WEIGHT * np.exp(-info["tracking_error"] / WIDE_SCALE)
            done = term | trunc
            slot_infos: list[dict[str, Any]] = [{} for _ in range(size)]
            if done.any():
                final = features(info["final_obs"], layout)
                for i in np.flatnonzero(done).tolist():
                    slot_infos[i] = {
                        "terminal_observation": final[i],
                        "TimeLimit.truncated": bool(trunc[i]),
                    }
            parts.append(obs)
            rews.append(rew)
            dones.append(done)
            infos.extend(slot_infos)
        self._actions = None
        return (
            self._features(parts),
            np.concatenate(rews).astype(np.float32),
            np.concatenate(dones),
            infos,
        )

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next :meth:`reset` (SB3 calls this before learning)."""
        self._seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        for venv in self.venvs:
            venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name, None)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
        raise NotImplementedError("the batched training env has no per-slot env objects")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


def build_batched_vec_env(
    n_copies: int,
    team_sizes: Sequence[int],
    seed: int,
    max_duration: float = 20.0,
) -> AgentSlotsVecEnv:
    """``n_copies`` teams (sizes cycled) spread over :data:`OPTION_GROUPS`: one
    BatchedVectorEnv per (team size, option group) that gets teams."""
    counts: dict[tuple[int, int], int] = {}
    for i in range(int(n_copies)):
        key = (int(team_sizes[i % len(team_sizes)]), i % len(OPTION_GROUPS))
        counts[key] = counts.get(key, 0) + 1
    venvs = []
    for (size, group), teams in sorted(counts.items()):
        first = random_scenario(np.random.default_rng(seed * 7919 + size), size)

        def draw(rng: np.random.Generator, size: int = size) -> Any:
            return random_scenario(rng, size, max_duration=max_duration)

        venvs.append(
            BatchedVectorEnv(
                first, teams, scenario_fn=draw, **COMMON_OPTIONS, **OPTION_GROUPS[group]
            )
        )
    vec = AgentSlotsVecEnv(venvs)
    vec.seed(seed)
    return vec
