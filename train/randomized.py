"""Randomised deformations for training: a ParallelEnv that flies a new random safe plan each reset.

Each episode draws final strains and angles, a lattice formation spaced to satisfy the safety
certificate, an optional rigid rotation and translation, a duration between 1.3x the kinematic
T* and 20 s, a positioning system, wind and drone randomisation. Observations are the learned
follower's local features (agents.ppo_features), so one policy serves every team size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from scipy.spatial.transform import Rotation

from agents.ppo_features import FEATURE_DIM, features
from cdeform_env.common.errors import ValidationError
from cdeform_env.flight.env import make_env
from cdeform_env.flight.wind import wind_option
from cdeform_env.planner.scenario import Scenario, load_scenario, scenario_from_dict

DELTA, RADIUS = 0.125, 0.1
TRAIN_REWARD = {
    "tracking": 1.0,
    "separation": 1.0,
    "crash": 10.0,
    "effort": 0.0,
    "tracking_scale": 0.05,
}
# A second, wide kernel keeps a gradient when a drone is far (> 0.2 m) from its reference.
WIDE_SCALE, WIDE_WEIGHT = 0.5, 0.5


def add_wide_kernel(
    rew: dict[str, Any],
    infos: dict[str, dict[str, Any]],
    scale: float = WIDE_SCALE,
    weight: float = WIDE_WEIGHT,
) -> None:
    """Add weight * exp(-tracking_error / scale) to each reward whose info has an error."""
    for agent, inf in infos.items():
        err = inf.get("tracking_error")
        if err is not None:
            rew[agent] = float(rew[agent]) + weight * math.exp(-float(err) / scale)


def random_scenario(rng: np.random.Generator, n: int, *, max_duration: float = 20.0) -> Scenario:
    """A random safe deformation of n drones (validated like any scenario)."""
    strains = rng.uniform(0.65, 1.4, 3)
    angles = rng.uniform(-0.35, 0.35, 3)
    eps_min = min(1.0, float(strains.min()))
    spacing = 2 * (DELTA + RADIUS) / eps_min * rng.uniform(1.05, 1.5)
    side = max(2, math.ceil(round(n ** (1 / 3), 9)) + 1)
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pick = grid[rng.choice(len(grid), size=n, replace=False)] * spacing
    pick = Rotation.random(random_state=rng).apply(pick - pick.mean(axis=0))
    rotation = rng.uniform(-0.3, 0.3, 3) if rng.random() < 0.3 else np.zeros(3)
    translation = rng.uniform(-1.0, 1.0, 3) * [1, 1, 0.3] if rng.random() < 0.3 else np.zeros(3)
    data: dict[str, Any] = {
        "name": "random",
        "initial_positions": pick.tolist(),
        "final": {"principal_strains": strains.tolist(), "angles": angles.tolist()},
        "duration": 10.0,
        "hold": float(rng.uniform(0.5, 2.0)),
        "delta": DELTA,
        "radius": RADIUS,
        "rotation": rotation.tolist(),
        "translation": translation.tolist(),
        "center": "centroid",
    }
    trial = scenario_from_dict(data)
    t_star = trial.plan().min_duration()
    lo = max(3.0, 1.3 * t_star)
    duration = float(np.exp(rng.uniform(np.log(lo), np.log(max(lo * 1.01, max_duration)))))
    path = trial.plan().positions(np.linspace(0, 1, 21) * trial.duration).reshape(-1, 3)
    lift = 0.8 + float(rng.uniform(0, 0.5)) - path[:, 2].min()
    data["initial_positions"] = (pick + [2.0, 2.0, lift]).tolist()
    data["duration"] = duration
    return scenario_from_dict(data)


def random_env_options(rng: np.random.Generator) -> dict[str, Any]:
    """Env options of one training episode: positioning, wind, model and mass/kf spread."""
    opts: dict[str, Any] = {
        "action_type": "velocity",
        "positioning": str(rng.choice(["perfect", "mocap", "lps"], p=[0.4, 0.3, 0.3])),
        "drone_model": str(rng.choice(["cf2x", "cf21_loco"], p=[0.7, 0.3])),
        "randomize": 0.1,
        "neighbors": 3,
        "reward_weights": TRAIN_REWARD,
        # SuperSuit's Markov vector env needs every agent at every step: a crash ends the
        # team's episode (the crashed drone terminated, the others truncated)
        "ended_agents": "end_team",
    }
    if rng.random() < 0.25:
        heading = rng.uniform(0, 2 * np.pi)
        speed = rng.uniform(0.0, 0.6)
        mean = [speed * np.cos(heading), speed * np.sin(heading), 0.0]
        opts["wind"] = wind_option(mean, float(rng.uniform(0.0, 0.2)))
    return opts


class RandomDeformationEnv(ParallelEnv):
    """n followers flying a fresh random deformation every episode; features as observations.

    With `scenarios` given, each episode flies one of them instead (they must all have the same
    number of drones, which then replaces `n_drones`). Agent names are the inner env's, cf1..cfN.
    """

    metadata = {"name": "cdeform_random_v0", "is_parallelizable": True}

    def __init__(
        self,
        n_drones: int = 8,
        seed: int = 0,
        scenarios: list[str] | None = None,
        max_duration: float = 20.0,
    ) -> None:
        if scenarios:
            sizes = {load_scenario(name).n_drones for name in scenarios}
            if len(sizes) != 1:
                raise ValidationError(
                    "scenarios",
                    list(scenarios),
                    f"scenarios with the same number of drones (team sizes {sorted(sizes)})",
                )
            n_drones = sizes.pop()
        self.n = int(n_drones)
        self.possible_agents = [f"cf{i + 1}" for i in range(self.n)]
        self.agents: list[str] = []
        self.scenarios = scenarios
        self.max_duration = max_duration
        self._rng = np.random.default_rng(seed)
        self._env: Any = None
        self._obs_space = spaces.Box(-np.inf, np.inf, (FEATURE_DIM,), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.render_mode = None

    def observation_space(self, agent: str) -> spaces.Box:
        """Features of the learned follower (agents.ppo_features)."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        """World velocity setpoint in [-1, 1] x 1 m/s."""
        return self._act_space

    def _new_episode(self) -> None:
        if self._env is not None:
            self._env.close()
        if self.scenarios:
            scen = load_scenario(str(self._rng.choice(self.scenarios)))
        else:
            scen = random_scenario(self._rng, self.n, max_duration=self.max_duration)
        self._env = make_env(scen, **random_env_options(self._rng))

    def _wrap(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not obs:
            return {}
        names = list(obs)
        feats = features(np.stack([obs[a] for a in names]), self._env.obs_layout)
        return dict(zip(names, feats, strict=True))

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """New random scenario and inner env; seeded from this env's generator."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._new_episode()
        obs, infos = self._env.reset(seed=int(self._rng.integers(2**31)))
        self.agents = list(self._env.agents)
        return self._wrap(obs), infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Step the inner env (actions for agents that already ended are dropped)."""
        live = self._env.agents
        obs, rew, term, trunc, info = self._env.step(
            {a: act for a, act in actions.items() if a in live}
        )
        self.agents = list(self._env.agents)
        add_wide_kernel(rew, info)
        return self._wrap(obs), rew, term, trunc, info

    def close(self) -> None:
        """Free the inner env's physics client."""
        if self._env is not None:
            self._env.close()
            self._env = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_env"] = None  # a copy starts its own physics world at its first reset
        return state
