"""Riding: a bicycle (seated, hands on the bar, feet on the turning pedals), an e-scooter
(standing on the deck) and a skateboard (sideways stance, pushing off now and then).

The vehicle travels along a gently curving path at its own speed and leans into the curve;
its parts move with the ride (cranks at the rider's cadence, wheels by the distance covered,
steering by the path's curvature). The rider is then put on it: pelvis on the saddle, hands on
the grips, feet on the pedals or the deck, by inverse kinematics, so every contact comes from
where the spots are. On a bicycle the seat post is set to the rider's legs (knee about 30
degrees at the bottom of the stroke) and the trunk leans until the hands reach the bar.
"""

from __future__ import annotations

import numpy as np

from hoilgen.geometry import rotation_about
from hoilgen.sources.procedural.compose import FeetPlan, Intent, Motion, Plan, realise
from hoilgen.sources.procedural.gait import foot_rotation, reachable_height
from hoilgen.sources.procedural.ik import clip_to_limits, fk, joint_positions
from hoilgen.sources.procedural.motion import ease, forward_of, left_of, root_rotvec, set_spine, smooth, wander
from hoilgen.sources.procedural.staging import UP, Setting, grip_on, pose_matrix, spot_world, walk_path
from hoilgen.sources.procedural.subject import Subject
from hoilgen.sources.procedural.vehicles import BicycleDesign, bicycle_part_poses

GRAVITY = 9.81
SIDES = (("left", 1.0), ("right", -1.0))


def _ride_path(setting: Setting, speed: float, curvature: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Path (T, 2), heading (T,), distance travelled (T,) and lean into the curve (T,) of a ride."""
    heading0 = float(setting.rng.uniform(-np.pi, np.pi))
    path, heading, v = walk_path(setting, heading0, speed, -1.0, setting.n_frames / setting.fps + 1.0, curvature)
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    lean = np.arctan(v**2 * curvature / GRAVITY)
    return path, heading, travelled, lean


def _vehicle_pose(path: np.ndarray, heading: np.ndarray, lean: np.ndarray) -> np.ndarray:
    """Vehicle poses (T, 4, 4): on the path, facing ``heading``, rolled by ``lean`` (+ to the left)."""
    tilt = np.stack([rotation_about([1.0, 0.0, 0.0], -float(a)) for a in lean])
    return pose_matrix(np.concatenate([path, np.zeros((len(path), 1))], axis=1), heading, tilt)


def _pelvis_frame(heading: np.ndarray, pitch: np.ndarray, lean: np.ndarray) -> np.ndarray:
    """Pelvis root rotation vectors: facing ``heading``, pitched forward, leaning with the vehicle."""
    return root_rotvec(heading, pitch, -lean)


def _shoulders(subject: Subject, pelvis: np.ndarray, root: np.ndarray, spine: np.ndarray) -> np.ndarray:
    """Mid-shoulder positions (N, 3) for pelvis positions, root rotation vectors and spine flexions (N,)."""
    pose = np.zeros((len(pelvis), 24, 3))
    pose[:, 0] = root
    set_spine(pose, spine)
    joints = joint_positions(subject.skeleton, clip_to_limits(subject.skeleton, pose, (3, 6, 9)), pelvis, (16, 17))
    return 0.5 * (joints[:, 0] + joints[:, 1])


def _reach_lean(subject: Subject, pelvis: np.ndarray, root: np.ndarray, grips: np.ndarray, share: float = 0.85) -> float:
    """Spine flexion (rad) that brings the shoulders to ``share`` of the arm's reach from the grips."""
    flex = np.linspace(-0.1, 1.4, 31)
    shoulder = _shoulders(subject, np.repeat(pelvis[None], flex.size, 0), np.repeat(root[None], flex.size, 0), flex)
    reach = share * (subject.arm_length + float(np.linalg.norm(subject.grip["left"])))
    gap = np.abs(np.linalg.norm(grips[None] - shoulder, axis=1) - reach)
    return float(flex[np.argmin(gap)])


def _bar_hands(asset, obj: np.ndarray, parts: np.ndarray | None, heading: np.ndarray, weight: np.ndarray) -> tuple[list, list]:
    """Both hands closed round a handlebar's grips, thumbs inward, palms on top."""
    hands, intents = [], []
    fwd, left = forward_of(heading), left_of(heading)
    for side, sign in SIDES:
        name = f"handlebar_{side}"
        bar, _, _ = spot_world(asset, name, obj, parts)
        hands.append(grip_on(side, bar, -sign * left, -0.8 * UP + 0.45 * fwd, weight, sign * left - 0.6 * UP))
        intents.append(Intent(f"{side}_hand", name, weight > 0.99))
    return hands, intents


def _feet_on(asset, subject: Subject, spots: tuple[str, str], obj: np.ndarray, parts: np.ndarray | None,
             yaw: np.ndarray, pitch: np.ndarray, lean: np.ndarray, ball: bool) -> tuple[np.ndarray, np.ndarray]:
    """Ankle targets (T, 2, 3) and foot rotations (T, 2, 3, 3) for feet on two spots.

    With ``ball`` the ball of the foot goes on the spot (pedals); otherwise the sole under the
    ankle does (a deck). Feet roll with the vehicle's ``lean``.
    """
    n = len(obj)
    ankle, rotation = np.zeros((n, 2, 3)), np.zeros((n, 2, 3, 3))
    roll = np.stack([rotation_about(forward_of(yaw[i, 0]), -float(lean[i])) for i in range(n)])
    for k, (side, name) in enumerate(zip(("left", "right"), spots)):
        top, _, _ = spot_world(asset, name, obj, parts)
        rot = roll @ foot_rotation(yaw[:, k], pitch[:, k])
        offset = subject.ball[side] if ball else np.array([0.0, -subject.sole_drop, 0.0])
        ankle[:, k] = top - np.einsum("tij,j->ti", rot, offset)
        rotation[:, k] = rot
    return ankle, rotation


def ride_bicycle(setting: Setting) -> Motion:
    """Cycling: seated on the saddle, hands on the bar, feet on the pedals turning at cadence."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    design: BicycleDesign = asset.design
    speed = float(rng.uniform(2.5, 5.5))
    path, heading, travelled, lean = _ride_path(setting, speed, float(rng.uniform(-0.04, 0.04)))
    cadence = float(rng.uniform(55.0, 85.0)) / 60.0 * 2.0 * np.pi  # rad/s
    crank = float(rng.uniform(0.0, 2.0 * np.pi)) + cadence * setting.t
    steer = smooth(np.arctan(np.gradient(np.unwrap(heading)) * fps / max(speed, 0.1) * design.wheelbase), 2.0)
    pelvis_pitch = float(rng.uniform(0.25, 0.45))
    raise_by = _saddle_fit(subject, asset, pelvis_pitch)
    obj = _vehicle_pose(path, heading, lean)
    parts = bicycle_part_poses(design, crank, steer, travelled, raise_by)
    seat, seat_normal, _ = spot_world(asset, "seat", obj, parts)
    pelvis = seat + subject.seat_drop * 0.9 * seat_normal + 0.02 * forward_of(heading)
    root = _pelvis_frame(heading, np.full(n, pelvis_pitch), lean)
    grips = 0.5 * (spot_world(asset, "handlebar_left", obj, parts)[0] + spot_world(asset, "handlebar_right", obj, parts)[0])
    spine = _reach_lean(subject, pelvis[0], root[0], grips[0])
    hands, intents = _bar_hands(asset, obj, parts, heading, np.ones(n))
    pedal_pitch = np.stack([0.35 + 0.15 * np.sin(crank + np.pi), 0.35 + 0.15 * np.sin(crank)], axis=1)
    ankle, foot_rot = _feet_on(asset, subject, ("pedal_left", "pedal_right"), obj, parts,
                               np.repeat(heading[:, None], 2, axis=1), pedal_pitch, lean, ball=True)
    knee_pole = np.repeat((forward_of(heading) + 0.1 * UP)[:, None], 2, axis=1)
    knee_pole[:, 0] += 0.15 * left_of(heading)
    knee_pole[:, 1] -= 0.15 * left_of(heading)
    plan = Plan(
        fps=fps, heading=heading, path=path, pelvis=pelvis, pelvis_pitch=pelvis_pitch, pelvis_roll=-lean,
        spine_flex=spine + wander(rng, n, fps, 2.0, 0.02), head_pitch=-min(0.8, 0.6 * (pelvis_pitch + spine)),
        head_yaw=wander(rng, n, fps, 2.5, 0.12), feet=FeetPlan(ankle, foot_rot, knee_pole), hands=hands,
        object_pose=obj, part_poses=parts,
        intents=intents + [Intent("pelvis", "seat", np.ones(n, dtype=bool)),
                           Intent("left_foot", "pedal_left", np.ones(n, dtype=bool)),
                           Intent("right_foot", "pedal_right", np.ones(n, dtype=bool))],
    )
    return realise(subject, plan)


def _saddle_fit(subject: Subject, asset, pelvis_pitch: float) -> float:
    """Seat post extension (m) that leaves the knee about 30 degrees bent at the bottom of the stroke."""
    design: BicycleDesign = asset.design
    raises = np.linspace(-0.15, 0.30, 46)
    obj = pose_matrix(np.zeros((1, 3)), np.zeros(1))
    sk = subject.skeleton
    leg = float(np.linalg.norm(sk.bone(4)) + np.linalg.norm(sk.bone(7)))
    bottom = np.array([np.pi / 2])  # right pedal at the bottom
    root = _pelvis_frame(np.zeros(1), np.full(1, pelvis_pitch), np.zeros(1))
    gaps = []
    for r in raises:  # 46 candidate seat posts: one small FK each
        parts = bicycle_part_poses(design, bottom, np.zeros(1), np.zeros(1), float(r))
        seat, normal, _ = spot_world(asset, "seat", obj, parts)
        pelvis = seat + subject.seat_drop * 0.9 * normal
        pose = np.zeros((1, 24, 3))
        pose[:, 0] = root
        _, joints = fk(sk, pose, pelvis)
        pedal, _, _ = spot_world(asset, "pedal_right", obj, parts)
        rot = foot_rotation(np.zeros(1), 0.45)
        ankle = pedal - np.einsum("tij,j->ti", rot, subject.ball["right"])
        gaps.append(np.linalg.norm(ankle[0] - joints[0, 2]) - 0.955 * leg)
    return float(raises[np.argmin(np.abs(gaps))])


def ride_scooter(setting: Setting) -> Motion:
    """Riding an e-scooter: standing on the deck, one foot ahead of the other, hands on the bar."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    speed = float(rng.uniform(2.5, 6.0))
    path, heading, travelled, lean = _ride_path(setting, speed, float(rng.uniform(-0.05, 0.05)))
    obj = _vehicle_pose(path, heading, lean)
    wheel_r = 0.10
    parts = np.tile(np.eye(4), (n, 4, 1, 1))
    spin = travelled / wheel_r
    for part, hub in ((2, np.array([0.44, 0.0, wheel_r])), (3, np.array([-0.42, 0.0, wheel_r]))):
        for i in range(n):  # one small rotation per frame
            rot = rotation_about([0.0, 1.0, 0.0], float(spin[i]))
            parts[i, part, :3, :3] = rot
            parts[i, part, :3, 3] = hub - rot @ hub
    front_left = rng.random() < 0.5
    spots = ("deck_front", "deck_rear") if front_left else ("deck_rear", "deck_front")
    turn_out = np.array([0.15, 0.55]) if front_left else np.array([0.55, 0.15])
    yaw = heading[:, None] + turn_out[None] * np.array([1.0, -1.0])[None]
    ankle, foot_rot = _feet_on(asset, subject, spots, obj, parts, yaw, np.zeros((n, 2)), lean, ball=False)
    centre = ankle.mean(axis=1)
    knees = float(rng.uniform(0.03, 0.08))
    pelvis = centre.copy()
    pelvis[:, 2] = centre[:, 2] - subject.sole_drop + subject.stand_height - 0.025 - knees
    ceiling = reachable_height(subject, pelvis[:, :2], heading, ankle)
    pelvis[:, 2] = np.minimum(pelvis[:, 2], ceiling - 0.01)
    pelvis += 0.04 * wander(rng, n, fps, 2.0, 1.0, dims=3) * [0.3, 0.3, 0.2]
    hands, intents = _bar_hands(asset, obj, parts, heading, np.ones(n))
    knee_pole = np.repeat((forward_of(heading) + 0.1 * UP)[:, None], 2, axis=1)
    plan = Plan(
        fps=fps, heading=heading, path=path, pelvis=pelvis, pelvis_pitch=0.1, pelvis_roll=-lean,
        spine_flex=float(rng.uniform(0.05, 0.2)), head_pitch=0.0, head_yaw=wander(rng, n, fps, 2.5, 0.15),
        feet=FeetPlan(ankle, foot_rot, knee_pole), hands=hands, object_pose=obj, part_poses=parts,
        intents=intents + [Intent("left_foot", spots[0], np.ones(n, dtype=bool)),
                           Intent("right_foot", spots[1], np.ones(n, dtype=bool))],
    )
    return realise(subject, plan)


def ride_skateboard(setting: Setting) -> Motion:
    """Skateboarding: a sideways stance on the deck, knees bent, pushing off once or twice.

    During a push the rear foot steps off the deck's tail onto the ground beside the front foot,
    stays planted there while the board rolls on (for about 0.6 m of travel), and steps back
    onto the tail; it turns from across the board to along it and back as it goes.
    """
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    t = setting.t
    duration = n / fps
    regular = rng.random() < 0.6  # left foot forward
    cruise = float(rng.uniform(1.8, 3.0))
    pushes = [float(rng.uniform(0.4, 1.0))]
    if duration > 4.5:
        pushes.append(pushes[0] + float(rng.uniform(2.0, 3.0)))
    speed = cruise + sum(0.4 * ease((t - p - 0.4) / 0.5) for p in pushes)
    bend = float(rng.uniform(-0.06, 0.06))
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / fps)])
    direction = float(rng.uniform(-np.pi, np.pi)) + bend * travelled
    step = np.stack([np.cos(direction), np.sin(direction)], axis=1) * (speed / fps)[:, None]
    path = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (step[1:] + step[:-1]), axis=0)])
    lean = np.arctan(speed**2 * bend / GRAVITY)
    obj = _vehicle_pose(path, direction, lean)
    turn = 1.0 if regular else -1.0
    face = direction - turn * np.pi / 2  # the rider faces the board's side; the front foot leads
    front, rear = ("left", "right") if regular else ("right", "left")
    spots = {front: "deck_front", rear: "deck_rear"}
    across = {front: face + turn * 0.35, rear: face - turn * 0.1}  # feet across the deck, the front one turned
    yaw = np.stack([across["left"], across["right"]], axis=1)
    ankle, foot_rot = _feet_on(asset, subject, (spots["left"], spots["right"]), obj, None, yaw, np.zeros((n, 2)),
                               lean, ball=False)
    k = 0 if rear == "left" else 1
    on_deck = np.ones(n, dtype=bool)
    toe_side = forward_of(face)
    front_k = 1 - k
    for p in pushes:
        contact = 0.6 / float(np.interp(p, t, speed))  # seconds on the ground
        down, up = p + 0.3, p + 0.3 + contact
        i_down = min(int(round(down * fps)), n - 1)
        ground = ankle[i_down, front_k] + 0.2 * toe_side[i_down] + 0.05 * forward_of(direction[i_down])
        ground[2] = subject.sole_drop
        out_w = ease((t - p) / 0.3)  # off the tail, onto the ground
        back_w = ease((t - up) / 0.45)  # back onto the tail, catching up with the board
        away = out_w * (1.0 - back_w)
        hop = 0.07 * (np.sin(np.pi * np.clip((t - p) / 0.3, 0, 1)) + np.sin(np.pi * np.clip((t - up) / 0.45, 0, 1)))
        target = ankle[:, k] + away[:, None] * (ground - ankle[:, k])
        target[:, 2] += hop
        window = (t >= p) & (t <= up + 0.45)
        ankle[window, k] = target[window]
        pushing_yaw = across[rear] + away * np.angle(np.exp(1j * (direction - across[rear])))  # along the board
        foot_rot[window, k] = foot_rotation(pushing_yaw[window])
        on_deck &= ~window
    centre = 0.5 * (ankle[:, 0] + ankle[:, 1])
    pelvis = centre.copy()
    deck = np.max(ankle[:, :, 2], axis=1)
    pelvis[:, 2] = deck - subject.sole_drop + subject.stand_height - 0.025 - float(rng.uniform(0.06, 0.12))
    ceiling = reachable_height(subject, pelvis[:, :2], face, ankle)
    pelvis[:, 2] = np.minimum(pelvis[:, 2], smooth(np.minimum(pelvis[:, 2], ceiling - 0.01), 2.0))
    pelvis[:, :2] = smooth(pelvis[:, :2], 3.0)
    knee_pole = np.stack([forward_of(yaw[:, 0]), forward_of(yaw[:, 1])], axis=1) + 0.1 * UP
    intents = [Intent(f"{front}_foot", "deck_front", np.ones(n, dtype=bool)), Intent(f"{rear}_foot", "deck_rear", on_deck)]
    plan = Plan(
        fps=fps, heading=face, path=path, pelvis=pelvis, pelvis_pitch=0.15, pelvis_roll=0.0,
        spine_flex=0.15, spine_twist=0.25 * turn, head_yaw=0.7 * turn, head_pitch=0.15, elbow=0.35,
        feet=FeetPlan(ankle, foot_rot, knee_pole), object_pose=obj, intents=intents,
    )
    return realise(subject, plan)
