"""Training on the batched backend: the SB3 VecEnv of agent slots and `train.ppo --backend
batched` (real SB3, real batched physics)."""

from __future__ import annotations

import json

import numpy as np

from agents.ppo import NumpyPolicy
from agents.ppo_features import FEATURE_DIM
from cdeform_env import load_scenario
from cdeform_env.flight.env.vector import BatchedVectorEnv
from train.batched_vec import AgentSlotsVecEnv, build_batched_vec_env

PAIR = load_scenario(
    {
        "name": "pair",
        "initial_positions": [[1.0, 1.0, 1.0], [1.5, 1.0, 1.0]],
        "final": {"principal_strains": [1.0, 1.0, 1.0]},
        "duration": 0.2,
        "hold": 0.1,
    }
)


def test_agent_slots_vec_env_ends_and_resets_team_episodes() -> None:
    venvs = [
        BatchedVectorEnv(PAIR, 2, action_type="velocity", profile="ideal"),
        BatchedVectorEnv(PAIR, 1, action_type="velocity", positioning="mocap"),
    ]
    vec = AgentSlotsVecEnv(venvs)
    assert vec.num_envs == 6
    vec.seed(3)
    obs = vec.reset()
    assert obs.shape == (6, FEATURE_DIM) and obs.dtype == np.float32
    steps = 0
    while steps < 16:
        obs, rew, dones, infos = vec.step(np.zeros((6, 3), np.float32))
        steps += 1
        assert rew.shape == (6,) and np.isfinite(rew).all()
        if dones.any():
            break
    assert steps == 15 and dones.all()  # 0.3 s at 50 Hz: every team's time is up
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (FEATURE_DIM,)
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])  # obs: the new episode


def test_batched_training_run_exports_a_policy(tmp_path) -> None:
    from train.ppo import main

    out = tmp_path / "ppo"
    args = ["--backend", "batched", "--timesteps", "1024", "--n-copies", "2", "--team-sizes", "3"]
    args += ["--n-steps", "64", "--eval-every", "1024", "--seed", "2", "--out", str(out)]
    assert main([*args, "--max-duration", "3", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timesteps"] >= 1024
    policy = NumpyPolicy.load(out / "best.npz")
    assert policy.meta["backend"] == "batched"
    assert policy(np.zeros((2, FEATURE_DIM), np.float32)).shape == (2, 3)


def test_batched_teams_spread_over_option_groups() -> None:
    vec = build_batched_vec_env(4, [2, 3], seed=0, max_duration=3.0)
    sizes = [v.team_size for v in vec.venvs]
    kinds = {(v.options.positioning, v.options.drone_model) for v in vec.venvs}
    assert sorted(sizes) == [2, 2, 3, 3] and len(kinds) == 4
    assert vec.num_envs == 10
    assert all(v.options.action_type == "velocity" for v in vec.venvs)
