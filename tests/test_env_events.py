"""Episode-ending events: collision (both end, each names the other), crash, tilt, arena."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

import cdeform_env
from cdeform_env import load_scenario
from cdeform_env.flight.env.events import EVENT_CODES, NO_EVENT, NO_OTHER

PAIR = load_scenario(
    {
        "name": "pair",
        "initial_positions": [[1.0, 1.0, 1.0], [1.5, 1.0, 1.0], [1.0, 2.0, 1.0]],
        "final": {"principal_strains": [1.0, 1.0, 1.0]},
        "duration": 2.0,
        "hold": 0.5,
        "arena": {"low": [0.0, 0.0, 0.0], "high": [3.0, 3.0, 2.0]},
    }
)


#: motor-level actions on the idealised world: the rpm hover action holds a drone exactly;
#: ended drones leave env.agents at once (PettingZoo's convention; test_env_ended_agents.py
#: covers the other modes)
RPM = {"action_type": "rpm", "profile": "ideal", "ended_agents": "remove"}
COLLISION, CRASH = EVENT_CODES["collision"], EVENT_CODES["crash"]


def _run(env, actions_of, max_steps: int = 60):
    """Step until some agent ends; returns the last step's (term, trunc, infos)."""
    for _ in range(max_steps):
        _, _, term, trunc, infos = env.step({a: actions_of(a) for a in env.agents})
        if any(term.values()):
            return term, trunc, infos
    raise AssertionError("nothing ended")


def test_collision_ends_both_and_parks_them() -> None:
    env = cdeform_env.make_env(PAIR, **RPM)
    env.reset(seed=0)
    w = env.world
    # push cf1 and cf2 towards each other at 2 m/s (a test-only kick on the bodies)
    p.resetBaseVelocity(w.body_ids[0], [2.0, 0, 0], [0, 0, 0], w.client_id)
    p.resetBaseVelocity(w.body_ids[1], [-2.0, 0, 0], [0, 0, 0], w.client_id)
    term, trunc, infos = _run(env, lambda a: env.hover_action)
    assert term == {"cf1": True, "cf2": True, "cf3": False}
    assert infos["cf1"]["event"] == COLLISION and infos["cf1"]["other"] == 1  # cf2
    assert infos["cf2"]["event"] == COLLISION and infos["cf2"]["other"] == 0  # cf1
    assert infos["cf3"]["event"] == NO_EVENT and infos["cf3"]["other"] == NO_OTHER
    assert infos["cf1"]["nearest_distance"] < 0.2
    assert env.agents == ["cf3"]
    snap = env.snapshot()
    assert snap["alive"].tolist() == [False, False, True]
    kinds = sorted((e["agent"], e["kind"], e["other"]) for e in snap["events"])
    assert kinds == [("cf1", "collision", "cf2"), ("cf2", "collision", "cf1")]
    frozen = snap["position"][:2].copy()
    assert np.all(np.abs(frozen[:, 0] - 1.25) < 0.2)  # frozen where they met
    # the bodies are parked far away and no longer interact
    assert np.all(env.world_state().position[:2, 0] < -50)
    obs, rew, term, trunc, infos = env.step({"cf1": np.zeros(4), "cf3": env.hover_action})
    assert list(obs) == ["cf3"]  # actions of ended agents are ignored
    np.testing.assert_array_equal(env.snapshot()["position"][:2], frozen)
    neigh = obs["cf3"][env.obs_layout["neighbors"]]
    assert not neigh.any()  # no live neighbours left: zero padding
    assert infos["cf3"]["nearest_distance"] == float("inf")
    env.close()


def test_motors_off_crashes_into_the_ground() -> None:
    env = cdeform_env.make_env(PAIR, **RPM)
    env.reset(seed=0)
    off = np.full(4, -1.0)
    term, _, infos = _run(env, lambda a: off if a == "cf2" else env.hover_action)
    assert term == {"cf1": False, "cf2": True, "cf3": False}
    assert infos["cf2"]["event"] == CRASH and infos["cf2"]["other"] == NO_OTHER
    assert infos["cf2"]["position"][2] < 0.05
    assert 0.4 < env.t < 0.6  # free fall from 1 m: 0.45 s
    assert env.agents == ["cf1", "cf3"]
    env.close()


def test_tilt_and_out_of_arena() -> None:
    env = cdeform_env.make_env(PAIR, max_tilt=np.radians(45), **RPM)
    env.reset(seed=0)
    roll = np.array([0.0, 0.0, 0.2, 0.2])  # left motors faster: rolls right over
    up = np.full(4, 1.0)  # full throttle: leaves the 2 m high arena

    def act(a: str) -> np.ndarray:
        return {"cf1": roll, "cf2": up}.get(a, env.hover_action)

    seen = {}
    for _ in range(60):
        _, rew, term, _, infos = env.step({a: act(a) for a in env.agents})
        seen.update({a: infos[a]["event"] for a in term if term[a]})
        if len(seen) == 2:
            break
    assert seen == {"cf1": EVENT_CODES["tilt"], "cf2": EVENT_CODES["out_of_arena"]}
    assert env.agents == ["cf3"]
    env.close()


def test_crash_penalty_in_reward() -> None:
    env = cdeform_env.make_env(PAIR, reward_weights={"crash": 5.0, "effort": 0.0}, **RPM)
    env.reset(seed=0)
    off = np.full(4, -1.0)
    for _ in range(60):
        _, rew, term, _, _ = env.step(
            {a: off if a == "cf2" else env.hover_action for a in env.agents}
        )
        if term["cf2"]:
            break
    assert rew["cf2"] < -4.0 and rew["cf1"] > 0.5
    env.close()


@pytest.mark.parametrize("mode", ["velocity", "setpoint"])
def test_onboard_levels_drive_two_drones_into_each_other(mode: str) -> None:
    env = cdeform_env.make_env(PAIR, action_type=mode, ended_agents="remove")
    env.reset(seed=0)
    if mode == "velocity":
        push = {"cf1": np.array([1.0, 0, 0]), "cf2": np.array([-1.0, 0, 0])}
        rest = np.zeros(3)
    else:  # both told to be at the point between them
        meet = np.array([1.25, 1.0, 1.0, 0, 0, 0, 0, 0, 0, 0])
        push = {"cf1": meet, "cf2": meet}
        rest = np.array([1.0, 2.0, 1.0, 0, 0, 0, 0, 0, 0, 0])
    term, _, infos = _run(env, lambda a: push.get(a, rest), max_steps=100)
    assert term["cf1"] and term["cf2"] and not term["cf3"]
    assert {infos["cf1"]["other"], infos["cf2"]["other"]} == {0, 1}
    env.close()
