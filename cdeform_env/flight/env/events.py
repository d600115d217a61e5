"""Which live drones end their episode this step, and why.

Kinds, in order of precedence: ``"collision"`` (PyBullet contact between two live drones: both
end, each naming the other), ``"obstacle"`` (contact with one of the scenario's obstacles:
reported like a crash, naming the obstacle; see flight/physics/obstacles.py), ``"crash"``
(contact with the ground, or a non-finite state), ``"tilt"`` (body z axis more than
``max_tilt`` from vertical), ``"out_of_arena"`` (centre outside the scenario's arena box, if it
has one).
"""

from __future__ import annotations

import numpy as np

__all__ = ["EVENT_KINDS", "arena_box", "detect_events"]

EVENT_KINDS = ("collision", "crash", "tilt", "out_of_arena", "obstacle")


def detect_events(
    position: np.ndarray,
    rotation: np.ndarray,
    alive: np.ndarray,
    ground: np.ndarray,
    contacts: list[tuple[int, int]],
    box: tuple[np.ndarray, np.ndarray],
    cos_max_tilt: float,
    obstacle_hits: np.ndarray | None = None,
) -> dict[int, tuple[str, int]]:
    """``{drone: (kind, other drone or -1)}`` for the live drones that end now (usually empty).

    ``position`` (N, 3), ``rotation`` (N, 3, 3) body to world, ``alive`` (N,) bool, ``ground``
    (N,) bool ground contacts, ``contacts`` drone pairs in contact, ``box`` = (centre,
    half-size) of the arena (half-size inf without one; see :func:`arena_box`), ``cos_max_tilt``
    the cosine of the tilt limit (body z . world z below it: tilted), ``obstacle_hits`` (N,) the
    index of an obstacle each drone touches (-1: none; the event's other is that index). A
    non-finite position is a crash.
    """
    d = np.subtract(position, box[0])
    np.abs(d, out=d)
    inside = np.logical_and.reduce(d <= box[1], axis=1)  # False for NaN too
    tilted = rotation[:, 2, 2] < cos_max_tilt
    bad = np.logical_or(ground, tilted, out=tilted)
    bad |= ~inside
    bad &= alive
    hit = obstacle_hits is not None and bool((obstacle_hits >= 0).any())
    if not contacts and not hit and not np.logical_or.reduce(bad, axis=None):
        return {}
    out: dict[int, tuple[str, int]] = {}
    for i, j in contacts:
        if alive[i] and alive[j]:
            out.setdefault(i, ("collision", j))
            out.setdefault(j, ("collision", i))
    if hit:
        assert obstacle_hits is not None
        for i in np.flatnonzero((obstacle_hits >= 0) & alive).tolist():
            out.setdefault(i, ("obstacle", int(obstacle_hits[i])))
    for i in np.flatnonzero(bad).tolist():
        if i in out:
            continue
        if ground[i] or not np.isfinite(position[i]).all():
            kind = "crash"
        elif rotation[i, 2, 2] < cos_max_tilt:
            kind = "tilt"
        else:
            kind = "out_of_arena"
        out[i] = (kind, -1)
    return out


def arena_box(arena: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half-size) of an arena (low, high); infinite half-size when there is none."""
    if arena is None:
        return np.zeros(3), np.full(3, np.inf)
    low, high = (np.asarray(a, dtype=float) for a in arena)
    return 0.5 * (low + high), 0.5 * (high - low)
