"""Every built-in follower flies the env as made with no options (``action_type="setpoint"``)."""

from __future__ import annotations

import pytest

import agents
from cdeform_env import load_scenario, make_env
from cdeform_env.flight.rollout import fly
from cdeform_env.flight.scorecard import scorecard


@pytest.mark.parametrize("name", sorted(agents.BUILTIN))
def test_builtin_makes_and_acts_on_the_default_env(name: str) -> None:
    env = make_env("paper-3d")
    ctrl = agents.make(name, env)
    obs, _ = env.reset(seed=0)
    ctrl.reset(seed=0)
    for _ in range(10):
        acts = ctrl.act(obs)
        assert set(acts) == set(env.agents)
        assert all(env.action_space(a).contains(acts[a]) for a in acts)
        obs, _, term, _, _ = env.step(acts)
        assert not any(term.values())
    env.close()


def test_ppo_through_setpoints_flies_as_through_velocities() -> None:
    """The setpoint adapter asks the onboard PID for the velocity the policy wanted."""
    scen = load_scenario("paper-3d", duration=3.0, hold=0.5)
    rms = {}
    for action_type in ("velocity", "setpoint"):
        env = make_env(scen, action_type=action_type)
        card = scorecard(fly(env, agents.make("ppo", env), seed=1))
        env.close()
        assert card["collisions"] == 0 and card["crashes"] == 0
        rms[action_type] = card["rms_tracking_error"]
    assert rms["setpoint"] == pytest.approx(rms["velocity"], rel=0.05)
