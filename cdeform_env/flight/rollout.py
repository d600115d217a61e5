"""Fly one episode: the loop between a built env and a controller object.

``fly(env, controller) -> Recording`` resets both with one seed and steps the env with the
controller's actions until every drone has ended (truncation at the scenario's episode time at
the latest), recording a snapshot per control step. It takes OBJECTS: the env (``make_env``)
and a controller with ``reset(seed)`` / ``act(observations)``; building them, and resolving a
controller by name, is the caller's job (``cdeform_env.runs`` does it for the CLI, the
leaderboard and training). The caller also owns the env: ``fly`` does not close it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from cdeform_env.flight.recording import Recorder, Recording

__all__ = ["fly", "flight_meta"]


def flight_meta(env: Any, controller: Any, seed: int | None) -> dict[str, Any]:
    """The metadata a recording carries: scenario, controller, seed, safety margins, options.

    ``controller`` is the controller's name (or the object, whose ``name`` attribute or class
    name is used). ``env_options`` is the env's options without the reward weights.
    """
    scen, opt = env.scenario, env.options
    if not isinstance(controller, str):
        controller = getattr(controller, "name", None) or type(controller).__name__
    extra: dict[str, Any] = {}
    if scen.obstacles:  # what figures and animations draw (planner.obstacles' fields)
        extra["obstacles"] = [
            {**o.model_dump(exclude_none=True), "name": name}
            for o, name in zip(scen.obstacles, scen.obstacle_names, strict=True)
        ]
    return {
        "scenario": scen.name,
        "controller": controller,
        "seed": seed,
        "delta": scen.delta,
        "radius": scen.radius,
        "leaders": scen.leader_indices if opt.reference == "leaders" else None,
        "dimension": scen.dimension,
        "dt": env.control_dt,
        "action_type": opt.action_type,
        "profile": opt.profile,
        "onboard": opt.onboard if opt.action_type == "setpoint" else "pid",
        "positioning": opt.positioning,
        "drone_model": opt.drone_model,
        "duration": scen.duration,
        "hold": scen.hold,
        "t0": scen.t0,
        "env_options": {k: v for k, v in opt.to_dict().items() if k != "reward_weights"},
        **extra,
    }


def fly(
    env: Any,
    controller: Any,
    *,
    seed: int = 0,
    meta: Mapping[str, Any] | None = None,
    progress: bool = False,
) -> Recording:
    """Fly one seeded episode of ``env`` with ``controller`` from reset to the end.

    ``meta`` entries replace or extend :func:`flight_meta`'s (e.g. the controller's spec as
    the user wrote it, or the env options as given rather than as resolved).
    """
    obs, _ = env.reset(seed=seed)
    controller.reset(seed=seed)
    info = flight_meta(env, controller, seed)
    info.update(meta or {})
    recorder = Recorder(info)
    recorder.add(env.snapshot())
    bar = None
    if progress:
        total = math.ceil(env.scenario.episode_time / env.control_dt - 1e-9)
        bar = _progress_bar(total, f"{env.scenario.name} / {info['controller']}")
    try:
        while env.agents:
            actions = controller.act(obs)
            obs, _, _, _, _ = env.step(actions)
            recorder.add(env.snapshot())
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return recorder.to_recording(env.possible_agents)


def _progress_bar(total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False)
