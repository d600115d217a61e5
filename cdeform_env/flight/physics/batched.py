"""The batched physics backend: every drone of every team in one numpy pass (no PyBullet).

~590 lines: PhysicsWorld's whole API (reset, step, state reads, aerodynamics, contacts, parking)
over teams, plus the integrator and its quaternion algebra, kept in one module so a physics
step is a fixed, small number of numpy calls.

:class:`BatchedWorld` holds ``n_teams x n_drones`` Crazyflies as arrays with one leading axis
of ``M = n_teams * n_drones`` rows (team ``b`` owns rows ``b*N .. b*N + N - 1``) and integrates
the same rigid-body dynamics :class:`~cdeform_env.flight.physics.world.PhysicsWorld` asks of
PyBullet, with the same force calls (read world.py): per rotor a body-frame force
``(cx, cy, t_i + cz)`` at the rotor position (``t_i = kf rpm_i^2``, ground-effect gain, ``c``
the body-frame quarter of the centre-of-mass force: wind, disturbance, drag, downwash), the
yaw reaction torque ``km sum(spin_i rpm_i^2)`` about body z, gravity, no damping. Integration is
PyBullet's (Bullet multibody, double precision): explicit accelerations from the current state
(rotational ``I w' = tau - w x I w`` in the body frame), velocities first, then positions and
the attitude from the NEW velocities (semi-implicit Euler), the quaternion advanced by the
exact rotation of ``w dt``. Motor lag, the aerodynamic hold at ``aero_hz``, inactive drones
(motors off, no forces) and parking follow world.py line by line.

Contacts are not a constraint solver: ground contact is the lowest point of the drone's
cylinder at or below ``CONTACT_MARGIN`` (it then rests: lifted onto the plane, velocities
zeroed), drone-drone contact is two cylinders of the same team overlapping within the margin
(level-cylinder test: horizontal centre distance < 2r and vertical < h), and an obstacle
(the scenario's static boxes and cylinders, physics/obstacles.py) is touched when the exact
signed distance (planner.obstacles) of a point of the drone's cylinder surface (2 rims of
:data:`RIM_POINTS` points and the 2 disc centres, so within 1.2 mm of the true surface) is
within the margin. The env ends all these drones at once (collision, obstacle, crash) and
parks them, so only the events matter, and those are the ones PyBullet reports
(tests/test_batched_backend.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cdeform_env.flight.drone_models import DroneModel, get_drone_model
from cdeform_env.flight.physics import aero
from cdeform_env.flight.physics.state import QUAT_TO_ROT, FlightView, WorldState
from cdeform_env.planner.obstacles import Obstacle

__all__ = ["CONTACT_MARGIN", "BatchedWorld", "team_downwash"]

#: PyBullet reports contact points up to about a millimetre apart (measured with the cylinder
#: bodies of bodies.py: ground contact at 0.5 mm above the plane, drones 1 mm apart in x).
CONTACT_MARGIN = 1.5e-3
#: Points per rim of the drone cylinder in the obstacle test (chord error r (1 - cos(pi/16))).
RIM_POINTS = 16


def team_downwash(
    positions: np.ndarray, model: DroneModel, active: np.ndarray | None = None
) -> np.ndarray:
    """:func:`aero.downwash_forces` of every team at once: ``positions`` (B, N, 3) -> (B, N, 3).

    The same bounded gym-pybullet-drones model, pairs only within a team.
    """
    pos = np.asarray(positions, dtype=float)
    b, n, _ = pos.shape
    out = np.zeros((b, n, 3))
    if n < 2:
        return out
    c1, c2, c3 = model.downwash
    z = pos[:, :, 2]
    dz = z[:, None, :] - z[:, :, None]  # [b, i, j] = z_j - z_i
    mask = (dz > 0.0) & (dz <= aero.DOWNWASH_DZ_MAX)
    if active is not None:
        act = np.asarray(active, dtype=bool).reshape(b, n)
        mask &= act[:, :, None] & act[:, None, :]
    tb, ti, tj = np.nonzero(mask)  # drone i of team tb below drone j
    if tb.size == 0:
        return out
    dzp = np.maximum(dz[tb, ti, tj], aero.DOWNWASH_DZ_MIN)
    flat = pos.reshape(b * n, 3)
    below, above = tb * n + ti, tb * n + tj
    dx = flat[above, 0] - flat[below, 0]
    dy = flat[above, 1] - flat[below, 1]
    alpha = np.minimum(
        (c1 * (model.prop_radius / 4.0) ** 2) / (dzp * dzp),
        aero.DOWNWASH_MAX_WEIGHTS * model.weight,
    )
    beta = np.maximum(c2 * dzp + c3, aero.DOWNWASH_BETA_MIN)
    gauss = np.exp(-0.5 * np.fmin((dx * dx + dy * dy) / (beta * beta), 1e4))
    out[:, :, 2] = -np.bincount(below, weights=alpha * gauss, minlength=b * n).reshape(b, n)
    return out


class BatchedWorld:
    """``n_teams`` teams of ``n_drones`` drones of one model, integrated in numpy.

    The API is :class:`PhysicsWorld`'s (``reset``, ``step``, ``flight_state``, ``state``,
    ``contacts``, ``park``, ``kf``, ``masses``, ``time``), over all M rows; ``reset_rows``
    restarts chosen rows (the teams a vector env resets). Contact pairs are global row indices.
    """

    def __init__(
        self,
        n_drones: int,
        model: DroneModel | str,
        physics_hz: int = 240,
        *,
        n_teams: int = 1,
        ground_effect: bool = False,
        drag: bool = False,
        downwash: bool = False,
        motor_lag: bool = False,
        aero_hz: int = 100,
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        for name, v in (("n_drones", n_drones), ("n_teams", n_teams), ("physics_hz", physics_hz)):
            if int(v) != v or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        self.team_size = int(n_drones)
        self.n_teams = int(n_teams)
        self.n_drones = self.team_size * self.n_teams  # rows, as PhysicsWorld.n_drones
        self.model = get_drone_model(model)
        self.physics_hz = int(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.ground_effect, self.drag = bool(ground_effect), bool(drag)
        self.downwash, self.motor_lag = bool(downwash), bool(motor_lag)
        self.aero_hz = int(aero_hz)
        self.aero_every = max(1, round(self.physics_hz / self.aero_hz))
        m, mod = self.n_drones, self.model
        self._lag = math.exp(-self.dt / mod.motor_time_constant)
        self._km_spin = mod.km * np.asarray(mod.spin_directions)
        rp = mod.rotor_positions
        # body torque (x, y) of the rotor thrusts: tau_x = sum y_i t_i, tau_y = -sum x_i t_i
        self._arm = np.stack([rp[:, 1], -rp[:, 0]], axis=1)  # (4, 2)
        self._half_h = 0.5 * mod.collision_height
        self._r = mod.collision_radius
        # no part of a drone reaches the plane while its centre is above this height
        self._ground_check = math.hypot(self._half_h, self._r) + CONTACT_MARGIN
        # [thrust (4), rpm^2 (4)] @ map = [f_body (3), tau_body (3)]
        wmap = np.zeros((8, 6))
        wmap[0:4, 2] = 1.0
        wmap[0:4, 3:5] = self._arm
        wmap[4:8, 5] = self._km_spin
        self._wrench_map = wmap
        self._g = np.array([0.0, 0.0, -mod.g])
        self._pos = np.zeros((m, 3))
        self._quat = np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))
        self._vel = np.zeros((m, 3))
        self._wb = np.zeros((m, 3))  # body rates
        self._rpm = np.zeros((m, 4))
        self._mass_scale = np.ones(m)
        self._kf = np.full(m, mod.kf)
        self._update_inertia()
        self._rot = np.tile(np.eye(3), (m, 1, 1))
        self._aero: tuple[int, np.ndarray, np.ndarray | None] | None = None
        self._view: FlightView | None = None
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        ang = np.arange(RIM_POINTS) * (2.0 * np.pi / RIM_POINTS)
        rim = np.stack([self._r * np.cos(ang), self._r * np.sin(ang), np.zeros_like(ang)], 1)
        pts = [rim + (0.0, 0.0, z) for z in (-self._half_h, self._half_h)]
        pts.append(np.array([[0.0, 0.0, -self._half_h], [0.0, 0.0, self._half_h]]))
        self._surface = np.concatenate(pts)  # (P, 3) body frame
        self.step_count = 0
        for i in range(m):  # parked in a row on the ground, as bodies.py builds them
            self._pos[i] = (4.0 * self._r * i, 0.0, self._half_h)

    # ------------------------------------------------------------------ properties
    @property
    def kf(self) -> np.ndarray:
        """Per-drone thrust coefficient (M,) after domain randomisation."""
        return self._kf.copy()

    @property
    def masses(self) -> np.ndarray:
        """Per-drone mass (M,) after domain randomisation."""
        return self.model.mass * self._mass_scale

    @property
    def time(self) -> float:
        """Simulated time since the last full reset (s)."""
        return self.step_count * self.dt

    @property
    def closed(self) -> bool:
        return False

    def _update_inertia(self) -> None:
        mod = self.model
        self._inv_mass_col = 1.0 / (mod.mass * self._mass_scale)[:, None]
        self._inertia = mod.inertia[None, :] * self._mass_scale[:, None]  # (M, 3)
        self._dt_inv_inertia = self.dt / self._inertia

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        positions: np.ndarray,
        *,
        mass_scale: np.ndarray | None = None,
        kf_scale: np.ndarray | None = None,
        rpm0: np.ndarray | None = None,
    ) -> None:
        """Every row to ``positions`` (M, 3), level, at rest (see PhysicsWorld.reset)."""
        self.reset_rows(
            np.ones(self.n_drones, dtype=bool),
            positions,
            mass_scale=mass_scale,
            kf_scale=kf_scale,
            rpm0=rpm0,
        )
        self.step_count = 0

    def reset_rows(
        self,
        rows: np.ndarray,
        positions: np.ndarray,
        *,
        mass_scale: np.ndarray | None = None,
        kf_scale: np.ndarray | None = None,
        rpm0: np.ndarray | None = None,
    ) -> None:
        """Rows ``rows`` ((M,) bool) to ``positions`` (k, 3), level, at rest; the rest untouched.

        ``mass_scale``, ``kf_scale`` (k,) and ``rpm0`` (k, 4) as in :meth:`reset`.
        """
        rows = np.asarray(rows, dtype=bool).reshape(self.n_drones)
        k = int(rows.sum())
        pos = _finite(positions, (k, 3), "positions")
        ms = np.ones(k) if mass_scale is None else _finite(mass_scale, (k,), "mass_scale")
        ks = np.ones(k) if kf_scale is None else _finite(kf_scale, (k,), "kf_scale")
        if np.any(ms <= 0) or np.any(ks <= 0):
            raise ValueError("mass_scale and kf_scale must be positive")
        if rpm0 is None:
            rpm = np.full((k, 4), self.model.hover_rpm)
        else:
            rpm = np.clip(_finite(rpm0, (k, 4), "rpm0"), 0.0, self.model.max_rpm)
        self._copy_state()
        self._pos[rows] = pos
        self._quat[rows] = (0.0, 0.0, 0.0, 1.0)
        self._vel[rows] = 0.0
        self._wb[rows] = 0.0
        self._rpm[rows] = rpm
        self._mass_scale[rows] = ms
        self._kf[rows] = self.model.kf * ks
        self._update_inertia()
        self._aero = None
        self._view = None
        self._rot = _quat_rot(self._quat)

    def _copy_state(self) -> None:
        """Fresh state arrays before an in-place edit: views handed out stay as they were."""
        self._pos, self._vel, self._wb = self._pos.copy(), self._vel.copy(), self._wb.copy()
        self._quat, self._rpm = self._quat.copy(), self._rpm.copy()

    # ------------------------------------------------------------------ state
    def flight_state(self) -> FlightView:
        """Position, velocity, rpy, body rates and rotation of every row (read-only; the
        world replaces its arrays instead of writing them, so these stay valid)."""
        fv = self._view
        if fv is None:
            fv = self._view = FlightView(
                position=_frozen(self._pos),
                velocity=_frozen(self._vel),
                rpy=_rpy(self._rot),
                angular_velocity_body=_frozen(self._wb),
                rotation=_frozen(self._rot),
            )
        return fv

    def state(self) -> WorldState:
        """The full :class:`WorldState` (read-only arrays, as PhysicsWorld.state)."""
        fv = self.flight_state()
        return WorldState(
            position=fv.position,
            quaternion=_frozen(self._quat),
            rotation=fv.rotation,
            rpy=fv.rpy,
            velocity=fv.velocity,
            angular_velocity_body=fv.angular_velocity_body,
            rpm=_frozen(self._rpm),
        )

    # ------------------------------------------------------------------ stepping
    def step(
        self,
        rpm_cmd: np.ndarray,
        n_substeps: int,
        *,
        external_force: np.ndarray | None = None,
        active: np.ndarray | None = None,
    ) -> None:
        """Advance ``n_substeps`` physics steps holding ``rpm_cmd`` (M, 4) (see PhysicsWorld.step:
        the same motor lag, clipping, centre-of-mass forces and inactive rows)."""
        m, model = self.n_drones, self.model
        n_sub = int(n_substeps)
        if n_sub < 1 or n_sub != n_substeps:
            raise ValueError(f"n_substeps must be a positive integer, got {n_substeps!r}")
        cmd = np.minimum(np.maximum(_checked(rpm_cmd, (m, 4), "rpm_cmd"), 0.0), model.max_rpm)
        act = None
        if active is not None:
            act = np.broadcast_to(np.asarray(active, dtype=bool), (m,))
            if act.all():
                act = None
        if act is not None:
            cmd[~act] = 0.0
        need_state = self.ground_effect or self.drag or self.downwash or external_force is not None
        gain, com_body = None, None
        if need_state:
            fv = self.flight_state()
            rpm_first = cmd + (self._rpm - cmd) * self._lag if self.motor_lag else cmd
            if act is not None:
                rpm_first = np.where(act[:, None], rpm_first, 0.0)
            f_world, gain = self._aero_terms(fv, rpm_first, act)
            if external_force is not None:
                f_world = f_world + _checked(external_force, (m, 3), "external_force")
            if act is not None:
                f_world = np.where(act[:, None], f_world, 0.0)
            # world.py: the body-frame share from the attitude at the step start, applied in
            # LINK_FRAME (so turning with the body) over the substeps
            com_body = np.einsum("mi,mij->mj", f_world, fv.rotation)
        lag = self._lag
        for _ in range(n_sub):
            if self.motor_lag:
                rpm = self._rpm - cmd
                rpm *= lag
                rpm += cmd
                self._rpm = rpm
            else:
                self._rpm = cmd.copy()
            self._integrate(self._rpm, gain, com_body)
            self.step_count += 1
        self._view = None

    def _integrate(
        self, rpm: np.ndarray, gain: np.ndarray | None, com_body: np.ndarray | None
    ) -> None:
        """One explicit physics step of every row (see the module docstring)."""
        w2 = rpm * rpm
        thrust = w2 * self._kf[:, None]  # (M, 4)
        if gain is not None:
            thrust *= 1.0 + gain
        # body force (com share + thrust along z) and torque, as (M, 6) [f_body, tau]
        wrench = np.matmul(np.concatenate((thrust, w2), axis=1), self._wrench_map)
        if com_body is not None:
            wrench[:, 0:3] += com_body
        acc = np.einsum("mij,mj->mi", self._rot, wrench[:, 0:3])
        acc *= self._inv_mass_col
        acc += self._g
        wb = self._wb
        iw = self._inertia * wb
        # tau - w x I w, with the cross product as two products of rolled columns
        dw = wrench[:, 3:6] - (wb[:, _R1] * iw[:, _R2] - wb[:, _R2] * iw[:, _R1])
        dw *= self._dt_inv_inertia
        dt = self.dt
        vel = self._vel + acc * dt
        self._vel = vel
        self._wb = wb = wb + dw
        self._pos = self._pos + vel * dt
        self._quat = q = _rotate_quat(self._quat, wb * dt)
        self._rot = _quat_rot(q)
        if self._pos[:, 2].min() < self._ground_check:
            self._ground()

    def _ground(self) -> None:
        """Rest drones whose cylinder reaches below the plane on it (inelastic contact)."""
        lowest = self._lowest(self._rot[:, 2, 2])
        under = lowest < 0.0
        if under.any():
            self._copy_state()
            self._pos[under, 2] -= lowest[under]
            self._vel[under] = 0.0
            self._wb[under] = 0.0

    def _lowest(self, cz: np.ndarray) -> np.ndarray:
        """Height of each cylinder's lowest point (M,) from the body z tilt cosine."""
        sz = np.sqrt(np.maximum(1.0 - cz * cz, 0.0))
        return self._pos[:, 2] - self._half_h * np.abs(cz) - self._r * sz

    def _aero_terms(
        self, fv: FlightView, rpm: np.ndarray, act: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Drag + downwash (M, 3, world) and the ground-effect gain (M, 4): world.py's, held
        for ``aero_every`` physics steps, downwash within each team."""
        cached = self._aero
        if cached is not None and self.step_count - cached[0] < self.aero_every:
            return cached[1], cached[2]
        model, m = self.model, self.n_drones
        rot = fv.rotation
        f_world = np.zeros((m, 3))
        if self.drag:
            f_world += aero.drag_force(rpm, fv.velocity, rot, model)
        if self.downwash:
            b, n = self.n_teams, self.team_size
            f_world += team_downwash(
                fv.position.reshape(b, n, 3), model, None if act is None else act
            ).reshape(m, 3)
        gain = None
        if self.ground_effect:
            rxy = model.rotor_positions
            heights = (
                fv.position[:, 2:3] + rot[:, 2, 0:1] * rxy[:, 0] + (rot[:, 2, 1:2] * rxy[:, 1])
            )
            gain = aero.ground_effect_thrust(np.ones((m, 4)), heights, model)
            gain = gain * (rot[:, 2, 2] > 0.0)[:, None]
        self._aero = (self.step_count, f_world, gain)
        return f_world, gain

    # ------------------------------------------------------------------ contacts
    def contacts(self) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Ground contacts (M,) bool and the sorted global pairs ``(i, j)``, ``i < j``, of
        drones of the same team in contact (see the module docstring)."""
        ground = self._lowest(self._rot[:, 2, 2]) <= CONTACT_MARGIN
        b, n = self.n_teams, self.team_size
        if n < 2:
            return ground, []
        pos = self._pos.reshape(b, n, 3)
        d = pos[:, None, :, :] - pos[:, :, None, :]  # (B, N, N, 3)
        dxy2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
        reach = 2.0 * self._r + CONTACT_MARGIN
        touch = (dxy2 < reach * reach) & (np.abs(d[..., 2]) < 2.0 * self._half_h + CONTACT_MARGIN)
        touch &= np.triu(np.ones((n, n), dtype=bool), 1)[None]
        if not touch.any():
            return ground, []
        tb, ti, tj = np.nonzero(touch)
        base = tb * n
        return ground, sorted(zip((base + ti).tolist(), (base + tj).tolist(), strict=True))

    def contact_report(self) -> tuple[np.ndarray, list[tuple[int, int]], np.ndarray]:
        """:meth:`contacts` and, per drone, the index of an obstacle it touches (M,) int
        (-1: none), as PhysicsWorld.contact_report."""
        ground, pairs = self.contacts()
        return ground, pairs, self.obstacle_hits()

    def obstacle_hits(self) -> np.ndarray:
        """(M,) index of the first obstacle each drone's cylinder touches, -1 for none."""
        m = self.n_drones
        hits = np.full(m, -1, dtype=int)
        reach = math.hypot(self._r, self._half_h) + CONTACT_MARGIN
        for k, obs in enumerate(self.obstacles):
            near = np.flatnonzero((obs.signed_distance(self._pos) <= reach) & (hits < 0))
            if near.size == 0:
                continue
            # the surface points in the world: p + R s, (k, P, 3)
            pts = self._pos[near, None, :] + np.einsum(
                "kij,pj->kpi", self._rot[near], self._surface
            )
            touch = obs.signed_distance(pts).min(axis=1) <= CONTACT_MARGIN
            hits[near[touch]] = k
        return hits

    def ground_contacts(self) -> np.ndarray:
        """(M,) bool: drone touching the ground plane."""
        return self.contacts()[0]

    def drone_contacts(self) -> list[tuple[int, int]]:
        """Sorted pairs of drones (same team) in contact."""
        return self.contacts()[1]

    def park(self, indices: np.ndarray | list[int], positions: np.ndarray) -> None:
        """Rows ``indices`` to ``positions`` (k, 3), level and at rest, motors stopped."""
        idx = np.atleast_1d(np.asarray(indices, dtype=int))
        if idx.size == 0:
            return
        if np.any((idx < 0) | (idx >= self.n_drones)):
            raise ValueError(f"indices must be in [0, {self.n_drones}), got {idx.tolist()}")
        self._copy_state()
        self._pos[idx] = _finite(positions, (idx.size, 3), "positions")
        self._quat[idx] = (0.0, 0.0, 0.0, 1.0)
        self._vel[idx] = 0.0
        self._wb[idx] = 0.0
        self._rpm[idx] = 0.0
        self._aero = None
        self._view = None
        self._rot = _quat_rot(self._quat)

    def render(self, *args: object, **kwargs: object) -> np.ndarray:
        """Not available: the batched backend has no renderer (use physics='pybullet')."""
        raise RuntimeError("the batched physics backend cannot render; use physics='pybullet'")

    def show_in_gui(self, *args: object, **kwargs: object) -> None:
        """Not available (see :meth:`render`)."""
        self.render()

    def close(self) -> None:
        """Nothing to free (idempotent, for the env's close)."""

    def __repr__(self) -> str:
        return (
            f"BatchedWorld(n_teams={self.n_teams}, team_size={self.team_size}, "
            f"model={self.model.name!r}, physics_hz={self.physics_hz})"
        )


#: column rolls for a row-wise cross product: (a x b) = a[R1] b[R2] - a[R2] b[R1]
_R1, _R2 = [1, 2, 0], [2, 0, 1]


def _hamilton_map() -> np.ndarray:
    """(16, 4): vec(q d^T) @ H = q ⊗ d for xyzw quaternions (the product is bilinear)."""
    h = np.zeros((4, 4, 4))
    x, y, z, w = range(4)
    for a, b, k, c in (
        (w, x, x, 1), (x, w, x, 1), (y, z, x, 1), (z, y, x, -1),
        (w, y, y, 1), (x, z, y, -1), (y, w, y, 1), (z, x, y, 1),
        (w, z, z, 1), (x, y, z, 1), (y, x, z, -1), (z, w, z, 1),
        (w, w, w, 1), (x, x, w, -1), (y, y, w, -1), (z, z, w, -1),
    ):  # fmt: skip
        h[a, b, k] = c
    return h.reshape(16, 4)


_HAMILTON = _hamilton_map()
#: the 16 (i, j) index pairs of vec(q d^T), as two gathers (faster than a broadcast outer)
_OUTER_I, _OUTER_J = np.repeat(np.arange(4), 4), np.tile(np.arange(4), 4)
#: R is quadratic in q: its 10 distinct products q_i q_j (i <= j) @ (10, 9) give vec(R)
_TRI_I, _TRI_J = np.triu_indices(4)
_TRI_ROT = np.array(
    [
        QUAT_TO_ROT[4 * i + j] + (QUAT_TO_ROT[4 * j + i] if i != j else 0.0)
        for i, j in zip(_TRI_I.tolist(), _TRI_J.tolist(), strict=True)
    ]
)


def _quat_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (M, 3, 3) of unit quaternions (M, 4) xyzw (state.quat_to_rotation
    from the 10 distinct products)."""
    return np.matmul(q[:, _TRI_I] * q[:, _TRI_J], _TRI_ROT).reshape(len(q), 3, 3)


def _rotate_quat(q: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """``q ⊗ exp(phi / 2)`` (xyzw), ``phi`` (M, 3) a body-frame rotation vector, renormalised
    (Bullet's exponential-map update of the base orientation)."""
    m = len(q)
    a2 = np.einsum("ij,ij->i", phi, phi)
    d = np.empty((m, 4))
    if a2.max() < 1e-2:  # |phi| < 0.1 rad: Taylor series, exact to rounding (next term < 1e-16)
        k = a2 * (1.0 / 3840.0 - a2 * (1.0 / 645120.0))
        k -= 1.0 / 48.0
        k *= a2
        k += 0.5
        c = a2 * (1.0 / 384.0 - a2 * (1.0 / 46080.0))
        c -= 0.125
        c *= a2
        c += 1.0
        d[:, 3] = c
    else:  # sin(angle / 2) / angle = sinc(angle / 2 pi) / 2, finite at 0
        angle = np.sqrt(a2)
        k = 0.5 * np.sinc(angle * (0.5 / np.pi))
        np.cos(0.5 * angle, out=d[:, 3])
    np.multiply(phi, k[:, None], out=d[:, 0:3])
    out = np.matmul(q[:, _OUTER_I] * d[:, _OUTER_J], _HAMILTON)
    out /= np.sqrt(np.einsum("ij,ij->i", out, out))[:, None]
    return out


def _rpy(rot: np.ndarray) -> np.ndarray:
    """:func:`~cdeform_env.flight.physics.state.rotation_to_rpy` in three numpy calls (roll and
    yaw from one arctan2 over column pairs, as world.py reads them)."""
    m = len(rot)
    flat = rot.reshape(m, 9)
    rpy = np.empty((m, 3))
    np.arctan2(flat[:, 7::-4], flat[:, 8::-8], out=rpy[:, ::2])  # (R21, R10) over (R22, R00)
    np.arcsin(np.clip(-flat[:, 6], -1.0, 1.0), out=rpy[:, 1])
    return rpy


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (the world never writes arrays it has handed out)."""
    v = a.view()
    v.flags.writeable = False
    return v


def _checked(x: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A float array of exactly ``shape`` (no copy when it already is one), finite; else
    :func:`_finite`'s broadcast and errors."""
    a = np.asarray(x, dtype=float)
    if a.shape != shape or not math.isfinite(a.sum()):
        return _finite(a, shape, name)
    return a


def _finite(x: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A float array of ``shape`` (broadcast), finite, as a new array; ValueError otherwise."""
    a = np.asarray(x, dtype=float)
    try:
        a = np.array(np.broadcast_to(a, shape))
    except ValueError:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}") from None
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains non-finite values")
    return a
