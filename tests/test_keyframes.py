"""Keyframed plans: C² at every keyframe, the one-keyframe case, the strain certificate per
segment, time scaling and the scenario fields."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdeform_env import load_scenario
from cdeform_env.common.errors import ScenarioError, UnsafePlanError
from cdeform_env.planner.keyframes import KeyframedPlan
from cdeform_env.planner.plan import DeformationPlan

#: three keyframes with shear angles, strains, a rigid rotation and translation all changing
TWISTED = {
    "name": "twisted",
    "initial_positions": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.3, 0.4, 1.8]],
    "center": "centroid",
    "keyframes": [
        {
            "principal_strains": [1.3, 0.8, 1.0],
            "angles": [0.1, -0.2, 0.3],
            "rotation": [0.0, 0.0, 0.4],
            "translation": [0.5, 0.0, 0.2],
            "duration": 4.0,
            "hold": 1.0,
        },
        {
            "principal_strains": [0.9, 1.2, 0.85],
            "angles": [-0.2, 0.1, 0.0],
            "rotation": [0.2, 0.0, -0.3],
            "translation": [1.0, 0.5, 0.2],
            "duration": 3.0,
        },
        {"principal_strains": [1, 1, 1], "duration": 5.0, "hold": 0.5},
    ],
    "hold": 1.0,
}


@pytest.fixture(scope="module")
def twisted():
    return load_scenario(TWISTED)


def test_keyframes_are_reached_at_rest_and_the_plan_is_c2(twisted) -> None:
    plan = twisted.plan()
    assert isinstance(plan, KeyframedPlan)
    assert twisted.duration == pytest.approx(4 + 1 + 3 + 5 + 0.5)
    eps = 1e-7
    for k, (start, reached, _) in enumerate(plan.keyframe_times()):
        seg = plan.segments[k]
        smp = plan.sample(reached)
        # the keyframe's own shape is reached: Q = R_k E_k
        np.testing.assert_allclose(smp.Q, seg.sample(seg.end_time).Q, atol=1e-12)
        for t in (start, reached):
            left, right = plan.sample(t - eps), plan.sample(t + eps)
            for name in ("positions", "velocities", "accelerations"):
                a, b = getattr(left, name), getattr(right, name)
                np.testing.assert_allclose(a, b, atol=1e-5, err_msg=f"{name} jumps at t = {t}")
            np.testing.assert_allclose(plan.sample(t).velocities, 0.0, atol=1e-12)
            np.testing.assert_allclose(plan.sample(t).accelerations, 0.0, atol=1e-12)


def test_derivatives_match_finite_differences_across_keyframes(twisted) -> None:
    plan = twisted.plan()
    knots = [t for frame in plan.keyframe_times() for t in frame]
    times = np.concatenate([np.linspace(0.05, plan.end_time - 0.05, 37), np.add(knots, 0.013)])
    h = 1e-4
    p_plus, p_minus = plan.positions(times + h), plan.positions(times - h)
    v_plus, v_minus = plan.velocities(times + h), plan.velocities(times - h)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), plan.velocities(times), atol=1e-6)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), plan.accelerations(times), atol=1e-5)


def test_one_keyframe_is_the_final_scenario() -> None:
    paper = load_scenario("paper-3d")
    final = paper.final.model_dump(exclude_none=True)
    one = load_scenario(
        "paper-3d",
        final=None,
        duration=None,
        keyframes=[{**final, "duration": paper.duration}],
    )
    assert isinstance(paper.plan(), DeformationPlan) and isinstance(one.plan(), KeyframedPlan)
    assert one.duration == paper.duration
    t = np.linspace(-1.0, paper.episode_time + 1.0, 301)
    a, b = paper.plan().sample(t), one.plan().sample(t)
    for name in ("E", "Q", "d", "strains", "angles", "positions", "velocities", "accelerations"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, err_msg=name)
    assert one.plan().min_duration() == pytest.approx(paper.plan().min_duration(), rel=1e-9)
    assert paper.keyframe_list()[0].duration == paper.duration


def test_strain_certificate_is_checked_per_segment() -> None:
    data = load_scenario("narrow-passage").model_dump(exclude_none=True)
    data["obstacles"] = []  # the strain certificate alone
    frames = data["keyframes"]
    frames[1]["principal_strains"] = [1.0, 0.55, 1.0]  # below eps_min = 0.45 / 0.8 = 0.5625
    with pytest.raises(UnsafePlanError) as err:
        load_scenario(data)
    assert err.value.field == "keyframes[1]"
    assert "0.55" in str(err.value) and "0.5625" in str(err.value)
    kept = load_scenario(data, allow_unsafe=True)
    assert kept.plan().segment_min_strains() == pytest.approx([0.6, 0.55, 0.55])


def test_duration_scales_every_keyframe(twisted) -> None:
    fast = twisted.replace(duration=twisted.duration / 2)
    assert [f.duration for f in fast.keyframes] == pytest.approx([2.0, 1.5, 2.5])
    assert [f.hold for f in fast.keyframes] == pytest.approx([0.5, 0.0, 0.25])
    scaled = twisted.plan().with_duration(twisted.duration / 2)
    t = np.linspace(0, fast.duration, 97)
    np.testing.assert_allclose(fast.plan().positions(t), scaled.positions(t), atol=1e-12)
    np.testing.assert_allclose(
        fast.plan().positions(t), twisted.plan().positions(2 * t), atol=1e-12
    )
    # kinematic T*: flown in T*, the peak speed or acceleration is exactly at its limit
    plan = twisted.plan()
    star = plan.with_duration(plan.min_duration(v_max=1.0, a_max=2.0))
    tt = np.linspace(0, star.end_time, 20001)
    v = np.linalg.norm(star.velocities(tt), axis=-1).max()
    a = np.linalg.norm(star.accelerations(tt), axis=-1).max()
    assert max(v / 1.0, a / 2.0) == pytest.approx(1.0, rel=1e-3)


def test_keyframe_field_errors_name_the_keyframe() -> None:
    base = {"name": "x", "initial_positions": [[0, 0, 1], [1, 0, 1]]}
    with pytest.raises(ScenarioError) as err:
        load_scenario({**base, "keyframes": [{"principal_strains": [1, 1, 1], "duration": 0}]})
    assert err.value.field == "keyframes[0].duration"
    with pytest.raises(ScenarioError) as err:
        load_scenario(
            {
                **base,
                "keyframes": [
                    {"principal_strains": [1, 1, 1], "duration": 1},
                    {"principal_strains": [1, -1, 1], "duration": 1},
                ],
            }
        )
    assert err.value.field == "keyframes[1].principal_strains"
    with pytest.raises(ScenarioError, match="keyframes' total 3"):
        load_scenario(
            {**base, "duration": 5, "keyframes": [{"E": np.eye(3).tolist(), "duration": 3}]}
        )
    with pytest.raises(ScenarioError) as err:
        load_scenario(
            {
                **base,
                "final": {"principal_strains": [1, 1, 1]},
                "keyframes": [{"principal_strains": [1, 1, 1], "duration": 1}],
            }
        )
    assert err.value.field == "final"
    with pytest.raises(ScenarioError) as err:
        load_scenario({**base, "keyframes": []})
    assert err.value.field == "keyframes"


def test_keyframed_yaml_round_trip(tmp_path, twisted) -> None:
    path = tmp_path / "twisted.yaml"
    path.write_text(twisted.to_yaml())
    again = load_scenario(path)
    assert again == twisted
    t = np.linspace(0, twisted.episode_time, 50)
    np.testing.assert_allclose(again.plan().positions(t), twisted.plan().positions(t))


def test_a_duration_override_scales_a_keyframed_builtin() -> None:
    base = load_scenario("narrow-passage")
    fast = load_scenario("narrow-passage", duration=14.0, hold=1.0)
    assert fast.duration == 14.0 and fast.hold == 1.0
    assert [f.duration for f in fast.keyframes] == pytest.approx([5.0, 4.0, 4.0])
    np.testing.assert_allclose(
        fast.plan().positions(np.linspace(0, 14, 29)),
        base.plan().positions(np.linspace(0, 28, 29)),
        atol=1e-12,
    )
    assert load_scenario(TWISTED, duration=27.0).duration == 27.0


_vec = st.tuples(*[st.floats(-0.6, 0.6)] * 3)
_strains = st.tuples(*[st.floats(0.6, 1.5)] * 3)
_frame = st.fixed_dictionaries(
    {
        "principal_strains": _strains,
        "angles": _vec,
        "rotation": _vec,
        "translation": _vec,
        "duration": st.floats(0.5, 4.0),
        "hold": st.sampled_from([0.0, 0.5]),
    }
)


@settings(max_examples=25, deadline=None)
@given(frames=st.lists(_frame, min_size=1, max_size=3))
def test_random_keyframes_are_c2_and_the_speed_bound_holds(frames) -> None:
    from cdeform_env.planner.clearance import segment_speed_bound

    scen = load_scenario(
        {
            "name": "random",
            "initial_positions": [[0, 0, 1], [2, 0, 1], [0, 2, 1], [0.5, 0.5, 3]],
            "center": "centroid",
            "keyframes": frames,
        },
        allow_unsafe=True,
    )
    plan = scen.plan()
    for start, reached, _ in plan.keyframe_times():
        for t in (start, reached):
            smp = plan.sample(np.array([t - 1e-9, t, t + 1e-9]))
            np.testing.assert_allclose(smp.positions[0], smp.positions[2], atol=1e-7)
            np.testing.assert_allclose(smp.velocities[1], 0.0, atol=1e-12)
            np.testing.assert_allclose(smp.accelerations[1], 0.0, atol=1e-12)
    for seg in plan.segments:
        t = np.linspace(seg.t0, seg.end_time, 801)
        speed = np.linalg.norm(seg.velocities(t), axis=-1).max(axis=0)
        assert np.all(speed <= segment_speed_bound(seg) * (1 + 1e-12) + 1e-12)
        # strains of E(t) stay between the two keyframes' (the exact per-segment certificate)
        assert plan.sample(t).strains.min() >= seg.min_strain() - 1e-12


def test_keyframes_and_trajectories_do_not_mix(figure8) -> None:
    path, _ = figure8()
    with pytest.raises(ScenarioError) as err:
        load_scenario(
            {
                "name": "mixed",
                "initial_positions": [[1, 1, 1]],
                "trajectories": {"cf1": str(path)},
                "relative": True,
                "keyframes": [{"principal_strains": [1, 1, 1], "duration": 1}],
            }
        )
    assert err.value.field == "keyframes"
