"""Disturbances of a scenario, resolved into a time-ordered schedule.

Timed disturbances come from the scenario file; a random campaign is drawn up front from
the scenario's seed (so a seed always gives the same campaign), and each draw is turned
into a concrete teleport only when it happens, from where the car is then: a lateral
offset is clipped to the track's free width so the car is never placed inside a wall.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import Pose2D
from sbamp_twin.runtime.faults import FAULT_TYPES, POSE_KINDS, Fault, FaultCampaign, draw_fault
from sbamp_twin.scenario import Campaign, Disturbance, Teleport


@dataclass(frozen=True)
class Scheduled:
    """A disturbance due at ``at`` (s); ``trigger`` may defer it to the next planning cycle."""

    at: float
    trigger: str
    spec: Disturbance | CampaignDraw | Fault


@dataclass(frozen=True)
class CampaignDraw:
    """One random disturbance of a campaign: a lateral offset or a heading offset."""

    kind: str  # "translation" | "rotation"
    magnitude: float
    sign: float


def schedule(disturbances: tuple[Disturbance, ...], campaign: Campaign | None,
             rng: np.random.Generator) -> list[Scheduled]:
    items = [Scheduled(d.at, d.trigger, d) for d in disturbances
             if not isinstance(d, FaultCampaign)]
    if campaign is not None:
        t = campaign.start_s
        for i in range(campaign.count):
            kind = campaign.kinds[i % len(campaign.kinds)]
            lo, hi = campaign.translation_m if kind == "translation" else campaign.rotation_rad
            draw = CampaignDraw(kind, float(rng.uniform(lo, hi)), float(rng.choice([-1.0, 1.0])))
            items.append(Scheduled(t, "time", draw))
            t += float(rng.uniform(campaign.min_spacing_s, campaign.max_spacing_s))
    for d in disturbances:  # after the campaign's draws, which stay as they were
        if isinstance(d, FaultCampaign):
            items.extend(expand_fault_campaign(d, rng))
    return sorted(items, key=lambda s: s.at)


def expand_fault_campaign(campaign: FaultCampaign, rng: np.random.Generator) -> list[Scheduled]:
    """The campaign's pose disturbances and faults, cycling through its kinds."""
    items = []
    t = campaign.at
    offset = int(rng.integers(len(campaign.kinds)))  # each seed starts somewhere else
    for i in range(campaign.count):
        kind = campaign.kinds[(offset + i) % len(campaign.kinds)]
        spec: CampaignDraw | Fault
        if kind in POSE_KINDS:
            lo, hi = campaign.translation_m if kind == "translation" else campaign.rotation_rad
            spec = CampaignDraw(kind, float(rng.uniform(lo, hi)), float(rng.choice([-1.0, 1.0])))
        else:
            spec = draw_fault(kind, t, rng)
        items.append(Scheduled(t, campaign.trigger, spec))
        t += float(rng.uniform(campaign.min_spacing_s, campaign.max_spacing_s))
    return items


ClearanceFn = Callable[[Pose2D], float]
BlockedFn = Callable[[Pose2D, Pose2D], bool]  # does the way from one pose to another cross a wall
NO_MOVE = (0.0, 0.0, 0.0)  # returned (this very object) when a draw finds no free place


def resolve_teleport(spec: Teleport | CampaignDraw, pose: Pose2D, centerline: Centerline,
                     half_width: float, margin: float = 0.15,
                     clearance: ClearanceFn | None = None,
                     min_clearance: float = 0.25,
                     blocked: BlockedFn | None = None) -> tuple[float, float, float]:
    """The (dx, dy, dtheta) in the map frame for a teleport spec at the car's pose.

    A random campaign draw must disturb, not crash the car by decree: with a
    ``clearance`` function (footprint clearance at a pose) it tries the drawn offset, the
    mirrored one, then both at half size, and takes the first that leaves the footprint
    ``min_clearance`` from every wall and obstacle (else the roomiest). It never puts
    the car on the map where it cannot be: a shift that ``blocked`` says passes through a
    wall (the line widths of an imported map can be wrong) is not taken, and when no
    candidate leaves the footprint clear at all the draw moves the car by nothing.
    Scripted teleports are applied as written.
    """
    if not isinstance(spec, CampaignDraw):
        return _scripted(spec, pose, centerline)
    best: tuple[float, tuple[float, float, float]] | None = None
    for scale in (spec.sign, -spec.sign, 0.5 * spec.sign, -0.5 * spec.sign):
        if spec.kind == "rotation":
            delta = (0.0, 0.0, scale * spec.magnitude)
        else:
            delta = _lateral_shift(pose, centerline, scale * spec.magnitude, half_width, margin)
        if clearance is None:
            return delta
        landing = Pose2D(pose.x + delta[0], pose.y + delta[1], pose.theta + delta[2])
        if blocked is not None and blocked(pose, landing):
            continue
        room = clearance(landing)
        if room >= min_clearance:
            return delta
        if best is None or room > best[0]:
            best = (room, delta)
    if best is None or best[0] <= 0.0:
        return NO_MOVE  # nowhere to put the car that is not inside a wall
    return best[1]


def _scripted(spec: Teleport, pose: Pose2D, centerline: Centerline) -> tuple[float, float, float]:
    if spec.frame == "map":
        return spec.dx, spec.dy, spec.dtheta
    # Track frame: dx along the centerline at the car, dy to its left.
    _, _, i = centerline.project(pose.xy)
    heading = float(centerline.headings()[i])
    c, s = math.cos(heading), math.sin(heading)
    return c * spec.dx - s * spec.dy, s * spec.dx + c * spec.dy, spec.dtheta


def _lateral_shift(pose: Pose2D, centerline: Centerline, offset: float, half_width: float,
                   margin: float) -> tuple[float, float, float]:
    _, lateral, i = centerline.project(pose.xy)
    room_left = float(centerline.w_left[i]) - half_width - margin
    room_right = float(centerline.w_right[i]) - half_width - margin
    target = float(np.clip(lateral + offset, -max(room_right, 0.0), max(room_left, 0.0)))
    # If clipping ate the shift, go the other way: a disturbance must disturb.
    if abs(target - lateral) < 0.5 * abs(offset):
        target = float(np.clip(lateral - offset, -max(room_right, 0.0), max(room_left, 0.0)))
    heading = float(centerline.headings()[i])
    shift = target - lateral
    return -math.sin(heading) * shift, math.cos(heading) * shift, 0.0


def magnitude_and_kind(spec: Disturbance | CampaignDraw | Fault,
                       delta: tuple[float, float, float] | None) -> tuple[str, float]:
    """How the metrics name and size a disturbance."""
    if delta is not None:
        dx, dy, dth = delta
        if abs(dth) > 1e-9 and math.hypot(dx, dy) < 1e-9:
            return "rotation", abs(dth)
        if abs(dth) < 1e-9:
            return "translation", math.hypot(dx, dy)
        return "translation_rotation", math.hypot(dx, dy)
    if isinstance(spec, FAULT_TYPES):
        return spec.kind, float(spec.magnitude)
    kind = getattr(spec, "kind", "unknown")
    if kind == "push":
        return "push", float(np.hypot(*spec.impulse))  # type: ignore[union-attr]
    return kind, 0.0
