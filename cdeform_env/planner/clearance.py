"""The obstacle-clearance certificate of a deformation plan (provably conservative).

A drone is a ball of radius r tracking its reference within delta, so it cannot touch an
obstacle while the reference stays at least delta + r from it. The certificate bounds
min over t, drones i, obstacles m of dist(r_i(t), O_m) from below:

1. A rigorous speed bound per segment. On a segment r(beta) = c + R(beta) E(beta) (r0 - c) +
   d(beta) with dr/dt = beta'(tau)/T [(R'E + R E')(r0 - c) + d_f - d_0]. Every 3-2-1 factor
   contributes |d angle / d beta| to the spectral norm of the derivative, so ||R'|| <=
   sum |Delta rotation|, ||E|| <= s_max (the larger end strains; strains are E's eigenvalues),
   ||E'|| <= 2 s_max sum |Delta shear angles| + max |Delta strains|; with |beta'| <= 15/8:
   |dr/dt| <= v_bar = 15 / (8 T) [(sum|Delta rot| s_max + 2 s_max sum|Delta angles| +
   max|Delta strains|) |r0 - c| + |Delta d|]. Holds between segments have zero speed.
2. Dense sampling: every segment is sampled with a step h such that v_bar h / 2 <= the
   resolution (0.5 mm by default), knots and holds included. Any time lies within h/2 of a
   sample, the distance to a solid is 1-Lipschitz in the point, so between samples it can be
   lower than at the nearest sample by at most v_bar h / 2 = the resolution.
3. Verdict: safe only if (sampled minimum - resolution) >= delta + r. The reported minimum is
   the sampled one refined by a local bounded search (an attained value, so the true minimum
   lies in [lower_bound, min_distance]).

Distances are exact signed distances (planner.obstacles): negative means the reference itself
is inside the solid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from cdeform_env.planner.keyframes import segments_of
from cdeform_env.planner.obstacles import Obstacle, obstacle_names, signed_distance
from cdeform_env.planner.plan import DeformationPlan

__all__ = ["DEFAULT_RESOLUTION", "ClearanceReport", "clearance_report", "segment_speed_bound"]

#: Largest amount (m) the true minimum may lie below the sampled one (sets the sampling step).
DEFAULT_RESOLUTION = 5e-4
#: Most samples per segment; beyond it the resolution grows (and the report says so).
MAX_SAMPLES = 400_000
_CHUNK = 4096
#: What `cdeform plan` states about the method.
METHOD = (
    "every segment sampled with step h = 2 x resolution / v_bar, v_bar a rigorous bound on "
    "the reference speed (|beta'| <= 15/8 over T times the norms of dQ/dbeta and dd/dbeta); "
    "distance to a solid is 1-Lipschitz, so the true minimum is >= sampled minimum - "
    "resolution = lower_bound; safe only if lower_bound >= delta + r"
)


@dataclass(frozen=True)
class ClearanceReport:
    """Smallest reference-to-obstacle distance over the plan, and its certified lower bound."""

    min_distance: float  # attained (sampled then refined): an upper bound on the true minimum
    lower_bound: float  # certified: the true minimum is at least this
    drone: int | None  # 0-based
    obstacle: int | None  # 0-based
    obstacle_name: str | None
    t: float | None
    point: tuple[float, float, float] | None  # the reference at that time
    required: float  # delta + r
    resolution: float
    speed_bound: float
    n_samples: int
    delta: float
    radius: float

    @property
    def safe(self) -> bool:
        """True when the certified lower bound is at least delta + r (no obstacle: True)."""
        return self.drone is None or bool(self.lower_bound >= self.required - 1e-12)

    @property
    def margin(self) -> float:
        """lower_bound - (delta + r) (m): negative when unsafe."""
        return float(self.lower_bound - self.required)


def segment_speed_bound(seg: DeformationPlan) -> np.ndarray:
    """(N,) rigorous upper bound on each drone's reference speed over one segment (m/s)."""
    d_rot = float(np.abs(seg.rotation - seg.start_rotation).sum())
    d_ang = float(np.abs(seg.final_angles - seg.start_angles).sum())
    d_eps = float(np.abs(seg.final_strains - seg.start_strains).max())
    s_max = float(max(seg.final_strains.max(), seg.start_strains.max()))
    dq = d_rot * s_max + 2.0 * s_max * d_ang + d_eps  # >= ||dQ/dbeta||_2 on the segment
    rel = np.linalg.norm(seg.initial_positions - seg.center, axis=1)
    dd = float(np.linalg.norm(seg.translation - seg.start_translation))
    return 15.0 / (8.0 * seg.duration) * (dq * rel + dd)


def clearance_report(
    plan: DeformationPlan,
    obstacles: list[Obstacle],
    delta: float,
    radius: float,
    *,
    resolution: float = DEFAULT_RESOLUTION,
) -> ClearanceReport:
    """The certificate of module docstring for a DeformationPlan or KeyframedPlan."""
    names = obstacle_names(obstacles)
    required = float(delta + radius)
    if not obstacles:
        return ClearanceReport(
            math.inf, math.inf, None, None, None, None, None, required, 0.0, 0.0, 0, delta, radius
        )
    best = (math.inf, 0, 0, 0.0, 0, 0.0)  # distance, drone, obstacle, t, segment, step
    worst_res, v_top, total = 0.0, 0.0, 0
    segs = segments_of(plan)
    for s, seg in enumerate(segs):
        v_bar = float(segment_speed_bound(seg).max())
        v_top = max(v_top, v_bar)
        n = 2 if v_bar == 0 else int(math.ceil(seg.duration * v_bar / (2.0 * resolution))) + 1
        n = min(max(n, 2), MAX_SAMPLES)
        times = np.linspace(seg.t0, seg.end_time, n)
        h = seg.duration / (n - 1)
        worst_res = max(worst_res, 0.5 * v_bar * h)
        total += n
        for a in range(0, n, _CHUNK):
            t = times[a : a + _CHUNK]
            dist = signed_distance(obstacles, seg.sample(t).positions)  # (K, N, M)
            k, i, m = np.unravel_index(int(np.argmin(dist)), dist.shape)
            if dist[k, i, m] < best[0]:
                best = (float(dist[k, i, m]), int(i), int(m), float(t[k]), s, h)
    sampled, i, m, t_min, s, h = best
    seg = segs[s]
    refined = sampled
    lo, hi = max(seg.t0, t_min - h), min(seg.end_time, t_min + h)
    if hi > lo:  # the attained minimum near the best sample (reported, not the verdict)

        def gap(x: float) -> float:
            p = seg.sample(np.array([x])).positions[0, i]
            return float(obstacles[m].signed_distance(p))

        res = minimize_scalar(gap, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9})
        if res.fun < sampled:
            refined, t_min = float(res.fun), float(res.x)
    point = plan.positions(t_min)[i]
    return ClearanceReport(
        min_distance=refined,
        lower_bound=min(sampled - worst_res, refined),
        drone=i,
        obstacle=m,
        obstacle_name=names[m],
        t=t_min,
        point=tuple(float(x) for x in point),  # type: ignore[arg-type]
        required=required,
        resolution=worst_res,
        speed_bound=v_top,
        n_samples=total,
        delta=float(delta),
        radius=float(radius),
    )
