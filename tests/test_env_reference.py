"""Observation references: the planner's plan.sample(t) (global) or the leaders' combination."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

import cdeform_env
from cdeform_env import load_scenario
from cdeform_env.common.errors import OptionError
from cdeform_env.flight.env.reference import barycentric_weights
from tests.flying import reference_setpoints


def _fields(env, obs, name: str) -> np.ndarray:
    return np.stack([obs[a][env.obs_layout[name]] for a in env.possible_agents])


def test_global_reference_is_plan_sample_each_step() -> None:
    scen = load_scenario("paper-3d", duration=1.0, hold=0.5)
    env = cdeform_env.make_env(scen, positioning="mocap")
    plan = env.plan
    obs, _ = env.reset(seed=0)
    for k in range(60):
        smp = plan.sample(env.t)
        np.testing.assert_allclose(_fields(env, obs, "ref_pos"), smp.positions, atol=1e-6)
        np.testing.assert_allclose(_fields(env, obs, "ref_vel"), smp.velocities, atol=1e-5)
        np.testing.assert_allclose(_fields(env, obs, "ref_acc"), smp.accelerations, atol=1e-4)
        np.testing.assert_allclose(_fields(env, obs, "tau")[:, 0], smp.tau, atol=1e-7)
        np.testing.assert_allclose(env.references(), smp.positions, rtol=0, atol=1e-12)
        est = _fields(env, obs, "pos")
        np.testing.assert_allclose(_fields(env, obs, "pos_error"), smp.positions - est, atol=1e-5)
        # the onboard estimate: mocap noise ~1 mm, but 16 ms old at < 1 m/s and held 10 ms
        assert np.abs(est - env.true_positions()).max() < 0.03
        obs, *_ = env.step(reference_setpoints(env, obs))
        if k == 30:
            assert np.abs(smp.velocities).max() > 0.05  # the reference really moves
    env.close()


def _leaders_check(scen, positioning: str = "perfect") -> None:
    env = cdeform_env.make_env(
        scen, reference="leaders", positioning=positioning, action_type="velocity"
    )
    leaders = scen.leader_indices
    followers = [i for i in range(scen.n_drones) if i not in leaders]
    dim = scen.dimension
    alpha = barycentric_weights(scen.positions_array, leaders, dim)
    np.testing.assert_allclose(alpha.sum(axis=1), 1.0)
    # followers inside the leaders' simplex (paper-3d's cf6 lies 1 % outside: alpha -0.0104)
    assert np.all(alpha[followers] >= -0.011)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    w = env.world
    for i in leaders:  # kick the leaders off their plan (test-only push on the bodies)
        p.resetBaseVelocity(
            w.body_ids[i], (0.3 * rng.standard_normal(3)).tolist(), [0, 0, 0], w.client_id
        )
    hover = {a: env.hover_action for a in env.agents}
    for _ in range(30):
        obs, *_ = env.step(hover)
        assert len(env.agents) == scen.n_drones
        snap = env.snapshot()
        true, ref = snap["position"], snap["reference"]
        plan = env.plan.sample(env.t)
        np.testing.assert_allclose(ref[leaders], plan.positions[leaders], atol=1e-12)
        expect = alpha[followers] @ true[leaders][:, :dim]
        np.testing.assert_allclose(ref[followers][:, :dim], expect, atol=1e-12)
        if dim == 2:  # planar: followers keep their planned altitude
            np.testing.assert_allclose(ref[followers][:, 2], plan.positions[followers][:, 2])
        vel = env.world_state().velocity
        ref_vel = _fields(env, obs, "ref_vel")
        np.testing.assert_allclose(
            ref_vel[followers][:, :dim], alpha[followers] @ vel[leaders][:, :dim], atol=1e-5
        )
        ref_acc = _fields(env, obs, "ref_acc")
        np.testing.assert_allclose(
            ref_acc[followers][:, :dim],
            alpha[followers] @ plan.accelerations[leaders][:, :dim],
            atol=1e-4,
        )
    # the leaders really moved off their plan, so this was not the global reference again
    assert np.abs(ref[followers] - plan.positions[followers]).max() > 1e-3
    env.close()


def test_leaders_reference_planar() -> None:
    _leaders_check(load_scenario("paper-2d", duration=1.0, hold=0.2))


def test_leaders_reference_3d() -> None:
    _leaders_check(load_scenario("paper-3d", duration=1.0, hold=0.2), positioning="lps")


def test_dead_leader_contributes_its_plan() -> None:
    scen = load_scenario("paper-2d", duration=1.0, hold=0.5)
    env = cdeform_env.make_env(
        scen, reference="leaders", action_type="rpm", profile="ideal", ended_agents="remove"
    )
    env.reset(seed=0)
    alpha = barycentric_weights(scen.positions_array, scen.leader_indices, 2)
    off = np.full(4, -1.0)
    while "cf1" in env.agents:
        env.step({a: off if a == "cf1" else env.hover_action for a in env.agents})
    env.step({a: env.hover_action for a in env.agents})
    plan = env.plan.sample(env.t).positions
    lead = env.true_positions()[:3].copy()
    lead[0] = plan[0]
    np.testing.assert_allclose(env.references()[3:, :2], alpha[3:] @ lead[:, :2], atol=1e-12)
    env.close()


def test_leaders_mode_needs_leaders() -> None:
    with pytest.raises(OptionError, match="reference: got 'leaders'.*scenario 'grid-8' has none"):
        cdeform_env.make_env("grid-8", reference="leaders")
