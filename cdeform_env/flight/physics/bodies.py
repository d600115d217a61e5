"""Building the PyBullet bodies of a drone world, shared by :class:`PhysicsWorld` and the raw
speed floor of bench/raw_floor.py, so both build identical worlds and issue identical calls."""

from __future__ import annotations

from cdeform_env.flight.drone_models import DroneModel
from cdeform_env.flight.physics.quiet import pybullet as p

__all__ = ["SOLVER_ITERATIONS", "build_calls", "configure_client", "connect", "create_drone_bodies"]

#: Constraint-solver iterations (PyBullet's default is 50). Only contacts use the solver; 10 is
#: ample for 30 g bodies resting on the ground or bumping into each other.
SOLVER_ITERATIONS = 10


def connect(gui: bool) -> int:
    """A new PyBullet client (GUI or DIRECT); RuntimeError when none can be had."""
    cid = p.connect(p.GUI if gui else p.DIRECT)
    if cid < 0:
        raise RuntimeError("could not connect to PyBullet (only one GUI client is allowed)")
    return cid


def configure_client(cid: int, model: DroneModel, physics_hz: int) -> int:
    """Gravity, time step, solver settings and a static ground plane; returns the plane id."""
    p.resetSimulation(physicsClientId=cid)
    p.setGravity(0.0, 0.0, -model.g, physicsClientId=cid)
    p.setTimeStep(1.0 / physics_hz, physicsClientId=cid)
    p.setPhysicsEngineParameter(
        numSolverIterations=SOLVER_ITERATIONS,
        numSubSteps=0,
        deterministicOverlappingPairs=1,
        physicsClientId=cid,
    )
    plane_col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    return p.createMultiBody(0.0, plane_col, -1, [0.0, 0.0, 0.0], physicsClientId=cid)


def create_drone_bodies(
    cid: int, model: DroneModel, n_drones: int, *, visual: bool = False
) -> list[int]:
    """N cylinder bodies (shared collision shape), default damping off, inertia from the model.

    Initially parked in a row on the ground, 4 collision radii apart.
    """
    col = p.createCollisionShape(
        p.GEOM_CYLINDER,
        radius=model.collision_radius,
        height=model.collision_height,
        physicsClientId=cid,
    )
    vis = -1
    if visual:
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=model.collision_radius,
            length=model.collision_height,
            rgbaColor=[0.15, 0.35, 0.85, 1.0],
            physicsClientId=cid,
        )
    inertia = model.inertia.tolist()
    ids = []
    for i in range(n_drones):
        pos = [4.0 * model.collision_radius * i, 0.0, 0.5 * model.collision_height]
        b = p.createMultiBody(model.mass, col, vis, pos, [0.0, 0.0, 0.0, 1.0], physicsClientId=cid)
        p.changeDynamics(
            b,
            -1,
            mass=model.mass,
            localInertiaDiagonal=inertia,
            linearDamping=0.0,
            angularDamping=0.0,
            physicsClientId=cid,
        )
        ids.append(b)
    return ids


def build_calls(
    bodies: list[int], thrusts: list, yaws: list, com: list | None = None
) -> list[tuple]:
    """Per drone ``(body, f0, f1, f2, f3, torque)``: the arguments of the 5 apply calls.

    ``thrusts`` (n, 4) and ``yaws`` (n,) are python floats (from ``.tolist()``); ``com`` (n, 3)
    optional per-rotor share of a centre-of-mass force, body frame. Force and torque vectors
    are body-frame (LINK_FRAME) tuples.
    """
    if com is None:
        return [
            (b, (0.0, 0.0, t0), (0.0, 0.0, t1), (0.0, 0.0, t2), (0.0, 0.0, t3), (0.0, 0.0, y))
            for b, (t0, t1, t2, t3), y in zip(bodies, thrusts, yaws, strict=True)
        ]
    return [
        (
            b,
            (cx, cy, t0 + cz),
            (cx, cy, t1 + cz),
            (cx, cy, t2 + cz),
            (cx, cy, t3 + cz),
            (0.0, 0.0, y),
        )
        for b, (t0, t1, t2, t3), y, (cx, cy, cz) in zip(bodies, thrusts, yaws, com, strict=True)
    ]
