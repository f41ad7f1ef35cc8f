"""Occluders: parked cars, poles, bins and other pedestrians standing between the sensor and the person,
so that part of the person (or all of it) is hidden, as in street scans.

Drawn once per sequence from its own random stream (``occluders``), so they stand still while the person
moves behind them and adding them leaves every other draw of the sequence as it was. Cars, poles and bins
are boxes on the ground (sunk like walls, so no gap shows on a slope); a pedestrian is a body — the open
body with its own sex and shape, standing with its arms at its sides, feet on the ground
(:func:`pedestrian_mesh`) — whose box only keeps it clear of the person's path. Each has its own material
for intensity; all are labelled background. An occluder stands on the line of sight from the sensor's mid-sequence position to the
path's centre, between 25 % and 85 % of the way, shifted sideways by up to its half width plus 0.4 m, so
it covers the person wholly or in part; one that would stand in the person's path (their reach included)
or within :data:`~hoilgen.placement.SENSOR_CLEARANCE` of the sensor's path is left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hoilgen.geometry import rot_z
from hoilgen.placement import BODY_REACH, SENSOR_CLEARANCE, WALL_SINK, Box, SequencePlacement, segment_distance

if TYPE_CHECKING:
    from hoilgen.body import BodyModel

# Kind -> (material, half-extent ranges (x, y, z) in metres): a parked car (4.2-4.9 x 1.7-1.9 x 1.4-1.6 m),
# a pole (8-20 cm thick, 2.5-5 m tall), a wheelie bin (0.5-0.7 m, 0.9-1.2 m tall), a pedestrian (a box of
# 0.45-0.6 x 0.25-0.4 x 1.5-1.9 m: shoulders, chest depth, stature).
KINDS: dict[str, tuple[str, tuple[tuple[float, float], ...]]] = {
    "car": ("car", ((2.1, 2.45), (0.85, 0.95), (0.7, 0.8))),
    "pole": ("pole", ((0.04, 0.1), (0.04, 0.1), (1.25, 2.5))),
    "bin": ("bin", ((0.25, 0.35), (0.25, 0.35), (0.45, 0.6))),
    "pedestrian": ("pedestrian", ((0.225, 0.3), (0.125, 0.2), (0.75, 0.95))),
}


@dataclass(frozen=True)
class OccluderConfig:
    """How often a sequence has occluders (``prob``) and how many at most (``max_count``)."""

    prob: float = 0.2
    max_count: int = 2

    def __post_init__(self) -> None:
        if not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"occluder prob must lie in [0, 1], got {self.prob}")
        if self.max_count < 1:
            raise ValueError(f"occluder max_count must be >= 1, got {self.max_count}")


# A person waiting: arms hanging at the sides (shoulders lowered 80 degrees from the T-pose), elbows a little
# bent, knees straight; SMPL joints and axis-angle rotations (radians).
STANDING = {16: (0.0, 0.0, -1.396), 17: (0.0, 0.0, 1.396), 18: (0.0, -0.2, 0.0), 19: (0.0, 0.2, 0.0)}
SEXES = ("male", "female")
FOOT_SINK = 0.01  # metres: soles pressed into the ground, so no gap shows under them


@dataclass(frozen=True, eq=False)
class OccluderBody:
    """A pedestrian occluder's body: sex, shape coefficients, heading (radians about z) and the ground point
    under it (world)."""

    sex: str
    betas: np.ndarray
    yaw: float
    foot: np.ndarray


@dataclass(frozen=True, eq=False)
class Occluder:
    """One occluder: its kind (a key of :data:`KINDS`), box and material; a pedestrian also has a ``body``,
    whose mesh stands where the box is (the box then only keeps it clear of the person's path)."""

    kind: str
    box: Box
    material: str
    body: OccluderBody | None = None


def place_occluders(rng: np.random.Generator, config: OccluderConfig, placement: SequencePlacement,
                    path_xy: np.ndarray, duration: float) -> tuple[Occluder, ...]:
    """The sequence's occluders (none with probability ``1 - prob``) for a person walking ``path_xy``
    (T, 2, world); the sensor moves along its path over ``duration`` seconds."""
    if rng.random() >= config.prob:
        return ()
    sensor_ends = np.stack([placement.sensor_mid + placement.velocity * s * 0.5 * duration for s in (-1.0, 1.0)])
    sight = placement.centre - placement.sensor_mid
    distance = float(np.linalg.norm(sight))
    if distance <= 0.0:
        return ()
    ahead = sight / distance
    aside = np.array([-ahead[1], ahead[0]])
    out = []
    names = tuple(KINDS)
    for _ in range(int(rng.integers(1, config.max_count + 1))):
        kind = names[int(rng.integers(len(names)))]
        material, spans = KINDS[kind]
        half = np.array([rng.uniform(lo, hi) for lo, hi in spans])
        along = rng.uniform(0.25, 0.85) * distance
        lateral = rng.uniform(-1.0, 1.0) * (half[1] + 0.4)
        yaw = float(np.arctan2(aside[1], aside[0])) + rng.uniform(-0.3, 0.3)  # broadside to the line of sight
        xy = placement.sensor_mid + along * ahead + lateral * aside
        radius = float(np.hypot(half[0], half[1]))
        if float(np.min(np.linalg.norm(path_xy - xy, axis=1))) <= radius + BODY_REACH:
            continue
        if segment_distance(xy, sensor_ends) <= radius + SENSOR_CLEARANCE:
            continue
        base = float(placement.ground.height(xy)) - WALL_SINK
        half[2] += 0.5 * WALL_SINK
        box = Box(centre=np.array([xy[0], xy[1], base + half[2]]), rotation=rot_z(yaw), half=half)
        body = None
        if kind == "pedestrian":
            from hoilgen.body.shapes import sample_betas  # scipy: only when a pedestrian is drawn

            sex = SEXES[int(rng.integers(len(SEXES)))]
            betas = sample_betas(rng, 1, sex)[0]
            facing = yaw + float(rng.choice([0.5, -0.5])) * np.pi + rng.uniform(-0.6, 0.6)  # across the sight line
            body = OccluderBody(sex=sex, betas=betas, yaw=facing,
                                foot=np.array([xy[0], xy[1], float(placement.ground.height(xy))]))
        out.append(Occluder(kind=kind, box=box, material=material, body=body))
    return tuple(out)


def pedestrian_mesh(body: OccluderBody, model: BodyModel) -> np.ndarray:
    """The world-frame vertices (V, 3) of a pedestrian occluder (``model``'s faces): ``model`` (the open body,
    y up) posed standing with the body's shape, turned z up and to its heading, feet on the ground."""
    pose = np.zeros((1, 72))
    for joint, rotation in STANDING.items():
        pose[0, 3 * joint:3 * joint + 3] = rotation
    betas = np.zeros((1, model.num_betas))
    k = min(model.num_betas, body.betas.size)
    betas[0, :k] = body.betas[:k]
    v = model.forward(pose, betas).vertices[0]
    z_up = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # y up -> z up (a rotation about x)
    placed = z_up @ rot_z(body.yaw).T
    placed[:, :2] += body.foot[:2]
    placed[:, 2] += body.foot[2] - FOOT_SINK - placed[:, 2].min()
    return placed

