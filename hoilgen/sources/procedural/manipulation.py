"""Actions with the hands: lifting from the ground and putting down, carrying in both hands,
holding overhead, pushing and pulling along the floor, carrying a pole-like stand, sweeping,
leaning on a table, swinging a racket or bat, drinking, kicking a ball.

Each action takes a :class:`~staging.Setting` and returns a realised :class:`~compose.Motion`.
Objects are placed first (on the ground, in a hold in front of the body, ahead of the pushing
hands, in the hand that holds them) and the hands are then put on the object's spots by
inverse kinematics, so contact comes from the geometry. Phases ease into each other
(:class:`~motion.Timeline`), which keeps joint speeds physiological.
"""

from __future__ import annotations

import numpy as np

from hoilgen.objects import ObjectAsset
from hoilgen.sources.procedural.compose import FeetPlan, HandPlan, Intent, Motion, Plan, realise
from hoilgen.sources.procedural.gait import foot_rotation, plan_feet
from hoilgen.sources.procedural.locomotion import standing_pelvis, stroll
from hoilgen.sources.procedural.motion import ease, forward_of, keyframes, left_of, smooth, timeline, wander
from hoilgen.sources.procedural.staging import (
    UP, Crouch, Setting, crouch, elbow_pole, grip_on, lerp, on_ground, palm_on, place_spot_at, pose_matrix, spot_world, walk_path,
)
from hoilgen.sources.procedural.subject import Subject

SIDES = (("left", 1.0), ("right", -1.0))


def _upright(asset: ObjectAsset) -> float:
    """Yaw offset for holding ``asset`` in front: chairs turn their backrest away from the body."""
    return np.pi if "backrest" in asset.spots else 0.0


def _surface_fingers(normal: np.ndarray, prefer: np.ndarray) -> np.ndarray:
    """A finger direction along a surface with ``normal`` (T, 3): ``prefer`` made square to it."""
    fingers = prefer - np.sum(prefer * normal, axis=-1, keepdims=True) * normal
    weak = np.linalg.norm(fingers, axis=-1, keepdims=True) < 0.2
    return np.where(weak, np.cross(normal, np.broadcast_to(UP, normal.shape)), fingers)


def hold_pose(subject: Subject, asset: ObjectAsset, pelvis: np.ndarray, heading: np.ndarray, height: float) -> np.ndarray:
    """Object poses (T, 4, 4) for a two-hand hold in front of the body.

    The object's near face sits 4 cm in front of the belly (or the chest, whichever is further
    out), its grips ``height`` metres above the pelvis joint.
    """
    yaw = heading + _upright(asset)
    turn = pose_matrix(np.zeros_like(pelvis), yaw)[:, :3, :3]
    verts = asset.template.vertices
    near = np.einsum("tij,vj->tvi", turn, verts)
    fwd = forward_of(heading)
    near_face = np.min(np.einsum("tvi,ti->tv", near, fwd), axis=1)  # object's extent towards the body
    grips = 0.5 * (asset.spots["grip_left"].position + asset.spots["grip_right"].position)
    clearance = max(subject.belly_depth, subject.chest_depth) + 0.04
    origin = pelvis + (clearance - near_face)[:, None] * fwd
    origin[:, 2] = pelvis[:, 2] + height - grips[2]
    return pose_matrix(origin, yaw)


def two_hands(asset: ObjectAsset, obj: np.ndarray, heading: np.ndarray, weight: np.ndarray,
              spots: tuple[str, str] = ("grip_left", "grip_right"), fingers: np.ndarray | None = None) -> list[HandPlan]:
    """Both palms flat on two spots (left hand on the first), fingers forward by default."""
    hands = []
    for (side, _), name in zip(SIDES, spots):
        pos, normal, _ = spot_world(asset, name, obj)
        prefer = forward_of(heading) - 0.3 * UP if fingers is None else fingers
        hands.append(palm_on(side, pos, normal, _surface_fingers(normal, prefer), weight, elbow_pole(heading, side)))
    return hands


def _intents(spots: tuple[str, str], frames: np.ndarray) -> list[Intent]:
    return [Intent(f"{side}_hand", name, frames) for (side, _), name in zip(SIDES, spots)]


def _ground_grab(setting: Setting, heading: float, path_xy: np.ndarray) -> tuple[np.ndarray, float, Crouch]:
    """Where an object to be lifted stands (object poses (T, 4, 4)) and the crouch to reach it."""
    asset, subject, n = setting.asset, setting.subject, setting.n_frames
    yaw = heading + _upright(asset)
    turn = pose_matrix(np.zeros((1, 3)), np.array([yaw]))[0, :3, :3]
    verts = asset.template.vertices @ turn.T
    fwd = forward_of(np.array([heading]))[0]
    gap = float(setting.rng.uniform(0.10, 0.18))  # near side against the shins and toes
    offset = gap - float(np.min(verts @ fwd))
    xy = path_xy + offset * fwd[:2]
    obj = on_ground(asset, np.tile(xy, (n, 1)), np.full(n, yaw))
    grips = 0.5 * (asset.spots["grip_left"].position + asset.spots["grip_right"].position)
    grip_world = turn @ grips
    reach_forward = offset + float(grip_world @ fwd)
    return obj, offset, crouch(subject, float(grips[2]), reach_forward)


def lift(setting: Setting) -> Motion:
    """Lifting an object from the ground to a hold in front of the body, holding it, and (when
    the sequence is long enough) putting it down again: reach, grasp, lift, hold, lower, release."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    duration = n / fps
    heading0 = float(rng.uniform(-np.pi, np.pi))
    heading = np.full(n, heading0) + wander(rng, n, fps, 3.0, 0.03)
    put_down = duration >= 5.5
    phases = [("stand", 0.5), ("reach", 1.1), ("grasp", 0.25), ("lift", 1.1), ("hold", 1.2)]
    if put_down:
        phases += [("lower", 1.1), ("release", 0.25), ("rise", 0.9)]
    tl = timeline(phases, n, fps)
    path = np.zeros((n, 2))
    gait = plan_feet(subject, path, np.full(n, heading0), fps, step_width=0.22)
    ground, _, posture = _ground_grab(setting, heading0, np.zeros(2))
    down = tl.ramp("reach") - tl.ramp("lift")
    held = tl.ramp("grasp") - (tl.ramp("release") if put_down else 0.0)
    if put_down:
        down = down + tl.ramp("lower") - tl.ramp("rise")
    pelvis, pitch, flex = _posture(subject, path, heading, gait, down, posture)
    hold_height = float(rng.uniform(0.12, 0.28))
    standing = standing_pelvis(subject, path, heading, gait)
    carried = hold_pose(subject, asset, standing, heading, hold_height)
    up = tl.ramp("lift") - (tl.ramp("lower") if put_down else 0.0)
    obj = ground.copy()
    obj[:, :3, 3] = lerp(ground[:, :3, 3], carried[:, :3, 3], up)
    reach_w = np.clip(tl.ramp("reach") - (tl.ramp("rise") if put_down else 0.0), 0.0, 1.0)
    hands = two_hands(asset, obj, heading, reach_w)
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, pelvis_pitch=pitch, spine_flex=flex,
                head_pitch=0.15 + 0.35 * down, hands=hands, object_pose=obj, step_width=0.22,
                intents=_intents(("grip_left", "grip_right"), held > 0.99))
    return realise(subject, plan)


def _posture(subject: Subject, path: np.ndarray, heading: np.ndarray, gait, down: np.ndarray,
             posture: Crouch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pelvis positions, pelvis pitch and spine flexion for a crouch that comes and goes with ``down``."""
    pelvis = standing_pelvis(subject, path, heading, gait)
    pelvis = pelvis - (posture.back * down)[:, None] * forward_of(heading)
    pelvis[:, 2] -= posture.drop * down
    return pelvis, posture.pitch * down, posture.spine * down + 0.04


def carry(setting: Setting) -> Motion:
    """Carrying an object in both hands in front of the body while walking (reach-grasp-carry:
    half of the sequences start by lifting it from the ground)."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    pick_up = rng.random() < 0.5
    lift_time = float(rng.uniform(2.4, 3.0)) if pick_up else 0.0
    heading0 = float(rng.uniform(-np.pi, np.pi))
    speed = float(rng.uniform(0.7, 1.2))
    bend = float(rng.uniform(-0.15, 0.15))
    start = lift_time + 0.2 if pick_up else -1.0
    path, heading, _ = walk_path(setting, heading0, speed, start, n / fps + 1.0, bend)
    gait = plan_feet(subject, path, heading, fps, step_width=0.18)
    t = setting.t
    hold_height = float(rng.uniform(0.12, 0.28))
    standing = standing_pelvis(subject, path, heading, gait)
    carried = hold_pose(subject, asset, standing, heading, hold_height)
    if pick_up:
        ground, _, posture = _ground_grab(setting, heading0, path[0])
        reach = ease(t / (0.45 * lift_time))
        up = ease((t - 0.55 * lift_time) / (0.45 * lift_time))
        down = reach - up
        obj = carried.copy()  # same yaw as on the ground: the body stands still until it has lifted
        obj[:, :3, 3] = lerp(ground[:, :3, 3], carried[:, :3, 3], up)
        pelvis, pitch, flex = _posture(subject, path, heading, gait, down, posture)
        weight, held = reach, t >= 0.5 * lift_time
    else:
        obj, pelvis = carried, standing
        pitch, flex, down = np.zeros(n), np.full(n, 0.02), np.zeros(n)
        weight, held = np.ones(n), np.ones(n, dtype=bool)
    hands = two_hands(asset, obj, heading, weight)
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, pelvis_pitch=pitch,
                spine_flex=flex - 0.04 * (1 - down), head_pitch=0.12 + 0.3 * down, hands=hands, object_pose=obj,
                step_width=0.18, intents=_intents(("grip_left", "grip_right"), held))
    return realise(subject, plan)


def overhead(setting: Setting) -> Motion:
    """Raising an object held in both hands from the chest to above the head, holding it up,
    and lowering it again."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    heading = np.full(n, float(rng.uniform(-np.pi, np.pi))) + wander(rng, n, fps, 3.0, 0.04)
    path = np.zeros((n, 2))
    gait = plan_feet(subject, path, heading, fps, step_width=0.22)
    pelvis = standing_pelvis(subject, path, heading, gait)
    tl = timeline([("hold", 0.7), ("raise", 1.0), ("up", 1.4), ("lower", 1.0), ("rest", 0.6)], n, fps)
    up = tl.ramp("raise") - tl.ramp("lower")
    chest = hold_pose(subject, asset, pelvis, heading, float(rng.uniform(0.2, 0.3)))
    head_top = pelvis[:, 2] + (subject.rest[15, 1] - subject.rest[0, 1]) + 0.12
    bottom = float(asset.template.vertices[:, 2].min())
    lifted = chest.copy()
    lifted[:, :3, 3] = pelvis + 0.08 * forward_of(heading)
    lifted[:, 2, 3] = head_top + float(rng.uniform(0.05, 0.15)) - bottom
    centre = 0.5 * (asset.template.vertices.min(axis=0) + asset.template.vertices.max(axis=0))
    lifted[:, :3, 3] -= np.einsum("tij,j->ti", lifted[:, :3, :3], [centre[0], centre[1], 0.0])
    obj = chest.copy()
    obj[:, :3, 3] = lerp(chest[:, :3, 3], lifted[:, :3, 3], up)
    hands = two_hands(asset, obj, heading, np.ones(n), fingers=forward_of(heading) + 1.5 * UP * up[:, None])
    for hand, (side, sign) in zip(hands, SIDES):  # elbows go out and forward as the arms rise
        object.__setattr__(hand, "pole", elbow_pole(heading, side, down=0.6 * (1 - up[:, None]) - 0.2, back=0.4 - 0.6 * up[:, None]))
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, spine_flex=-0.08 * up,
                head_pitch=0.1 - 0.35 * up, hands=hands, object_pose=obj, step_width=0.22,
                intents=_intents(("grip_left", "grip_right"), np.ones(n, dtype=bool)))
    return realise(subject, plan)


def _push_reach(subject: Subject, spot_height: float) -> tuple[float, float]:
    """Trunk lean (rad) and how far ahead of the pelvis the hands are when pushing at a height."""
    rest = subject.rest
    trunk = float(np.linalg.norm(0.5 * (rest[16] + rest[17]) - rest[0]))
    lean = 0.2 + 0.45 * float(np.clip((subject.stand_height + 0.1 - spot_height) / 0.6, 0.0, 1.0))
    shoulder_z = subject.stand_height - 0.04 + trunk * np.cos(lean)
    drop = shoulder_z - spot_height
    arm = 0.85 * subject.arm_length
    ahead = trunk * np.sin(lean) + np.sqrt(max(arm**2 - drop**2, 0.1 * arm**2))
    return lean, ahead


def _slide(setting: Setting, backwards: bool) -> Motion:
    """Pushing (or, walking backwards, pulling) an object along the floor with both palms on it."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    duration = n / fps
    speed = float(rng.uniform(0.3, 0.6) if backwards else rng.uniform(0.4, 0.8))
    start, stop = float(rng.uniform(0.9, 1.3)), duration - float(rng.uniform(0.6, 1.0))
    heading0 = float(rng.uniform(-np.pi, np.pi))
    path, heading, _ = walk_path(setting, heading0 + (np.pi if backwards else 0.0), speed, start, stop,
                                 float(rng.uniform(-0.2, 0.2)), backwards=backwards)
    gait = plan_feet(subject, path, heading, fps, step_width=0.2)
    pelvis = standing_pelvis(subject, path, heading, gait)
    spots = ("push_left", "push_right")
    spot_z = float(np.mean([asset.spots[s].position[2] for s in spots]))
    lean, ahead = _push_reach(subject, spot_z)
    fwd = forward_of(heading)
    push_x = float(np.mean([asset.spots[s].position[0] for s in spots]))
    yaw = heading
    target = np.concatenate([path, np.zeros((n, 1))], axis=1) + ahead * fwd
    obj = pose_matrix(target - np.einsum("tij,j->ti", pose_matrix(np.zeros((n, 3)), yaw)[:, :3, :3], [push_x, 0.0, 0.0]), yaw)
    t = setting.t
    reach = ease((t - 0.2) / 0.6) * (1.0 - ease((t - (duration - 0.5)) / 0.4))
    hands = two_hands(asset, obj, heading, reach, spots=spots, fingers=UP + 0.0 * fwd)
    sign = -1.0 if backwards else 1.0
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis - 0.05 * lean * fwd, gait=gait,
                pelvis_pitch=sign * 0.3 * lean * reach, spine_flex=(0.7 * lean if not backwards else 0.1) * reach,
                head_pitch=-0.15 * lean, hands=hands, object_pose=obj, step_width=0.2,
                intents=_intents(spots, reach > 0.99))
    return realise(subject, plan)


def push(setting: Setting) -> Motion:
    """Pushing a box, table, chair or bin along the floor, both palms on its near side."""
    return _slide(setting, backwards=False)


def pull(setting: Setting) -> Motion:
    """Pulling an object along the floor towards oneself while walking backwards."""
    return _slide(setting, backwards=True)


def carry_pole(setting: Setting) -> Motion:
    """Moving a clothes stand, floor lamp or tripod: both hands on its pole, lifted a few
    centimetres, walked a few steps and set down."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    duration = n / fps
    path, heading, _ = walk_path(setting, float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(0.4, 0.7)),
                                 1.4, duration - 1.2, float(rng.uniform(-0.2, 0.2)))
    gait = plan_feet(subject, path, heading, fps, step_width=0.2)
    pelvis = standing_pelvis(subject, path, heading, gait)
    t = setting.t
    grab = ease((t - 0.2) / 0.6) * (1.0 - ease((t - (duration - 0.45)) / 0.4))
    raised = float(rng.uniform(0.04, 0.10)) * (ease((t - 0.8) / 0.5) - ease((t - (duration - 1.0)) / 0.5))
    fwd, left = forward_of(heading), left_of(heading)
    base = np.concatenate([path, np.zeros((n, 1))], axis=1) + 0.36 * fwd
    base[:, 2] = raised
    obj = pose_matrix(base, heading)
    hands = []
    for side, sign in SIDES:
        name = f"grip_{side}"
        bar, _, axis = spot_world(asset, name, obj)
        hands.append(grip_on(side, bar, axis, fwd, grab, elbow_pole(heading, side)))
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, spine_flex=0.08, head_pitch=0.0,
                hands=hands, object_pose=obj, step_width=0.2, intents=_intents(("grip_left", "grip_right"), grab > 0.99))
    return realise(subject, plan)


def sweep(setting: Setting) -> Motion:
    """Sweeping or mopping: both hands on the stick, the head pushed back and forth on the floor."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    path, heading, _ = walk_path(setting, float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(0.0, 0.25)),
                                 0.5, n / fps, float(rng.uniform(-0.3, 0.3)))
    gait = plan_feet(subject, path, heading, fps, step_width=0.24)
    pelvis = standing_pelvis(subject, path, heading, gait)
    t = setting.t
    period, amplitude = float(rng.uniform(1.0, 1.6)), float(rng.uniform(0.12, 0.25))
    stroke = amplitude * np.sin(2.0 * np.pi * t / period) * ease(t / 0.8)
    fwd, left = forward_of(heading), left_of(heading)
    top = asset.spots["grip_left"].position
    reach = float(rng.uniform(0.25, 0.35))  # upper hand ahead of the pelvis
    base = np.concatenate([path, np.zeros((n, 1))], axis=1) + (reach - top[0] + stroke)[:, None] * fwd
    obj = pose_matrix(base, heading)
    hands = []
    for side, sign in SIDES:
        name = f"grip_{side}"
        bar, normal, axis = spot_world(asset, name, obj)
        hands.append(grip_on(side, bar, axis, -normal, np.ones(n), elbow_pole(heading, side, back=0.8)))
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, spine_flex=0.18 + 0.4 * stroke,
                spine_twist=-0.1 - 0.3 * stroke, head_pitch=0.35, hands=hands, object_pose=obj, step_width=0.24,
                intents=_intents(("grip_left", "grip_right"), np.ones(n, dtype=bool)))
    return realise(subject, plan)


def lean_table(setting: Setting) -> Motion:
    """Leaning on a table with both palms on its top, then straightening up."""
    rng, subject, asset, n, fps = setting.rng, setting.subject, setting.asset, setting.n_frames, setting.fps
    duration = n / fps
    heading = np.full(n, float(rng.uniform(-np.pi, np.pi)))
    path = np.zeros((n, 2))
    gait = plan_feet(subject, path, heading, fps, step_width=0.22)
    t = setting.t
    lean = ease((t - 0.4) / 1.0) * (1.0 - ease((t - (duration - 1.2)) / 1.0))
    angle = float(rng.uniform(0.35, 0.7))
    spots = ("lean_left", "lean_right")
    spot_z = float(asset.spots["lean_left"].position[2])
    _, ahead = _push_reach(subject, spot_z)
    fwd = forward_of(heading)
    edge_x = float(asset.spots["lean_left"].position[0])
    gap = ahead + 0.1 * angle
    base = np.concatenate([path, np.zeros((n, 1))], axis=1) + (gap - edge_x) * fwd
    obj = pose_matrix(base, heading)
    pelvis = standing_pelvis(subject, path, heading, gait) - (0.08 * lean)[:, None] * fwd
    hands = two_hands(asset, obj, heading, lean, spots=spots, fingers=fwd)
    plan = Plan(fps=fps, heading=heading, path=path, pelvis=pelvis, gait=gait, pelvis_pitch=0.3 * angle * lean,
                spine_flex=0.7 * angle * lean, head_pitch=0.1 - 0.2 * lean, hands=hands, object_pose=obj,
                step_width=0.22, intents=_intents(spots, lean > 0.99))
    return realise(subject, plan)
