"""Staging an interaction: object poses, spots in the world, walking paths, hands on spots.

Shared by the actions. Everything is an array over the sequence's frames (T, ...), in the
project world (z up, ground z = 0); a body with heading h faces (cos h, sin h, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoilgen.objects import ObjectAsset, Spot, spot_pose
from hoilgen.sources.frame import ObjectState
from hoilgen.sources.procedural.compose import HandPlan, hand_rotation
from hoilgen.sources.procedural.ik import clip_to_limits, fk
from hoilgen.sources.procedural.motion import ease, forward_of, left_of, root_rotvec, set_spine, smooth, yaw_matrix
from hoilgen.sources.procedural.subject import Subject

UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Setting:
    """What an action is given: the subject, the object (None: human only), the frame rate, the
    number of frames and the sequence's random stream."""

    subject: Subject
    asset: ObjectAsset | None
    fps: float
    n_frames: int
    rng: np.random.Generator

    @property
    def t(self) -> np.ndarray:
        """Frame times (T,) in seconds."""
        return np.arange(self.n_frames) / self.fps


def pose_matrix(position: np.ndarray, yaw: np.ndarray, tilt: np.ndarray | None = None) -> np.ndarray:
    """Object poses (T, 4, 4): turned by ``yaw`` about z, after an optional local ``tilt`` (T, 3, 3)."""
    position = np.asarray(position, dtype=np.float64)
    out = np.tile(np.eye(4), (len(position), 1, 1))
    rot = yaw_matrix(yaw)
    out[:, :3, :3] = rot if tilt is None else rot @ tilt
    out[:, :3, 3] = position
    return out


def spot_world(asset: ObjectAsset, name: str, object_pose: np.ndarray,
               part_poses: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """World position, outward normal and axis (each (T, 3); axis None for flat spots) of a spot."""
    spot: Spot = asset.spots[name]
    n = len(object_pose)
    pos, nrm, axis = np.zeros((n, 3)), np.zeros((n, 3)), None if spot.axis is None else np.zeros((n, 3))
    if spot.part is None or part_poses is None:
        rot = object_pose[:, :3, :3]
        pos = np.einsum("tij,j->ti", rot, spot.position) + object_pose[:, :3, 3]
        nrm = np.einsum("tij,j->ti", rot, spot.normal)
        if axis is not None:
            axis = np.einsum("tij,j->ti", rot, spot.axis)
        return pos, nrm, axis
    for i in range(n):  # articulated spots: one 4x4 chain per frame
        p, q, a = spot_pose(spot, ObjectState(asset.name, object_pose[i], part_poses[i]))
        pos[i], nrm[i] = p, q
        if axis is not None:
            axis[i] = a
    return pos, nrm, axis


def place_spot_at(asset: ObjectAsset, name: str, target: np.ndarray, yaw: np.ndarray,
                  tilt: np.ndarray | None = None) -> np.ndarray:
    """Object poses (T, 4, 4) with the given yaw (and tilt) that put spot ``name`` on ``target`` (T, 3)."""
    identity = pose_matrix(np.zeros_like(target), yaw, tilt)
    offset = np.einsum("tij,j->ti", identity[:, :3, :3], asset.spots[name].position)
    identity[:, :3, 3] = target - offset
    return identity


def on_ground(asset: ObjectAsset, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Object poses (T, 4, 4) standing on the ground at ``xy`` (T, 2)."""
    position = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)
    return pose_matrix(position, yaw)


def walk_path(setting: Setting, heading0: float, speed: float, start: float, stop: float,
              curvature: float = 0.0, origin: np.ndarray | None = None, backwards: bool = False
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A path (T, 2), body heading (T,) and speed (T,) that walks at ``speed`` m/s between
    ``start`` and ``stop`` seconds (easing in and out over 0.6 s) and stands otherwise.

    ``curvature`` (rad/m) bends the path; ``backwards`` walks backwards (pulling), facing the
    other way from the direction of travel.
    """
    t = setting.t
    ramp = ease((t - start) / 0.6) * (1.0 - ease((t - (stop - 0.6)) / 0.6))
    v = speed * np.where((t >= start) & (t <= stop), ramp, 0.0)
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / setting.fps)])
    direction = heading0 + curvature * travelled
    step = np.stack([np.cos(direction), np.sin(direction)], axis=1) * (v / setting.fps)[:, None]
    xy = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (step[1:] + step[:-1]), axis=0)])
    if origin is not None:
        xy = xy + origin
    heading = direction + (np.pi if backwards else 0.0)
    return xy, heading, v


def lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``a`` to ``b`` by weights ``w`` (T,), broadcast over trailing axes."""
    w = np.asarray(w, dtype=np.float64).reshape((-1,) + (1,) * (np.ndim(b) - 1))
    return a + (b - a) * w


def palm_on(side: str, position: np.ndarray, normal: np.ndarray, fingers: np.ndarray, weight: np.ndarray,
            pole: np.ndarray) -> HandPlan:
    """A flat hand pressed on a surface: palm centre at ``position``, palm facing into the surface
    (against its outward ``normal``), fingers along ``fingers`` (made square to the normal)."""
    rotation = hand_rotation(side, fingers, -normal)
    return HandPlan(side, position, rotation, weight, grip=False, pole=pole)


def grip_on(side: str, bar: np.ndarray, thumb: np.ndarray, palm_normal: np.ndarray, weight: np.ndarray,
            pole: np.ndarray) -> HandPlan:
    """A hand closed round a bar whose centre line passes ``bar`` (T, 3): the thumb lies along
    the bar pointing ``thumb``, the palm faces ``palm_normal`` (towards the bar), the fingers
    wrap round it. In the T-pose (palms down, thumbs forward) ``cross(fingers, palm)`` points
    against the left thumb and along the right one, which fixes the fingers' direction."""
    thumb = np.asarray(thumb, dtype=np.float64)
    palm_normal = np.asarray(palm_normal, dtype=np.float64)
    fingers = np.cross(thumb, palm_normal) if side == "left" else np.cross(palm_normal, thumb)
    rotation = hand_rotation(side, fingers, palm_normal)
    return HandPlan(side, bar, rotation, weight, grip=True, pole=pole)


def elbow_pole(heading: np.ndarray, side: str, out: float = 1.0, down: float = 0.6, back: float = 0.4) -> np.ndarray:
    """Where an elbow points (T, 3): out to its side, down and back."""
    sign = 1.0 if side == "left" else -1.0
    return sign * out * left_of(heading) - down * UP - back * forward_of(heading)


@dataclass(frozen=True)
class Crouch:
    """A reaching posture: pelvis drop and shift back (m), pelvis pitch and spine flexion (rad)."""

    drop: float = 0.0
    back: float = 0.0
    pitch: float = 0.0
    spine: float = 0.0


def crouch(subject: Subject, reach_height: float, reach_forward: float) -> Crouch:
    """Posture for reaching a point ``reach_height`` above the ground and ``reach_forward`` ahead
    of the ankles with both hands.

    A grid search over pelvis drop, shift back, pelvis pitch and spine flexion keeps what a body
    can do with flat feet: legs long enough, shins leaning at most 20 degrees forward (ankle
    dorsiflexion), hips flexed at most 115 degrees, the body's mass over the feet. Of those it
    takes the one whose shoulders (by forward kinematics of the posed trunk) come nearest 80 %
    of the palm's reach from the point, preferring a straighter back and less knee bend.
    """
    rest, sk = subject.rest, subject.skeleton
    thigh, shin = float(np.linalg.norm(sk.bone(4))), float(np.linalg.norm(sk.bone(7)))
    hip_drop = float(rest[0, 1] - rest[1, 1])
    ankle_z = subject.sole_drop
    pelvis_z0 = subject.stand_height - 0.025
    grid = np.meshgrid(np.linspace(0.0, 0.55 * pelvis_z0, 12), np.linspace(0.0, 0.4, 9),
                       np.linspace(0.0, np.deg2rad(80.0), 9), np.linspace(0.0, np.deg2rad(90.0), 10), indexing="ij")
    drop, back, pitch, spine = (g.ravel() for g in grid)
    hip_x, hip_z = -back, pelvis_z0 - drop - hip_drop
    span = np.hypot(hip_x, hip_z - ankle_z)
    cos_b = np.clip((shin**2 + span**2 - thigh**2) / (2.0 * shin * span), -1.0, 1.0)
    shin_lean = np.arctan2(hip_x, hip_z - ankle_z) + np.arccos(cos_b)  # knee forward of the ankle-hip line
    knee_x = shin * np.sin(shin_lean)
    knee_z = ankle_z + shin * np.cos(shin_lean)
    hip_flex = np.arctan2(knee_x - hip_x, hip_z - knee_z) + pitch
    pose = np.zeros((drop.size, 24, 3))
    pose[:, 0] = root_rotvec(np.zeros(drop.size), pitch)
    set_spine(pose, spine)
    _, joints = fk(sk, clip_to_limits(sk, pose, (3, 6, 9)), np.stack([hip_x, np.zeros_like(hip_x), pelvis_z0 - drop], 1))
    shoulder = 0.5 * (joints[:, 16] + joints[:, 17])
    mass_x = 0.45 * hip_x + 0.35 * 0.5 * (hip_x + shoulder[:, 0]) + 0.2 * knee_x
    ok = (span <= 0.985 * (thigh + shin)) & (shin_lean <= np.deg2rad(20.0)) & (hip_flex <= np.deg2rad(115.0))
    ok &= np.abs(mass_x - 0.05) <= 0.13
    reach = 0.8 * (subject.arm_length + float(np.linalg.norm(subject.palm["left"])))
    gap = np.hypot(reach_forward - shoulder[:, 0], reach_height - shoulder[:, 2]) - reach
    cost = np.where(ok, gap**2 + 0.004 * (pitch + spine) ** 2 + 0.01 * drop**2 + 0.005 * back**2, np.inf)
    best = int(np.argmin(cost))
    return Crouch(float(drop[best]), float(back[best]), float(pitch[best]), float(spine[best]))


def smooth_heading(heading: np.ndarray, fps: float, seconds: float = 0.15) -> np.ndarray:
    """Headings (T,) unwrapped and smoothed over ``seconds``."""
    return smooth(np.unwrap(heading), seconds * fps)
