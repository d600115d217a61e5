"""One PyBullet world holding N Crazyflies: bodies, rotor forces, aerodynamics, contacts.

~700 lines: the physics step's hot path (state reads, rotor forces, the aerodynamic terms,
contacts) stays in one class so each physics step costs as few Python calls as possible; the
state structs (state.py), the body builders (bodies.py) and rendering (render.py) live apart.

Conventions (see :mod:`cdeform_env.flight.drone_models`): world z up, body x forward / y left /
z up, quaternions xyzw (PyBullet order), ``rotation`` maps body to world, ``rpy`` are PyBullet's
Euler angles (roll about x, pitch about y, yaw about z, extrinsic XYZ == intrinsic ZYX).

Design notes

- Bodies are built once in ``__init__`` (primitive cylinder collision shape, no URDF, no mesh);
  ``reset`` only moves them. In DIRECT mode no visual shapes are created (PyBullet's tiny
  renderer then draws the collision shapes); in GUI mode coloured visual shapes are added.
- Per physics substep each active drone gets exactly 4 ``applyExternalForce`` calls (one per
  rotor, LINK_FRAME, at the rotor position) and 1 ``applyExternalTorque`` (yaw reaction). Every
  other force (wind, drag, downwash) is a force through the centre of mass: it is rotated into
  the body frame with the attitude read at the start of :meth:`PhysicsWorld.step` and split
  evenly over the 4 rotor forces (the rotors are symmetric about the centre of mass, so this
  adds no torque and costs no extra call). Ground effect scales each rotor's thrust.
- Aerodynamic state (position, attitude, velocity) is read once per :meth:`step` call (at its
  start) and held over its substeps; drag, downwash and the ground-effect gain are recomputed
  at most every ``physics_hz / aero_hz`` physics steps (100 Hz by default) and held between
  (the env steps one physics step at a time for the 500 Hz onboard loops). The state read is
  cached, so a ``state()`` after ``step()`` and the next ``step()`` share one read.
  :meth:`PhysicsWorld.flight_state` is the lighter read the onboard loops use every physics
  step (attitude, rates, velocity; no ``WorldState``, no rpm copy); it shares the same cache,
  so a ``state()`` or a ``step()`` needing the state after it issues no second PyBullet read.
- Inactive drones (``active[i] == False`` in :meth:`step`) have their motors off: no rotor
  force, torque, wind, drag or downwash; their rpm reads 0. They fall under gravity and lie on
  the ground, still colliding with everything (a crashed drone is a physical obstacle), and they
  produce no downwash on others. :meth:`PhysicsWorld.park` moves chosen drones out of the way
  (e.g. onto the ground far from the formation) at rest with motors stopped.
- Obstacles (``obstacles``, the scenario's boxes and cylinders) are static bodies built once
  by physics/obstacles.py (which documents the shapes and the contact test);
  :meth:`PhysicsWorld.contact_report` says which drone touches which.
- Pickling never carries the PyBullet client id: unpickling connects a new DIRECT client,
  builds new bodies and restores positions, orientations, velocities, rpm and the randomised
  mass / kf (docs/reference.md §4: SuperSuit copies envs with cloudpickle).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from cdeform_env.flight.drone_models import DroneModel, get_drone_model
from cdeform_env.flight.physics import aero
from cdeform_env.flight.physics.bodies import (
    build_calls,
    configure_client,
    connect,
    create_drone_bodies,
)
from cdeform_env.flight.physics.obstacles import create_obstacle_bodies
from cdeform_env.flight.physics.quiet import pybullet as p
from cdeform_env.flight.physics.render import Renderer
from cdeform_env.flight.physics.state import QUAT_TO_ROT, FlightView, WorldState, freeze
from cdeform_env.planner.obstacles import Obstacle

__all__ = ["PhysicsWorld"]


def _as_array(x: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        try:
            a = np.broadcast_to(a, shape)
        except ValueError:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}") from None
    # cheap finiteness test first (a sum of finite values can only overflow to inf)
    if not math.isfinite(a.sum()) and not np.isfinite(a).all():
        raise ValueError(f"{name} contains non-finite values")
    return a


class PhysicsWorld:
    """N drones of one model in one PyBullet client (DIRECT, or GUI when ``gui=True``)."""

    def __init__(
        self,
        n_drones: int,
        model: DroneModel | str,
        physics_hz: int = 240,
        *,
        ground_effect: bool = False,
        drag: bool = False,
        downwash: bool = False,
        motor_lag: bool = False,
        gui: bool = False,
        aero_hz: int = 100,
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        if int(n_drones) != n_drones or n_drones < 1:
            raise ValueError(f"n_drones must be a positive integer, got {n_drones!r}")
        if int(physics_hz) != physics_hz or physics_hz < 1:
            raise ValueError(f"physics_hz must be a positive integer, got {physics_hz!r}")
        self._cid: int | None = None
        self.n_drones = int(n_drones)
        self.model = get_drone_model(model)
        self.physics_hz = int(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.ground_effect = bool(ground_effect)
        self.drag = bool(drag)
        self.downwash = bool(downwash)
        self.motor_lag = bool(motor_lag)
        self.gui = bool(gui)
        self.aero_hz = int(aero_hz)
        self.aero_every = max(1, round(self.physics_hz / self.aero_hz))
        self._aero: tuple[int, np.ndarray, np.ndarray | None] | None = None
        self._cid = connect(self.gui)
        try:
            if self.gui:
                p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self._cid)
            self.plane_id = configure_client(self._cid, self.model, self.physics_hz)
            self.body_ids: tuple[int, ...] = tuple(
                create_drone_bodies(self._cid, self.model, self.n_drones, visual=self.gui)
            )
            self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
            self.obstacle_ids: tuple[int, ...] = tuple(
                create_obstacle_bodies(self._cid, self.obstacles, visual=self.gui)
            )
        except BaseException:
            self.close()
            raise
        self._index_of = {b: i for i, b in enumerate(self.body_ids)}
        self._obstacle_of = {b: k for k, b in enumerate(self.obstacle_ids)}
        n = self.n_drones
        self._mass_scale = np.ones(n)
        self._kf = np.full(n, self.model.kf)
        self._kf4 = np.full((n, 4), self.model.kf)  # _kf broadcast to the rotors
        self._rpm = np.zeros((n, 4))
        self._km_spin = self.model.km * np.asarray(self.model.spin_directions)
        self._rotor_pos = [[float(x), float(y), 0.0] for x, y in self.model.rotor_positions]
        self._bodies = list(self.body_ids)
        self._decay: dict[int, np.ndarray] = {}  # motor-lag decay factors per substep count
        # per-physics-step read caches (see _invalidate): raw PyBullet rows, attitude, state
        self._raw: np.ndarray | None = None
        self._flight: FlightView | None = None
        self._cache: WorldState | None = None
        self._render: Renderer | None = None  # made on the first render (markers live there)
        self.step_count = 0

    # ----------------------------------------------------------------------------- helpers
    @property
    def client_id(self) -> int:
        """The PyBullet physics client id (raises if closed)."""
        return self._check_open()

    @property
    def closed(self) -> bool:
        return self._cid is None

    @property
    def kf(self) -> np.ndarray:
        """Per-drone thrust coefficient (N,) after domain randomisation."""
        return self._kf.copy()

    @property
    def masses(self) -> np.ndarray:
        """Per-drone mass (N,) after domain randomisation."""
        return self.model.mass * self._mass_scale

    @property
    def time(self) -> float:
        """Simulated time since the last reset (s)."""
        return self.step_count * self.dt

    def _check_open(self) -> int:
        if self._cid is None:
            raise RuntimeError("PhysicsWorld is closed (close() was called); create a new one")
        return self._cid

    def _invalidate(self) -> None:
        """Forget the cached reads (the bodies moved)."""
        self._raw = None
        self._flight = None
        self._cache = None

    def _read_raw(self) -> np.ndarray:
        """(N, 13) position, quaternion, velocity, angular velocity (world): 2 PyBullet calls per
        drone, once per physics step (cached, read-only)."""
        raw = self._raw
        if raw is None:
            cid = self._check_open()
            gbpo, gbv = p.getBasePositionAndOrientation, p.getBaseVelocity
            flat: list[float] = []
            for b in self.body_ids:
                x, q = gbpo(b, cid)
                v, w = gbv(b, cid)
                flat += x
                flat += q
                flat += v
                flat += w
            raw = np.fromiter(flat, float, len(flat)).reshape(self.n_drones, 13)
            raw.flags.writeable = False
            self._raw = raw
        return raw

    def _read_flight(self) -> FlightView:
        """Rotation, rpy and body rates derived from :meth:`_read_raw` (cached, read-only)."""
        fv = self._flight
        if fv is not None:
            return fv
        a = self._read_raw()
        n = a.shape[0]
        quat = a[:, 3:7]
        rflat = (quat[:, :, None] * quat[:, None, :]).reshape(n, 16) @ QUAT_TO_ROT
        rpy = np.empty((n, 3))
        # roll = atan2(R21, R22) and yaw = atan2(R10, R00) in one call (columns 7, 3 and 8, 0)
        np.arctan2(rflat[:, 7::-4], rflat[:, 8::-8], out=rpy[:, ::2])
        pitch = rpy[:, 1]  # pitch = -asin(R20), R20 clipped to [-1, 1]
        np.maximum(rflat[:, 6], -1.0, out=pitch)
        np.minimum(pitch, 1.0, out=pitch)
        np.arcsin(pitch, out=pitch)
        np.negative(pitch, out=pitch)
        rot = rflat.reshape(n, 3, 3)
        avb = np.matmul(a[:, None, 10:13], rot).reshape(n, 3)
        # read-only: views made after their base is frozen inherit the flag (cheap)
        for arr in (rflat, rpy, avb):
            arr.flags.writeable = False
        fv = FlightView(
            position=a[:, 0:3],
            velocity=a[:, 7:10],
            rpy=rpy,
            angular_velocity_body=avb,
            rotation=rflat.reshape(n, 3, 3),
        )
        self._flight = fv
        return fv

    def _read_state(self) -> WorldState:
        """Read every body once (2 PyBullet calls per drone) and derive the rest in numpy."""
        st = self._cache
        if st is not None:
            return st
        fv = self._read_flight()
        a = self._raw
        rpm = self._rpm.copy()
        rpm.flags.writeable = False
        st = WorldState(
            position=fv.position,
            quaternion=a[:, 3:7],
            rotation=fv.rotation,
            rpy=fv.rpy,
            velocity=fv.velocity,
            angular_velocity_body=fv.angular_velocity_body,
            rpm=rpm,
        )
        self._cache = st
        return st

    # ----------------------------------------------------------------------------- public API
    def reset(
        self,
        positions: np.ndarray,
        *,
        mass_scale: np.ndarray | None = None,
        kf_scale: np.ndarray | None = None,
        rpm0: np.ndarray | None = None,
    ) -> None:
        """Move every drone to ``positions`` (N, 3), level (identity attitude), at rest.

        Bodies are not reloaded. ``mass_scale`` (N,) scales mass and inertia (same shape, denser
        drone); ``kf_scale`` (N,) scales the thrust coefficient (yaw coefficient unchanged);
        ``None`` means nominal (1). ``rpm0`` (N, 4) initial motor speeds (default hover rpm of
        the nominal model, so motor lag starts at hover), clipped to ``[0, max_rpm]``.
        """
        cid = self._check_open()
        n = self.n_drones
        pos = _as_array(positions, (n, 3), "positions")
        ms = np.ones(n) if mass_scale is None else _as_array(mass_scale, (n,), "mass_scale")
        ks = np.ones(n) if kf_scale is None else _as_array(kf_scale, (n,), "kf_scale")
        if np.any(ms <= 0) or np.any(ks <= 0):
            raise ValueError("mass_scale and kf_scale must be positive")
        if rpm0 is None:
            rpm = np.full((n, 4), self.model.hover_rpm)
        else:
            rpm = np.clip(_as_array(rpm0, (n, 4), "rpm0"), 0.0, self.model.max_rpm)
        ident = [0.0, 0.0, 0.0, 1.0]
        zero = [0.0, 0.0, 0.0]
        changed = ms != self._mass_scale
        inertia = self.model.inertia
        for i, (b, x) in enumerate(zip(self.body_ids, pos.tolist(), strict=True)):
            if changed[i]:
                s = float(ms[i])
                p.changeDynamics(
                    b,
                    -1,
                    mass=self.model.mass * s,
                    localInertiaDiagonal=(inertia * s).tolist(),
                    physicsClientId=cid,
                )
            p.resetBasePositionAndOrientation(b, x, ident, cid)
            p.resetBaseVelocity(b, zero, zero, cid)
        p.performCollisionDetection(physicsClientId=cid)
        self._mass_scale = ms.copy()
        self._kf = self.model.kf * ks
        self._kf4 = np.repeat(self._kf[:, None], 4, axis=1)
        self._rpm = np.array(rpm, dtype=float)
        self.step_count = 0
        self._aero = None
        self._invalidate()
        eye = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        self._cache = WorldState(
            position=pos.copy(),
            quaternion=np.tile(np.array(ident), (n, 1)),
            rotation=eye,
            rpy=np.zeros((n, 3)),
            velocity=np.zeros((n, 3)),
            angular_velocity_body=np.zeros((n, 3)),
            rpm=self._rpm.copy(),
        )
        freeze(self._cache)

    def step(
        self,
        rpm_cmd: np.ndarray,
        n_substeps: int,
        *,
        external_force: np.ndarray | None = None,
        active: np.ndarray | None = None,
    ) -> None:
        """Advance ``n_substeps`` physics steps holding the motor command ``rpm_cmd`` (N, 4).

        With ``motor_lag`` each motor follows the command as a first-order lag with the model's
        time constant (exact discretisation per substep); otherwise it jumps to it. Speeds are
        clipped to ``[0, max_rpm]``. ``external_force`` (N, 3) is a world-frame force through
        each centre of mass (wind). ``active`` (N,) bool: inactive drones get no forces and
        their motors stop (see the module docstring).
        """
        self._check_open()
        n = self.n_drones
        n_sub = int(n_substeps)
        if n_sub < 1 or n_sub != n_substeps:
            raise ValueError(f"n_substeps must be a positive integer, got {n_substeps!r}")
        model = self.model
        cmd = np.maximum(_as_array(rpm_cmd, (n, 4), "rpm_cmd"), 0.0)  # a new array
        np.minimum(cmd, model.max_rpm, out=cmd)
        if active is None:
            act = None
        else:
            act = np.broadcast_to(np.asarray(active, dtype=bool), (n,))
            if act.all():
                act = None
        need_state = self.ground_effect or self.drag or self.downwash or external_force is not None
        if act is None:
            bodies = self._bodies
        else:
            bodies = [b for b, a_ in zip(self.body_ids, act.tolist(), strict=True) if a_]

        if not (need_state or self.motor_lag):
            # fast path: forces constant over the substeps, built once as python floats
            if act is None:
                w2 = cmd * cmd
                yaws = np.dot(w2, self._km_spin).tolist()  # == w2 @ km_spin
                thrusts = np.multiply(w2, self._kf4, out=w2).tolist()  # == w2 * kf[:, None]
            else:
                cmd[~act] = 0.0
                w2 = cmd[act] ** 2
                yaws = np.dot(w2, self._km_spin).tolist()
                thrusts = (w2 * self._kf[act][:, None]).tolist()
            if n_sub == 1:
                self._apply_once(bodies, thrusts, yaws)
            else:
                self._run_substeps(build_calls(bodies, thrusts, yaws), None, n_sub)
            self._rpm = cmd
            self.step_count += n_sub
            self._invalidate()
            return

        # motor speeds over the substeps: (S, N, 4) with lag, (1, N, 4) without
        if self.motor_lag:
            decay = self._decay.get(n_sub)
            if decay is None:
                a = math.exp(-self.dt / model.motor_time_constant)
                decay = self._decay[n_sub] = a ** np.arange(1, n_sub + 1, dtype=float)
            rpm_traj = cmd + (self._rpm - cmd)[None] * decay[:, None, None]
        else:
            rpm_traj = cmd[None]  # cmd is a fresh array: writing through the view is fine
        if act is not None:
            rpm_traj[:, ~act] = 0.0
        w2 = rpm_traj * rpm_traj
        thrust = w2 * self._kf[None, :, None]  # (S, N, 4)
        yaw = w2 @ self._km_spin  # (S, N)

        # centre-of-mass force (world frame), then per-rotor share in the body frame
        com_body = None
        if need_state:
            st = self.flight_state()
            rot = st.rotation
            aero_world, ge_gain = self._aero_terms(st, rpm_traj[0], act)
            f_world = aero_world
            if external_force is not None:
                f_world = f_world + _as_array(external_force, (n, 3), "external_force")
            if ge_gain is not None:
                thrust = thrust * (1.0 + ge_gain)[None]
            if act is not None:
                f_world = f_world.copy()
                f_world[~act] = 0.0
            if np.any(f_world):
                com_body = 0.25 * np.matmul(f_world[:, None, :], rot).reshape(n, 3)

        if act is not None:
            thrust, yaw = thrust[:, act], yaw[:, act]
            if com_body is not None:
                com_body = com_body[act]
        tl, yl = thrust.tolist(), yaw.tolist()
        cb = None if com_body is None else com_body.tolist()
        if len(tl) == 1:
            if n_sub == 1:
                self._apply_once(bodies, tl[0], yl[0], cb)
            else:
                self._run_substeps(build_calls(bodies, tl[0], yl[0], cb), None, n_sub)
        else:
            per_sub = [build_calls(bodies, ts, ys, cb) for ts, ys in zip(tl, yl, strict=True)]
            self._run_substeps(None, per_sub, n_sub)

        self._rpm = rpm_traj[-1].copy()
        self.step_count += n_sub
        self._invalidate()

    def _aero_terms(
        self, st: WorldState | FlightView, rpm: np.ndarray, act: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Drag + downwash (N, 3, world) and the ground-effect thrust gain (N, 4) or None.

        Recomputed every ``aero_every`` physics steps (``aero_hz``, 100 Hz by default) and held
        in between: these forces change over tens of milliseconds, and evaluating them at the
        500 Hz the onboard loops need would cost more than the rest of the physics step.
        """
        cached = self._aero
        if cached is not None and self.step_count - cached[0] < self.aero_every:
            return cached[1], cached[2]
        model, n = self.model, self.n_drones
        rot = st.rotation
        f_world = np.zeros((n, 3))
        if self.drag:
            f_world += aero.drag_force(rpm, st.velocity, rot, model)
        if self.downwash:
            f_world += aero.downwash_forces(st.position, model, act)
        gain = None
        if self.ground_effect:
            rotor_xy = model.rotor_positions
            heights = (
                st.position[:, 2:3]
                + rot[:, 2, 0:1] * rotor_xy[:, 0]
                + (rot[:, 2, 1:2] * rotor_xy[:, 1])
            )  # (N, 4)
            gain = aero.ground_effect_thrust(np.ones((n, 4)), heights, model)
            gain = gain * (rot[:, 2, 2] > 0.0)[:, None]
        self._aero = (self.step_count, f_world, gain)
        return f_world, gain

    def flight_state(self) -> WorldState | FlightView:
        """What the firmware loops read every physics step: ``position``, ``velocity``,
        ``rpy``, ``angular_velocity_body`` and ``rotation`` (read-only arrays).

        Lighter than :meth:`state` (no ``WorldState``, no rpm copy) with the same values; it
        shares the per-step cache, so a following :meth:`state` or a :meth:`step` that needs
        the state does not read PyBullet again. Returns the cached ``WorldState`` itself when
        one exists (e.g. right after :meth:`reset`).
        """
        st = self._cache
        if st is not None:
            return st
        return self._read_flight()

    def park(self, indices: np.ndarray | list[int], positions: np.ndarray) -> None:
        """Move drones ``indices`` to ``positions`` (k, 3), level and at rest, motors stopped.

        Meant for ended (crashed) drones: put them out of the way, then pass ``active=False``
        for them to :meth:`step` so they get no forces (they stay where they are put, resting
        if put on the ground, and still collide). Other drones are untouched.
        """
        cid = self._check_open()
        idx = np.atleast_1d(np.asarray(indices, dtype=int))
        if idx.size == 0:
            return
        if np.any((idx < 0) | (idx >= self.n_drones)):
            raise ValueError(f"indices must be in [0, {self.n_drones}), got {idx.tolist()}")
        pos = _as_array(positions, (idx.size, 3), "positions")
        ident, zero = [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0]
        for i, x in zip(idx.tolist(), pos.tolist(), strict=True):
            p.resetBasePositionAndOrientation(self.body_ids[i], x, ident, cid)
            p.resetBaseVelocity(self.body_ids[i], zero, zero, cid)
        p.performCollisionDetection(physicsClientId=cid)
        rpm = self._rpm.copy()
        rpm[idx] = 0.0
        self._rpm = rpm
        self._aero = None  # parked drones no longer blow on the others
        self._invalidate()

    def _apply_once(
        self, bodies: list[int], thrusts: list, yaws: list, com: list | None = None
    ) -> None:
        """One physics step with the forces of :func:`_build_calls` applied directly (the
        per-substep path of the firmware action modes: no call list is built)."""
        cid = self._cid
        aef, aet = p.applyExternalForce, p.applyExternalTorque
        lf = p.LINK_FRAME
        r0, r1, r2, r3 = self._rotor_pos
        if com is None:
            for b, (t0, t1, t2, t3), y in zip(bodies, thrusts, yaws, strict=True):
                aef(b, -1, (0.0, 0.0, t0), r0, lf, cid)
                aef(b, -1, (0.0, 0.0, t1), r1, lf, cid)
                aef(b, -1, (0.0, 0.0, t2), r2, lf, cid)
                aef(b, -1, (0.0, 0.0, t3), r3, lf, cid)
                aet(b, -1, (0.0, 0.0, y), lf, cid)
        else:
            for b, (t0, t1, t2, t3), y, (cx, cy, cz) in zip(
                bodies, thrusts, yaws, com, strict=True
            ):
                aef(b, -1, (cx, cy, t0 + cz), r0, lf, cid)
                aef(b, -1, (cx, cy, t1 + cz), r1, lf, cid)
                aef(b, -1, (cx, cy, t2 + cz), r2, lf, cid)
                aef(b, -1, (cx, cy, t3 + cz), r3, lf, cid)
                aet(b, -1, (0.0, 0.0, y), lf, cid)
        p.stepSimulation(cid)

    def _run_substeps(self, calls: list | None, per_sub: list | None, n_sub: int) -> None:
        """The hot loop: per substep 4 rotor forces + 1 yaw torque per drone, then one step.

        ``calls`` is reused for every substep; otherwise ``per_sub[s]`` is used at substep s.
        """
        cid = self._cid
        aef, aet, stepsim = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
        lf = p.LINK_FRAME
        r0, r1, r2, r3 = self._rotor_pos
        for s in range(n_sub):
            for b, f0, f1, f2, f3, tq in calls if per_sub is None else per_sub[s]:
                aef(b, -1, f0, r0, lf, cid)
                aef(b, -1, f1, r1, lf, cid)
                aef(b, -1, f2, r2, lf, cid)
                aef(b, -1, f3, r3, lf, cid)
                aet(b, -1, tq, lf, cid)
            stepsim(cid)

    def state(self) -> WorldState:
        """Current state of every drone (reads PyBullet at most once per step).

        The arrays are read-only views of the world's cache (no copy per call); use
        ``WorldState.copy()`` or ``arr.copy()`` for writable arrays.
        """
        return self._read_state()

    def ground_contacts(self) -> np.ndarray:
        """(N,) bool: drone touching the ground plane (contacts of the last physics step)."""
        cid = self._check_open()
        out = np.zeros(self.n_drones, dtype=bool)
        for c in p.getContactPoints(bodyA=self.plane_id, physicsClientId=cid):
            for b in (c[1], c[2]):
                i = self._index_of.get(b)
                if i is not None:
                    out[i] = True
        return out

    def drone_contacts(self) -> list[tuple[int, int]]:
        """Sorted pairs ``(i, j)``, ``i < j``, of drones in contact (one getContactPoints call)."""
        cid = self._check_open()
        pairs = set()
        index_of = self._index_of
        for c in p.getContactPoints(physicsClientId=cid):
            i, j = index_of.get(c[1]), index_of.get(c[2])
            if i is not None and j is not None and i != j:
                pairs.add((i, j) if i < j else (j, i))
        return sorted(pairs)

    def contacts(self) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """:meth:`ground_contacts` and :meth:`drone_contacts` from one getContactPoints call."""
        ground, pairs, _ = self.contact_report()
        return ground, pairs

    def contact_report(self) -> tuple[np.ndarray, list[tuple[int, int]], np.ndarray]:
        """Ground contacts (N,) bool, drone pairs in contact and, per drone, the index of an
        obstacle it touches (N,) int (-1: none), all from one getContactPoints call."""
        cid = self._check_open()
        ground = np.zeros(self.n_drones, dtype=bool)
        hits = np.full(self.n_drones, -1, dtype=int)
        points = p.getContactPoints(physicsClientId=cid)
        if not points:
            return ground, [], hits
        plane, index_of, obstacle_of = self.plane_id, self._index_of, self._obstacle_of
        pairs = set()
        for c in points:
            a, b = c[1], c[2]
            if a == plane or b == plane:
                i = index_of.get(b if a == plane else a)
                if i is not None:
                    ground[i] = True
                continue
            i, j = index_of.get(a), index_of.get(b)
            if i is not None and j is not None:
                if i != j:
                    pairs.add((i, j) if i < j else (j, i))
                continue
            k = obstacle_of.get(b if i is not None else a)
            drone = i if i is not None else j
            if k is not None and drone is not None and hits[drone] < 0:
                hits[drone] = k
        return ground, sorted(pairs), hits

    def render(
        self,
        width: int = 640,
        height: int = 480,
        markers: np.ndarray | None = None,
        camera: dict | None = None,
    ) -> np.ndarray:
        """RGB image (H, W, 3) uint8 of the drones (and red ``markers``): see
        :meth:`~cdeform_env.flight.physics.render.Renderer.image`."""
        return self._renderer().image(width, height, markers, camera)

    def show_in_gui(self, markers: np.ndarray, camera: dict) -> None:
        """GUI mode: markers moved and the window's camera aimed (see render.Renderer)."""
        self._renderer().show_in_gui(markers, camera)

    def _renderer(self) -> Renderer:
        if self._render is None:
            self._render = Renderer(self)
        return self._render

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        cid, self._cid = self._cid, None
        if cid is not None:
            try:
                p.disconnect(physicsClientId=cid)
            except Exception:  # noqa: BLE001 - already gone (e.g. GUI window closed)
                pass

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __enter__(self) -> PhysicsWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        status = "closed" if self._cid is None else f"client {self._cid}"
        return (
            f"PhysicsWorld(n_drones={self.n_drones}, model={self.model.name!r}, "
            f"physics_hz={self.physics_hz}, {status})"
        )

    # ----------------------------------------------------------------------------- pickling
    def __getstate__(self) -> dict:
        self._check_open()
        st = self._read_state()
        cid = self._cid
        ang_world = [p.getBaseVelocity(b, cid)[1] for b in self.body_ids]
        return {
            "config": {
                "n_drones": self.n_drones,
                "model": self.model,
                "physics_hz": self.physics_hz,
                "ground_effect": self.ground_effect,
                "drag": self.drag,
                "downwash": self.downwash,
                "motor_lag": self.motor_lag,
                "aero_hz": self.aero_hz,
                "obstacles": self.obstacles,
            },
            "position": st.position.copy(),
            "quaternion": st.quaternion.copy(),
            "velocity": st.velocity.copy(),
            "angular_velocity": np.array(ang_world),
            "rpm": self._rpm.copy(),
            "mass_scale": self._mass_scale.copy(),
            "kf_scale": self._kf / self.model.kf,
            "step_count": self.step_count,
        }

    def __setstate__(self, state: dict) -> None:
        """Build a fresh DIRECT client and bodies, then restore the pickled state."""
        self.__init__(**state["config"], gui=False)
        self.reset(
            state["position"],
            mass_scale=state["mass_scale"],
            kf_scale=state["kf_scale"],
            rpm0=state["rpm"],
        )
        cid = self._cid
        for i, b in enumerate(self.body_ids):
            p.resetBasePositionAndOrientation(
                b, state["position"][i].tolist(), state["quaternion"][i].tolist(), cid
            )
            p.resetBaseVelocity(
                b, state["velocity"][i].tolist(), state["angular_velocity"][i].tolist(), cid
            )
        p.performCollisionDetection(physicsClientId=cid)
        self._rpm = np.array(state["rpm"], dtype=float)
        self.step_count = int(state["step_count"])
        self._invalidate()
