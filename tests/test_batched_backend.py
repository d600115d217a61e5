"""The batched physics backend and its vector env (issue 13): it flies like PyBullet, reports the
same events, is deterministic under seeds and resets teams on its own."""

from __future__ import annotations

import numpy as np
import pytest

import agents
import cdeform_env
from cdeform_env import load_scenario
from cdeform_env.common.errors import OptionError, ValidationError
from cdeform_env.flight.drone_models import get_drone_model
from cdeform_env.flight.env.events import EVENT_CODES, EVENT_KINDS
from cdeform_env.flight.env.vector import BatchedVectorEnv, team_knn, team_nearest
from cdeform_env.flight.physics import aero
from cdeform_env.flight.physics.batched import BatchedWorld, team_downwash
from cdeform_env.flight.rollout import fly
from train.randomized import random_scenario

SHORT_3D = load_scenario("paper-3d", duration=3.0, hold=0.5)
RANDOM = random_scenario(np.random.default_rng(11), 6, max_duration=3.0)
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
#: the idealised world plus every aerodynamic effect: nothing random, everything exercised
IDEAL_AERO = {"profile": "ideal", "drag": True, "ground_effect": True, "downwash": True}


def _fly(scenario, follower: str, physics: str, **options):
    env = cdeform_env.make_env(scenario, physics=physics, **options)
    try:
        return fly(env, agents.make(follower, env), seed=3)
    finally:
        env.close()


@pytest.mark.parametrize("scenario", [SHORT_3D, RANDOM], ids=["paper-3d", "random"])
@pytest.mark.parametrize("follower", ["pid", "mellinger"])
def test_batched_backend_flies_like_pybullet(scenario, follower: str) -> None:
    """The default (crazyflie) profile: noise, lag, drag, ground effect, downwash, spread."""
    ref = _fly(scenario, follower, "pybullet")
    bat = _fly(scenario, follower, "batched")
    diff = np.linalg.norm(ref.position - bat.position, axis=2)
    assert np.sqrt((diff**2).mean()) < 0.01  # issue 13: within 1 cm rms over the flight
    assert diff.max() < 0.01
    assert ref.alive.all() and bat.alive.all()
    assert [(e["agent"], e["kind"], e["other"]) for e in bat.events] == [
        (e["agent"], e["kind"], e["other"]) for e in ref.events
    ]
    assert np.abs(ref.position - ref.reference).max() > 1e-3  # a flight that moved and lagged


def _first_events(physics: str, actions_of, options: dict, steps: int = 100) -> dict:
    # ended drones leave env.agents; infos carry event codes, read back as names here
    env = cdeform_env.make_env(PAIR, physics=physics, ended_agents="remove", **options)
    env.reset(seed=0)
    seen: dict[str, tuple] = {}
    for _ in range(steps):
        _, _, term, _, infos = env.step({a: actions_of(env, a) for a in env.agents})
        for a in term:
            if term[a]:
                other = infos[a]["other"]
                seen[a] = (
                    EVENT_KINDS[infos[a]["event"] - 1],
                    env.possible_agents[other] if other >= 0 else None,
                    round(env.t, 2),
                )
        if not env.agents or len(seen) >= 2:
            break
    env.close()
    return seen


MEET = np.array([1.25, 1.0, 1.0, 0, 0, 0, 0, 0, 0, 0])
STAY = np.array([1.0, 2.0, 1.0, 0, 0, 0, 0, 0, 0, 0])


@pytest.mark.parametrize(
    ("name", "options", "actions_of", "expected"),
    [
        (
            "collision",
            {},
            lambda env, a: MEET if a in ("cf1", "cf2") else STAY,
            {"cf1": ("collision", "cf2"), "cf2": ("collision", "cf1")},
        ),
        (
            "crash",
            {"action_type": "rpm", "profile": "ideal"},
            lambda env, a: np.full(4, -1.0) if a == "cf2" else env.hover_action,
            {"cf2": ("crash", None)},
        ),
        (
            "tilt and arena",
            {"action_type": "rpm", "profile": "ideal", "max_tilt": np.radians(45)},
            lambda env, a: {"cf1": np.array([0.0, 0.0, 0.2, 0.2]), "cf2": np.ones(4)}.get(
                a, env.hover_action
            ),
            {"cf1": ("tilt", None), "cf2": ("out_of_arena", None)},
        ),
    ],
)
def test_events_on_both_backends(name, options, actions_of, expected) -> None:
    ref = _first_events("pybullet", actions_of, options)
    bat = _first_events("batched", actions_of, options)
    assert {a: v[:2] for a, v in bat.items()} == expected
    assert {a: v[:2] for a, v in ref.items()} == expected
    for a in expected:  # the same control step, or the next (contact margins differ by < 1 mm)
        assert abs(bat[a][2] - ref[a][2]) <= 0.021


def test_batched_world_contacts_and_ground_rest() -> None:
    w = BatchedWorld(2, "cf2x", 500, n_teams=2)
    pos = np.array([[0, 0, 1.0], [0.11, 0, 1.0], [5, 0, 1.0], [5, 0.5, 1.0]])
    w.reset(pos, rpm0=np.zeros((4, 4)))
    ground, pairs = w.contacts()
    assert pairs == [(0, 1)] and not ground.any()  # cylinders of 6 cm radius overlap in team 0
    w.reset(pos + [[0, 0, 0], [0.5, 0, 0], [0, 0, 0], [0, 0, 0]], rpm0=np.zeros((4, 4)))
    for _ in range(400):  # motors off: free fall, then rest on the plane
        w.step(np.zeros((4, 4)), 1)
    st = w.state()
    np.testing.assert_allclose(st.position[:, 2], 0.5 * w.model.collision_height)
    assert np.abs(st.velocity).max() == 0.0
    assert w.contacts()[0].all()
    with pytest.raises(ValueError, match="rpm_cmd"):
        w.step(np.full((4, 4), np.nan), 1)


def test_team_downwash_is_aero_downwash_per_team() -> None:
    rng = np.random.default_rng(0)
    model = get_drone_model("cf21_loco")
    pos = rng.uniform([0, 0, 0.5], [0.6, 0.6, 1.5], size=(3, 5, 3))
    active = rng.random((3, 5)) > 0.2
    got = team_downwash(pos, model, active)
    for b in range(3):
        np.testing.assert_allclose(got[b], aero.downwash_forces(pos[b], model, active[b]))
    assert got[:, :, 2].min() < -1e-4  # some drone sits in another's wake


def test_team_neighbours_stay_within_teams() -> None:
    pos = np.array([[[0, 0, 0], [1, 0, 0], [3, 0, 0]], [[0, 0, 0.1], [0, 0, 0.4], [9, 9, 9]]])
    idx, d2 = team_knn(pos.astype(float), 2)
    assert idx.tolist() == [[1, 2], [0, 2], [1, 0], [4, 5], [3, 5], [4, 3]]
    np.testing.assert_allclose(d2[0], [1.0, 9.0])
    np.testing.assert_allclose(team_nearest(pos.astype(float))[:2], [1.0, 1.0])


def _follow(venv: BatchedVectorEnv, obs: np.ndarray) -> np.ndarray:
    """The reference as a full-state setpoint (the pid/mellinger followers' action)."""
    lay = venv.obs_layout
    out = np.zeros((venv.num_envs, 10))
    for i, f in enumerate(("ref_pos", "ref_vel", "ref_acc")):
        out[:, 3 * i : 3 * i + 3] = obs[:, lay[f]]
    return out


def test_vector_env_teams_fly_like_the_env() -> None:
    """Every team of the vector env flies what the (batched) ParallelEnv flies."""
    scen = load_scenario("paper-3d", duration=1.0, hold=0.2)
    rec = _fly(scen, "mellinger", "batched", **IDEAL_AERO)
    venv = BatchedVectorEnv(scen, 3, **IDEAL_AERO)
    ctrl = agents.make("mellinger", venv.controller_env())
    obs, _ = venv.reset(seed=1)
    np.testing.assert_allclose(venv.true_positions()[:8], rec.position[0])
    for k in range(1, len(rec.t)):
        act = ctrl.compute(obs.astype(float), np.arange(venv.num_envs))
        obs, rew, term, trunc, infos = venv.step(act)
        if k < len(rec.t) - 1:
            pos = venv.true_positions().reshape(3, 8, 3)
            np.testing.assert_allclose(pos, np.broadcast_to(rec.position[k], pos.shape), atol=1e-9)
    assert trunc.all() and not term.any()  # the flight's last step: every team truncated
    np.testing.assert_allclose(
        infos["final_obs"][:8, venv.obs_layout["pos"]], rec.position[-1], atol=1e-9
    )


def test_vector_env_is_deterministic_under_seeds() -> None:
    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        venv = BatchedVectorEnv(SHORT_3D, 2)  # crazyflie profile: every random part on
        obs, _ = venv.reset(seed=seed)
        rewards = []
        for _ in range(15):
            obs, rew, *_ = venv.step(_follow(venv, obs))
            rewards.append(rew)
        return obs, np.array(rewards)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_vector_env_auto_resets_teams() -> None:
    short = load_scenario(PAIR, duration=0.6, hold=0.2)  # 40 control steps per episode
    venv = BatchedVectorEnv(short, 2, **IDEAL_AERO)
    obs, _ = venv.reset(seed=0)
    first = obs.copy()
    track = []
    for k in range(1, 81):
        act = _follow(venv, obs)
        if k > 40:  # second episode: cf2 of team 0 dives into the ground
            act[1, 2] = -1.0
        obs, rew, term, trunc, infos = venv.step(act)
        track.append(venv.true_positions()[3:6].copy())
        if k == 40:  # time is up for both teams: truncated, reset in the same step
            assert trunc.all() and not term.any() and infos["_final_obs"].all()
            assert venv.team_steps.tolist() == [0, 0]
            np.testing.assert_array_equal(obs, first)  # the new episode's first observation
            assert (infos["final_obs"][:, venv.obs_layout["tau"]] == 1.0).all()
        if term.any():
            break
    else:
        raise AssertionError("the dive never crashed")
    assert np.flatnonzero(term).tolist() == [1]
    assert trunc.tolist() == [True, False, True, False, False, False]  # its teammates
    assert infos["events"] == [
        {"team": 0, "agent": "cf2", "kind": "crash", "other": None, "t": infos["t"][3]}
    ]
    # the slot infos carry the ParallelEnv's integer event codes
    assert infos["event"].dtype.kind == "i"
    assert infos["event"].tolist() == [0, EVENT_CODES["crash"], 0, 0, 0, 0]
    assert venv.team_steps[0] == 0 and venv.team_steps[1] == k - 40  # team 1 flies on
    assert rew[1] < -5.0  # the crash penalty
    # team 1's second episode repeats its first (nothing random in this profile)
    track = np.array(track)
    np.testing.assert_allclose(track[40 : k - 1], track[: k - 41], atol=1e-9)


def test_bad_options_and_actions() -> None:
    with pytest.raises(OptionError, match="physics"):
        BatchedVectorEnv(PAIR, 2, physics="pybullet")
    with pytest.raises(OptionError, match="physics"):
        cdeform_env.make_env(PAIR, physics="bullet")
    with pytest.raises(OptionError, match="render_mode"):
        cdeform_env.make_env(PAIR, physics="batched", render_mode="rgb_array")
    with pytest.raises(ValidationError, match="n_teams"):
        BatchedVectorEnv(PAIR, 0)
    venv = BatchedVectorEnv(PAIR, 2)
    venv.reset(seed=0)
    with pytest.raises(ValidationError, match="actions"):
        venv.step(np.zeros((5, 10)))
    bad = np.zeros((6, 10))
    bad[4, 0] = np.nan
    with pytest.raises(ValidationError, match="e1_cf2"):
        venv.step(bad)


BY_THE_WALL = {
    "name": "by-the-wall",
    "initial_positions": [[1.0, 1.0, 1.0], [1.0, 2.5, 1.0]],
    "final": {"principal_strains": [1, 1, 1]},
    "duration": 1.0,
    "hold": 3.0,
    "obstacles": [{"name": "wall", "box": {"center": [1.6, 1.0, 1.0], "size": [0.2, 1.0, 2.0]}}],
}


def test_obstacle_contacts_and_events_on_both_backends() -> None:
    scen = load_scenario(BY_THE_WALL)
    w = BatchedWorld(2, "cf2x", 500, obstacles=scen.obstacles)
    for x, hit in ((1.0, -1), (1.6 - 0.1 - 0.063, -1), (1.6 - 0.1 - 0.05, 0)):
        w.reset(np.array([[x, 1.0, 1.0], [1.0, 2.5, 1.0]]))
        assert w.contact_report()[2].tolist() == [hit, -1]

    def into_the_wall(env, a):  # cf1 told to fly through the wall, cf2 holds
        sp = np.zeros(10)
        sp[:3] = (2.5, 1.0, 1.0) if a == "cf1" else (1.0, 2.5, 1.0)
        return sp

    got = {}
    for physics in ("pybullet", "batched"):
        env = cdeform_env.make_env(scen, physics=physics, ended_agents="remove")
        env.reset(seed=0)
        for _ in range(150):
            _, _, term, _, infos = env.step({a: into_the_wall(env, a) for a in env.agents})
            if term.get("cf1"):
                got[physics] = (
                    EVENT_KINDS[infos["cf1"]["event"] - 1],
                    scen.obstacle_names[infos["cf1"]["other"]],
                    env.t,
                )
                break
        env.close()
    assert got["batched"][:2] == got["pybullet"][:2] == ("obstacle", "wall")
    assert abs(got["batched"][2] - got["pybullet"][2]) <= 0.021
