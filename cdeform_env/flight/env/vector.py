"""A native vector env of many teams on the batched backend: one slot per agent, no SuperSuit.

~510 lines: the gymnasium VectorEnv API, per-team episodes and partial resets, and the array
versions of the ParallelEnv's per-step work (references per team, neighbours within teams,
events, observations, rewards) that a per-agent dict API cannot share.

:class:`BatchedVectorEnv` flies ``n_teams`` teams of one scenario (or a fresh scenario per team
episode from ``scenario_fn``) as one :class:`~cdeform_env.flight.physics.batched.BatchedWorld`
with one onboard stack, estimator, wind and disturbance over all ``M = n_teams x N`` drones,
so a control step is a fixed number of numpy passes whatever the number of teams. It is a
gymnasium :class:`~gymnasium.vector.VectorEnv` whose ``num_envs`` slots are the agents (slot
``b*N + i`` is drone ``cf{i+1}`` of team ``b``), with the observations, actions, rewards and
events of :class:`~cdeform_env.flight.env.parallel.CdeformParallelEnv` (the same modules build
them) and gymnasium's SAME_STEP auto-reset:

- per-team episodes: a team ends when its time is up (every slot truncated) or when one of its
  drones ends (collision, crash, tilt, out_of_arena: that drone terminated, its teammates
  truncated: what train/randomized.py does for SuperSuit); it is reset within the same
  :meth:`step`, ``infos["final_obs"]`` (M, D) holds the last observation of the ended slots
  (mask ``infos["_final_obs"]``) and the returned observation is the new episode's first;
- ``infos`` are arrays over slots: ``t``, ``tracking_error`` (true, m), ``nearest_distance``,
  ``event`` (int codes: 0 while flying, else ``EVENT_CODES[kind]`` of the kind that ended the
  drone, as the ParallelEnv's infos), plus ``events`` (a list of ``{team, agent, kind, other,
  t}`` with the names) on steps with events.

Differences from a PettingZoo env per team (documented, not hidden): one random generator
drives every team (seeded by ``reset(seed)``; same seed, same flights), the wind's shared gust
is shared by all teams, and the firmware loops' 100/500 Hz ticks run on one clock, so a team
reset mid-phase starts its 100 Hz position loop at that phase. ``reference`` must be
``global`` (leaders need per-team leader indices).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from cdeform_env.common.errors import OptionError, ValidationError
from cdeform_env.flight.control.onboard import OnboardStack
from cdeform_env.flight.control.setpoint import FirmwareState
from cdeform_env.flight.disturbance import Disturbance
from cdeform_env.flight.drone_models import get_drone_model
from cdeform_env.flight.env.actions import make_action_mode
from cdeform_env.flight.env.events import EVENT_CODES, NO_EVENT, arena_box, detect_events
from cdeform_env.flight.env.observation import ObservationBuilder
from cdeform_env.flight.env.options import EnvOptions
from cdeform_env.flight.env.reference import PlanCache
from cdeform_env.flight.env.rewards import RewardFunction
from cdeform_env.flight.estimation.kalman import OnboardEstimator
from cdeform_env.flight.estimation.positioning import estimator_config, positioning_noise
from cdeform_env.flight.physics.batched import BatchedWorld
from cdeform_env.flight.wind import WindModel
from cdeform_env.planner.scenario import Scenario, load_scenario

__all__ = ["BatchedVectorEnv", "team_knn", "team_nearest"]

ScenarioFn = Callable[[np.random.Generator], Scenario]


class _ControllerView:
    """The ParallelEnv attributes controllers read, for the vector env's slots."""

    def __init__(self, venv: BatchedVectorEnv) -> None:
        self._venv = venv
        self.possible_agents = venv.possible_agents
        self.obs_layout = venv.obs_layout
        self.drone_model = venv.drone_model
        self.control_dt = venv.control_dt

    @property
    def options(self) -> EnvOptions:
        return self._venv.options

    def action_space(self, agent: str) -> spaces.Box:
        return self._venv.single_action_space

    @property
    def onboard_controller(self) -> str:
        return self._venv.onboard_controller

    @onboard_controller.setter
    def onboard_controller(self, name: str) -> None:
        self._venv.onboard_controller = name


def team_knn(pos: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest other drones of the same team: ``pos`` (B, N, 3) -> global row indices
    and squared distances (B*N, min(k, N-1)), nearest first (ties: lower index first)."""
    b, n, _ = pos.shape
    kk = min(k, n - 1)
    if kk <= 0:
        return np.zeros((b * n, 0), dtype=int), np.zeros((b * n, 0))
    diff = pos[:, None, :, :] - pos[:, :, None, :]
    diff *= diff
    d2 = diff[..., 0] + diff[..., 1] + diff[..., 2]  # [b, i, j]
    d2[:, np.arange(n), np.arange(n)] = np.inf
    idx = np.argsort(d2, axis=2, kind="stable")[:, :, :kk]
    dist = np.take_along_axis(d2, idx, axis=2)
    glob = idx + (np.arange(b) * n)[:, None, None]
    return glob.reshape(b * n, kk), dist.reshape(b * n, kk)


def team_nearest(pos: np.ndarray) -> np.ndarray:
    """Distance (B*N,) from each drone to the nearest other drone of its team (inf alone)."""
    b, n, _ = pos.shape
    if n < 2:
        return np.full(b * n, np.inf)
    diff = pos[:, None, :, :] - pos[:, :, None, :]
    diff *= diff
    d2 = diff[..., 0] + diff[..., 1] + diff[..., 2]
    d2[:, np.arange(n), np.arange(n)] = np.inf
    return np.sqrt(d2.min(axis=2)).reshape(b * n)


class BatchedVectorEnv(VectorEnv):
    """``n_teams`` teams flying on the batched backend, one slot per agent (module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "name": "cdeform_batched_v0"}

    def __init__(
        self,
        scenario: str | Path | Scenario | dict = "paper-3d",
        n_teams: int = 16,
        *,
        scenario_fn: ScenarioFn | None = None,
        **options: Any,
    ) -> None:
        if isinstance(n_teams, bool) or int(n_teams) != n_teams or n_teams < 1:
            raise ValidationError("n_teams", n_teams, "a positive integer")
        if options.get("physics", "batched") != "batched":
            raise OptionError("physics", options["physics"], "'batched' for the vector env")
        opt = self.options = EnvOptions.from_kwargs(**{**options, "physics": "batched"})
        if opt.reference != "global":
            raise OptionError("reference", opt.reference, "'global' in the vector env")
        if opt.render_mode is not None:
            raise OptionError("render_mode", opt.render_mode, "None in the vector env")
        self.scenario = load_scenario(scenario)
        self.scenario_fn = scenario_fn
        self.n_teams = b = int(n_teams)
        self.team_size = n = self.scenario.n_drones
        self.num_envs = m = b * n
        self.drone_model = model = get_drone_model(opt.drone_model)
        self.control_dt = 1.0 / opt.control_hz
        self.possible_agents = [f"e{t}_cf{i + 1}" for t in range(b) for i in range(n)]
        self._act = make_action_mode(opt.action_type, model, m)
        self._obs = ObservationBuilder(m, opt.neighbors, self._act.dim, self._act.high)
        self._tau_slice = self._obs.layout["tau"]
        self.single_observation_space = self._obs.space()
        self.single_action_space = self._act.space()
        self.observation_space = spaces.Box(
            np.tile(self._obs.low, (m, 1)), np.tile(self._obs.high, (m, 1)), dtype=np.float32
        )
        low = np.asarray(self.single_action_space.low)
        high = np.asarray(self.single_action_space.high)
        self.action_space = spaces.Box(
            np.tile(low, (m, 1)), np.tile(high, (m, 1)), dtype=np.float32
        )
        self._high = high.astype(float)
        est_cfg = estimator_config(opt.positioning, opt.latency)
        self._estimator = (
            None
            if est_cfg is None
            else OnboardEstimator(m, opt.physics_hz, est_cfg, positioning_noise(opt.positioning))
        )
        self._stack = (
            OnboardStack(model, m, opt.physics_hz, opt.onboard) if self._act.onboard else None
        )
        self._wind = WindModel(opt.wind, m, self.control_dt) if opt.wind is not None else None
        self._disturbance = (
            Disturbance(opt.disturbance, m, self.control_dt) if opt.disturbance else None
        )
        self.world = BatchedWorld(
            n,
            model,
            opt.physics_hz,
            n_teams=b,
            ground_effect=opt.ground_effect,
            drag=opt.drag,
            downwash=opt.downwash,
            motor_lag=opt.motor_lag,
            obstacles=self.scenario.obstacles,
        )
        scen = self.scenario
        self._reward = RewardFunction(opt.reward_weights, scen.delta, scen.radius, self._act.hover)
        self._cos_max_tilt = math.cos(opt.max_tilt)
        self._scenarios: list[Scenario] = [scen] * b
        self._caches: list[PlanCache] = [PlanCache(scen.plan(), opt.control_hz)] * b
        self._max_steps = np.zeros(b, dtype=int)
        self._box_c = np.zeros((m, 3))
        self._box_h = np.zeros((m, 3))
        self._steps = np.zeros(b, dtype=int)
        self._alive = np.ones(m, dtype=bool)
        self._last_action = np.zeros((m, self._act.dim))
        self._rng = np.random.default_rng()
        self._ready = False

    # ------------------------------------------------------------------ accessors
    @property
    def obs_layout(self) -> dict[str, slice]:
        """Observation field name -> slice (the ParallelEnv's layout)."""
        return dict(self._obs.layout)

    @property
    def action_layout(self) -> dict[str, slice]:
        """Action component name -> slice."""
        return self._act.layout

    @property
    def hover_action(self) -> np.ndarray | None:
        """(A,) action that hovers a nominal drone (None for ``setpoint``)."""
        hover = self._act.hover
        return None if hover is None else hover.copy()

    @property
    def onboard_controller(self) -> str:
        """The onboard controller flying ``setpoint`` actions (settable, as in the env)."""
        return self.options.onboard

    @onboard_controller.setter
    def onboard_controller(self, name: str) -> None:
        self.options = self.options.replace(onboard=name)
        if self._stack is not None:
            self._stack.select(name)

    def controller_env(self) -> _ControllerView:
        """What a controller built with ``agents.make(name, view)`` reads of an env, over all
        M slots (``possible_agents``, ``obs_layout``, ``options``, ``drone_model``,
        ``control_dt``, ``action_space(agent)``, a settable ``onboard_controller``)."""
        return _ControllerView(self)

    @property
    def team_steps(self) -> np.ndarray:
        """(B,) control steps since each team's episode started."""
        return self._steps.copy()

    def true_positions(self) -> np.ndarray:
        """(M, 3) true positions of every slot's drone."""
        return self._pos.copy()

    def references(self) -> np.ndarray:
        """(M, 3) reference positions of every slot at its team's current time."""
        return self._ref_pos.copy()

    def team_scenario(self, team: int) -> Scenario:
        """The scenario team ``team`` flies in its current episode."""
        return self._scenarios[team]

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every team's episode (``seed`` reseeds the one generator)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._reset_teams(np.ones(self.n_teams, dtype=bool), full=True)
        self._ready = True
        obs = self._observe()
        return obs, self._infos(np.full(self.num_envs, NO_EVENT, dtype=np.int64))

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every team: ``actions`` (M, A) clipped into the Box; returns
        (obs (M, D), rewards (M,), terminations (M,), truncations (M,), infos)."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        m, n = self.num_envs, self.team_size
        a = np.asarray(actions, dtype=float)
        if a.shape != (m, self._act.dim):
            raise ValidationError("actions", f"shape {a.shape}", f"shape {(m, self._act.dim)}")
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ValidationError(
                "actions", f"non-finite row {bad} ({self.possible_agents[bad]})", "finite values"
            )
        a = np.minimum(np.maximum(a, -self._high), self._high)
        self._last_action = a
        self._advance_physics()
        self._steps += 1
        state = self.world.state()
        ground, pairs, hits = self.world.contact_report()
        box = (self._box_c, self._box_h)
        ended = detect_events(
            state.position,
            state.rotation,
            self._alive,
            ground,
            pairs,
            box,
            self._cos_max_tilt,
            hits if self.world.obstacles else None,
        )
        obs = self._observe()
        crashed = None
        kinds = np.full(m, NO_EVENT, dtype=np.int64)
        events: list[dict[str, Any]] = []
        if ended:
            crashed = np.zeros(m)
            for i, (kind, other) in sorted(ended.items()):
                crashed[i] = 1.0
                kinds[i] = EVENT_CODES[kind]
                team = i // n
                events.append(
                    {
                        "team": team,
                        "agent": f"cf{i % n + 1}",
                        "kind": kind,
                        "other": self._other_name(kind, other),
                        "t": float(self._steps[team] * self.control_dt),
                    }
                )
        rew = self._reward(self._track_err, self._nearest, crashed, a)
        term = crashed > 0 if crashed is not None else np.zeros(m, dtype=bool)
        team_done = self._steps >= self._max_steps
        if ended:
            team_done |= term.reshape(self.n_teams, n).any(axis=1)
        trunc = np.repeat(team_done, n) & ~term
        infos = self._infos(kinds)
        if events:
            infos["events"] = events
        if team_done.any():
            done_slots = np.repeat(team_done, n)
            infos["final_obs"] = obs
            infos["_final_obs"] = done_slots
            self._reset_teams(team_done)
            obs = self._observe()
        return obs, rew, term, trunc, infos

    def close(self, **kwargs: Any) -> None:
        """Nothing to free (numpy only)."""
        self._ready = False

    # ------------------------------------------------------------------ internals
    def _reset_teams(self, teams: np.ndarray, full: bool = False) -> None:
        """New episodes for the teams ``teams`` (B,) bool (all of them when ``full``)."""
        opt, model, n, rng = self.options, self.drone_model, self.team_size, self._rng
        for t in np.flatnonzero(teams).tolist():
            if self.scenario_fn is not None:
                scen = self._new_scenario()
                self._scenarios[t] = scen
                self._caches[t] = PlanCache(scen.plan(), opt.control_hz)
            scen = self._scenarios[t]
            self._max_steps[t] = math.ceil(scen.episode_time * opt.control_hz - 1e-9)
            c, h = arena_box(None if scen.arena is None else (scen.arena.low, scen.arena.high))
            self._box_c[t * n : (t + 1) * n] = c
            self._box_h[t * n : (t + 1) * n] = h
        rows = np.repeat(teams, n)
        k = int(rows.sum())
        positions = np.concatenate(
            [self._scenarios[t].positions_array for t in np.flatnonzero(teams).tolist()]
        )
        mass_scale = kf_scale = np.ones(k)
        if opt.randomize:
            mass_scale = 1.0 + opt.randomize * rng.uniform(-1.0, 1.0, k)
            kf_scale = 1.0 + opt.randomize * rng.uniform(-1.0, 1.0, k)
        hover = np.sqrt(model.mass * mass_scale * model.g / (4.0 * model.kf * kf_scale))
        rpm0 = np.repeat(hover[:, None], 4, axis=1)
        world = self.world
        if full:
            world.reset(positions, mass_scale=mass_scale, kf_scale=kf_scale, rpm0=rpm0)
        else:
            world.reset_rows(rows, positions, mass_scale=mass_scale, kf_scale=kf_scale, rpm0=rpm0)
        st = world.state()
        if self._estimator is not None:
            if full:
                self._estimator.reset(rng, st.position, st.velocity)
            else:
                self._estimator.reset_rows(rows, rng, st.position, st.velocity)
        if self._stack is not None:
            fw = FirmwareState.from_flu(
                st.position, st.velocity, st.rotation, st.rpy, st.angular_velocity_body
            )
            hover_pwm = self._stack.hover_pwm(world.masses, world.kf / model.kf)
            self._stack.reset(fw, hover_pwm, None if full else rows)
        for part in (self._wind, self._disturbance):
            if part is not None:
                part.reset(rng) if full else part.reset_rows(rows, rng)
        self._steps[teams] = 0
        self._last_action = self._last_action.copy()
        self._last_action[rows] = 0.0

    def _other_name(self, kind: str, other: int) -> str | None:
        """What an event names: the other drone of a collision (cfK), the obstacle touched."""
        if other < 0:
            return None
        if kind == "obstacle":
            return self.scenario.obstacle_names[other]
        return f"cf{other % self.team_size + 1}"

    def _new_scenario(self) -> Scenario:
        scen = self.scenario_fn(self._rng)  # type: ignore[misc]
        base = self.scenario
        same = (scen.n_drones, scen.delta, scen.radius, list(scen.obstacles)) == (
            self.team_size,
            base.delta,
            base.radius,
            list(base.obstacles),
        )
        if not same:
            raise ValidationError(
                "scenario_fn",
                f"{scen.name!r} ({scen.n_drones} drones, delta {scen.delta}, r {scen.radius}, "
                f"{len(scen.obstacles)} obstacles)",
                f"{self.team_size} drones, delta {base.delta}, radius {base.radius} and the "
                "obstacles of the scenario the vector env was built with",
            )
        return scen

    def _advance_physics(self) -> None:
        """One control step of physics (CdeformParallelEnv._advance_physics, all teams)."""
        world, n_sub = self.world, self.options.substeps
        force = None
        if self._wind is not None:
            force = self._wind.force(self._vel)
        if self._disturbance is not None:
            push = self._disturbance.force()
            force = push if force is None else force + push
        act, est, stack = self._act, self._estimator, self._stack
        if stack is None:
            rpm = act.rpm(self._last_action)
            if est is None:
                world.step(rpm, n_sub, external_force=force)
                return
        else:
            stack.command(act.setpoint(self._last_action))
        for _ in range(n_sub):
            st = world.flight_state()
            pos, vel = st.position, st.velocity
            if est is not None:
                est.step(pos, vel)
                pos, vel = est.position, est.velocity
            if stack is not None:
                rpm = stack.step(
                    FirmwareState.from_flu(pos, vel, st.rotation, st.rpy, st.angular_velocity_body)
                )
            world.step(rpm, 1, external_force=force)

    def _reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(M, 3) reference position, velocity, acceleration and (M,) tau at each team's step."""
        n, b = self.team_size, self.n_teams
        steps = self._steps
        if self.scenario_fn is None and (steps == steps[0]).all():  # one plan, one time
            pos, vel, acc, tau = self._caches[0].at(int(steps[0]))
            return (
                np.tile(pos, (b, 1)),
                np.tile(vel, (b, 1)),
                np.tile(acc, (b, 1)),
                np.full(b * n, tau),
            )
        parts: dict[tuple[int, int], tuple] = {}
        rows = []
        for t in range(self.n_teams):
            key = (id(self._caches[t]), int(self._steps[t]))
            got = parts.get(key)
            if got is None:
                got = parts[key] = self._caches[t].at(key[1])
            rows.append(got)
        pos = np.concatenate([r[0] for r in rows])
        vel = np.concatenate([r[1] for r in rows])
        acc = np.concatenate([r[2] for r in rows])
        tau = np.repeat(np.array([r[3] for r in rows]), n)
        return pos, vel, acc, tau

    def _observe(self) -> np.ndarray:
        """Observations (M, D) and the per-slot tracking errors and nearest distances."""
        st = self.world.state()
        b, n = self.n_teams, self.team_size
        pos, vel = st.position, st.velocity
        self._pos, self._vel = pos, vel
        est = self._estimator
        est_pos, est_vel = (pos, vel) if est is None else (est.position, est.velocity)
        ref_p, ref_v, ref_a, tau = self._reference()
        self._ref_pos = ref_p
        err = pos - ref_p
        self._track_err = np.sqrt((err * err).sum(axis=1))
        self._nearest = team_nearest(pos.reshape(b, n, 3))
        near = team_knn(est_pos.reshape(b, n, 3), self.options.neighbors)
        obs = self._obs.build(
            ref_p,
            ref_v,
            ref_a,
            est_pos,
            est_vel,
            st.rpy,
            st.angular_velocity_body,
            0.0,
            self._alive,
            self._last_action,
            near,
        )
        obs[:, self._tau_slice] = tau[:, None]
        return obs

    def _infos(self, kinds: np.ndarray) -> dict[str, Any]:
        n = self.team_size
        return {
            "t": np.repeat(self._steps * self.control_dt, n),
            "tracking_error": self._track_err.copy(),
            "nearest_distance": self._nearest.copy(),
            "event": kinds,
        }

    def __repr__(self) -> str:
        return (
            f"BatchedVectorEnv(scenario={self.scenario.name!r}, n_teams={self.n_teams}, "
            f"team_size={self.team_size}, action_type={self.options.action_type!r})"
        )
