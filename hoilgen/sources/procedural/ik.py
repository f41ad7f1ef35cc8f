"""Inverse kinematics on the SMPL skeleton, batched over a sequence's frames.

Limbs are solved analytically (two bones, elbow or knee on the hinge the joint limits allow,
swivel set by a pole direction), the end joint is turned to a wanted world orientation, and a
damped least-squares polish over the limb's rotation vectors, clipped to the anatomical limits
of :func:`hoilgen.body.pose.joint_limits` after every step, removes what clipping moved.

World convention of the procedural generator: the project world (z up, ground z = 0) with the
body's root orientation carrying SMPL's y-up rest frame into it (``Frame.to_world`` stays the
identity). :data:`UPRIGHT` maps the rest axes (x = body left, y = up, z = forward) onto world
(left = +y, up = +z, forward = +x), so a body with root rotation ``Rz(heading) @ UPRIGHT`` stands
upright facing ``(cos heading, sin heading, 0)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hoilgen.body.pose import forward_kinematics, joint_limits, kinematic_levels
from hoilgen.geometry import axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_quaternion, quaternion_to_axis_angle
from hoilgen.skeleton import SMPL_PARENTS

UPRIGHT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class Limb:
    """A two-bone chain: root (shoulder, hip), mid (elbow, knee), end (wrist, ankle) joints and the
    mid joint's hinge axis in the rest frame, oriented so that flexion is a positive turn."""

    root: int
    mid: int
    end: int
    hinge: tuple[float, float, float]


LEFT_ARM = Limb(16, 18, 20, (0.0, -1.0, 0.0))
RIGHT_ARM = Limb(17, 19, 21, (0.0, 1.0, 0.0))
LEFT_LEG = Limb(1, 4, 7, (1.0, 0.0, 0.0))
RIGHT_LEG = Limb(2, 5, 8, (1.0, 0.0, 0.0))


@dataclass(frozen=True, eq=False)
class Skeleton:
    """One subject's rest joints (24, 3) in SMPL's rest frame, with parents, FK levels and limits."""

    rest: np.ndarray
    parents: np.ndarray
    levels: tuple
    limits: np.ndarray

    @classmethod
    def from_rest(cls, rest_joints: np.ndarray) -> Skeleton:
        parents = np.asarray(SMPL_PARENTS, dtype=np.int64)
        rest = np.asarray(rest_joints, dtype=np.float64).reshape(24, 3)
        return cls(rest=rest, parents=parents, levels=kinematic_levels(parents), limits=joint_limits())

    def bone(self, joint: int) -> np.ndarray:
        """Rest vector from ``joint``'s parent to ``joint``."""
        return self.rest[joint] - self.rest[self.parents[joint]]


def fk(skeleton: Skeleton, rotvec: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, 24, 3, 3) and joint positions (T, 24, 3) with the pelvis at ``root`` (T, 3)."""
    rot = axis_angle_to_matrix(np.asarray(rotvec, dtype=np.float64).reshape(-1, 24, 3))
    g_rot, g_pos = forward_kinematics(rot, skeleton.rest, skeleton.parents, skeleton.levels)
    return g_rot, g_pos - skeleton.rest[0] + np.asarray(root, dtype=np.float64).reshape(-1, 1, 3)


@dataclass(frozen=True, eq=False)
class Chain:
    """The part of a skeleton that moves some joints: those joints and all their ancestors, parents
    first, as a small skeleton of its own (``parents`` index into ``joints``).

    Forward kinematics over a chain does exactly the arithmetic of :func:`fk` for its joints (the
    same operations on the same numbers), only fewer of them: a wrist needs 8 joints, not 24.
    """

    joints: np.ndarray  # (C,) skeleton joints, parents before children
    rest: np.ndarray  # (C, 3)
    parents: np.ndarray  # (C,) index within the chain, -1 for the root
    levels: tuple
    below: tuple  # per chain joint: the levels of its descendants, as (joints, parents) index arrays
    moved: tuple  # per chain joint: it and its descendants, the joints a turn of it changes

    @classmethod
    def of(cls, skeleton: Skeleton, joints: Sequence[int]) -> Chain:
        """The chain of ``joints`` (built once per skeleton and joint set: IK asks for the same few)."""
        return _chain_of(skeleton, tuple(int(j) for j in joints))

    @classmethod
    def build(cls, skeleton: Skeleton, joints: Sequence[int]) -> Chain:
        """The chain of ``joints``, made anew (:meth:`of` keeps the chains made)."""
        keep: set[int] = set()
        for j in joints:
            j = int(j)
            while j >= 0 and j not in keep:
                keep.add(j)
                j = int(skeleton.parents[j])
        depth = {j: _depth(skeleton.parents, j) for j in keep}
        order = np.array(sorted(keep, key=lambda j: (depth[j], j)), dtype=np.int64)
        where = {int(j): i for i, j in enumerate(order)}
        parents = np.array([where.get(int(skeleton.parents[j]), -1) for j in order], dtype=np.int64)
        levels = kinematic_levels(parents)
        below = []
        for c in range(len(order)):
            inside = np.zeros(len(order), dtype=bool)
            inside[c] = True
            per_level = []
            for level, pars in levels:  # parents come a level before their children
                hit = inside[pars]
                inside[level[hit]] = True
                if hit.any():
                    per_level.append((level[hit], pars[hit]))
            below.append(tuple(per_level))
        moved = tuple(np.concatenate([[c], *(level for level, _ in per_level)]).astype(np.int64)
                      for c, per_level in enumerate(below))
        return cls(joints=order, rest=skeleton.rest[order], parents=parents, levels=levels, below=tuple(below),
                   moved=moved)

    def index(self, joint: int) -> int:
        """Position of skeleton ``joint`` within the chain (-1 when it is not in the chain)."""
        found = np.flatnonzero(self.joints == joint)
        return int(found[0]) if found.size else -1

    def local(self, rotvec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local rotations (T, C, 3, 3) of the chain's joints from a whole skeleton's ``rotvec`` (T, 24, 3),
        and their world rotations and positions before the root is placed (see :meth:`placed`)."""
        rot = axis_angle_to_matrix(rotvec[:, self.joints])
        return (rot, *forward_kinematics(rot, self.rest, self.parents, self.levels))

    def placed(self, g_pos: np.ndarray, root: np.ndarray) -> np.ndarray:
        """Positions (T, C, 3) with the pelvis at ``root`` (T, 3), as :func:`fk` places them."""
        return g_pos - self.rest[0] + root.reshape(-1, 1, 3)

    def placed_joint(self, g_pos: np.ndarray, root: np.ndarray, c: int) -> np.ndarray:
        """Chain joint ``c``'s positions (T, 3) alone, as :meth:`placed` gives them."""
        return g_pos[:, c] - self.rest[0] + root.reshape(-1, 3)

    def turned(self, c: int, rot_c: np.ndarray, rot: np.ndarray, g_rot: np.ndarray, g_pos: np.ndarray) -> None:
        """Forward kinematics redone, in place, after chain joint ``c``'s local rotation became ``rot_c``
        (B, 3, 3): ``g_rot``/``g_pos`` (B, C, ...) hold the results for the local rotations ``rot``;
        only ``c``'s world rotation and its descendants change, by the same steps :func:`fk` takes."""
        p = self.parents[c]
        g_rot[:, c] = rot_c if p < 0 else g_rot[:, p] @ rot_c
        rest = np.broadcast_to(self.rest, (len(rot), len(self.joints), 3))
        for joints, pars in self.below[c]:
            parent_rot = g_rot[:, pars]
            g_rot[:, joints] = parent_rot @ rot[:, joints]
            offset = rest[:, joints] - rest[:, pars]
            g_pos[:, joints] = np.einsum("bjik,bjk->bji", parent_rot, offset) + g_pos[:, pars]


def joint_positions(skeleton: Skeleton, rotvec: np.ndarray, root: np.ndarray, joints: Sequence[int]) -> np.ndarray:
    """World positions (T, len(joints), 3) of ``joints`` only, as :func:`fk` places them (the same
    arithmetic over the joints' :class:`Chain`): a posture search over thousands of poses needs a few
    joints, not 24."""
    chain = Chain.of(skeleton, joints)
    rotvec = np.asarray(rotvec, dtype=np.float64).reshape(-1, 24, 3)
    _, _, g_pos = chain.local(rotvec)
    placed = chain.placed(g_pos, np.asarray(root, dtype=np.float64).reshape(-1, 3))
    return placed[:, [chain.index(j) for j in joints]]


@lru_cache(maxsize=256)
def _chain_of(skeleton: Skeleton, joints: tuple[int, ...]) -> Chain:
    return Chain.build(skeleton, joints)


def _depth(parents: np.ndarray, joint: int) -> int:
    depth = 0
    while parents[joint] >= 0:
        joint, depth = int(parents[joint]), depth + 1
    return depth


def point_on(g_rot: np.ndarray, g_pos: np.ndarray, joint: int, offset: np.ndarray) -> np.ndarray:
    """World position (T, 3) of a point fixed to ``joint``, ``offset`` from it in the rest frame."""
    return _on(g_rot[:, joint], g_pos[:, joint], offset)


def _on(rotation: np.ndarray, position: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """:func:`point_on` from one joint's world rotations (T, 3, 3) and positions (T, 3)."""
    return position + np.einsum("tij,j->ti", rotation, np.asarray(offset, dtype=np.float64))


def clip_to_limits(skeleton: Skeleton, rotvec: np.ndarray, joints: Sequence[int]) -> np.ndarray:
    """``rotvec`` (T, 24, 3) with the rotation vectors of ``joints`` clipped into their limits."""
    out = rotvec.copy()
    j = np.asarray(joints)
    out[:, j] = np.clip(out[:, j], skeleton.limits[j, :, 0], skeleton.limits[j, :, 1])
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Orthonormal frames (T, 3, 3) with columns u, n (made square to u), u x n."""
    u = _unit(u)
    n = _unit(n - np.sum(n * u, axis=-1, keepdims=True) * u)
    return np.stack([u, n, np.cross(u, n)], axis=-1)


def hinge_angle(upper: np.ndarray, lower: np.ndarray, hinge: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Flexion (T,) about the rest ``hinge`` that makes ``|upper + R(angle) lower|`` equal ``span``.

    The span is clamped to what the bones can make; the solution is the one with positive
    flexion (a limb that starts straight bends forward at the knee, backward at the elbow).
    """
    h = hinge / np.linalg.norm(hinge)
    l_par = np.dot(lower, h) * h
    l_perp = lower - l_par
    a, b, c = np.dot(upper, l_par), np.dot(upper, l_perp), np.dot(upper, np.cross(h, l_perp))
    k = 0.5 * (span**2 - np.dot(upper, upper) - np.dot(lower, lower))
    r = np.hypot(b, c)
    return np.arctan2(c, b) + np.arccos(np.clip((k - a) / r, -1.0, 1.0))


def two_bone(
    parent_rot: np.ndarray,
    root_pos: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    hinge: np.ndarray,
    target: np.ndarray,
    pole: np.ndarray,
    max_flexion: float = np.pi,
) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (T, 3, 3) of a limb's root and mid joints that put its end on ``target``.

    ``parent_rot`` (T, 3, 3) is the world rotation of the root's parent, ``root_pos`` (T, 3) the
    root joint, ``upper``/``lower`` the rest bone vectors (root->mid, mid->end) and ``hinge`` the
    mid joint's rest hinge axis: the mid joint turns about it only, so the limb keeps its rest
    shape (a knee's slight valgus) and the hinge limits hold. ``pole`` (T, 3) is the world
    direction the mid joint should point to (knees forward, elbows out and back). Targets out
    of reach leave the limb pointing at them, as straight (or as bent) as it can be.
    """
    hinge = np.asarray(hinge, dtype=np.float64) / np.linalg.norm(hinge)
    offset = target - root_pos
    span = np.linalg.norm(offset, axis=-1)
    flex = np.clip(hinge_angle(upper, lower, hinge, span), 0.0, max_flexion)
    mid_rot = _about(hinge, flex)
    limb = upper + np.einsum("tij,j->ti", mid_rot, lower)  # root -> end in the root's local frame
    points_to = np.cross(limb, hinge)  # where the mid joint moves when the limb flexes
    world_dir = _unit(offset)
    side = pole - np.sum(pole * world_dir, axis=-1, keepdims=True) * world_dir
    local_pole = np.einsum("tji,tj->ti", parent_rot, side)  # pole in the parent's frame
    fallback = np.linalg.norm(side, axis=-1, keepdims=True) < 1e-6
    local_dir = np.einsum("tji,tj->ti", parent_rot, world_dir)
    local_pole = np.where(fallback, points_to, local_pole)
    local_root = _frame(local_dir, local_pole) @ np.swapaxes(_frame(limb, points_to), -1, -2)
    return local_root, mid_rot


def _about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) by ``angle`` (T,) about one unit ``axis`` (3,)."""
    return axis_angle_to_matrix(np.asarray(angle, dtype=np.float64)[:, None] * axis)


@dataclass(frozen=True, eq=False)
class Effector:
    """A body point to put on a target: ``joint`` + rest-frame ``offset``, targets (T, 3), weight.

    With ``rotation`` (T, 3, 3) the joint's world rotation is pulled towards it as well, by
    ``rotation_weight`` (1 rad of error then weighs like ``sqrt(rotation_weight)`` metres).
    """

    joint: int
    offset: np.ndarray
    target: np.ndarray
    weight: float = 1.0
    rotation: np.ndarray | None = None
    rotation_weight: float = 0.01


def polish(
    skeleton: Skeleton,
    rotvec: np.ndarray,
    root: np.ndarray,
    joints: Sequence[int],
    effectors: Sequence[Effector],
    iterations: int = 8,
    damping: float = 1e-3,
    tolerance: float = 1e-3,
) -> np.ndarray:
    """Levenberg-Marquardt over the rotation vectors of ``joints``, clipped to the joint limits.

    Minimises the weighted squared distances of the effectors to their targets; a step is kept
    only where it lowers that error (otherwise the frame's damping grows tenfold), so the polish
    never makes a frame worse, even for targets out of reach. Only frames whose error exceeds
    ``tolerance`` (metres) are iterated. The Jacobian is taken by finite differences (3 bumped
    poses per joint); forward kinematics runs only over the joints that move the effectors
    (:class:`Chain`), and a bumped joint redoes only itself and what hangs below it.
    """
    rotvec = np.array(rotvec, dtype=np.float64).reshape(-1, 24, 3)
    root = np.asarray(root, dtype=np.float64).reshape(-1, 3)
    joints = list(joints)
    n_params = 3 * len(joints)
    chain = Chain.of(skeleton, [e.joint for e in effectors])
    at = [chain.index(e.joint) for e in effectors]

    def residual_of(g_rot: np.ndarray, g_pos: np.ndarray, frames: np.ndarray) -> np.ndarray:
        res = [np.sqrt(e.weight) * (_on(g_rot[:, c], chain.placed_joint(g_pos, root[frames], c), e.offset) - e.target[frames])
               for e, c in zip(effectors, at)]
        for e, c in zip(effectors, at):
            if e.rotation is not None:  # two columns of the rotation: its axes' directions
                res.append(np.sqrt(e.rotation_weight) * (g_rot[:, c, :, :2] - e.rotation[frames][:, :, :2]).reshape(-1, 6))
        return np.concatenate(res, axis=1)

    def residual(rv: np.ndarray, frames: np.ndarray) -> np.ndarray:
        return residual_of(*chain.local(rv)[1:], frames)

    def bumped_residuals(current: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """Residuals (P, T, R) with parameter k bumped by ``eps`` in row k."""
        if frames.size == 1:  # numpy's einsum rounds a batch of one unlike larger ones: keep it a batch of one
            out = []
            for k in range(n_params):
                bumped = current.copy()
                bumped[:, joints[k // 3], k % 3] += eps
                out.append(residual(bumped, frames))
            return np.stack(out)
        rot, g_rot, g_pos = chain.local(current)
        rows = np.tile(frames, 3)
        tiled_rot, base_rot, base_pos = np.tile(rot, (3, 1, 1, 1)), np.tile(g_rot, (3, 1, 1, 1)), np.tile(g_pos, (3, 1, 1))
        turned_rot, turned_pos = base_rot.copy(), base_pos.copy()
        out = []
        for joint in joints:  # its three axes at once; only the joint and what hangs below it move
            c = chain.index(joint)
            if c >= 0:
                rv = np.repeat(current[None, :, joint], 3, axis=0)
                for axis in range(3):
                    rv[axis, :, axis] += eps
                chain.turned(c, axis_angle_to_matrix(rv.reshape(-1, 3)), tiled_rot, turned_rot, turned_pos)
            out.append(residual_of(turned_rot, turned_pos, rows).reshape(3, frames.size, -1))
            if c >= 0:  # back to the unturned chain for the next joint
                moved = chain.moved[c]
                turned_rot[:, moved], turned_pos[:, moved] = base_rot[:, moved], base_pos[:, moved]
        return np.concatenate(out)

    eps = 1e-5
    frames = np.arange(len(rotvec))
    lam = np.full(len(rotvec), damping)
    r = residual(rotvec, frames)
    n_points = 3 * len(effectors)
    for _ in range(iterations):
        worst = np.sqrt(np.max(np.sum(r[:, :n_points].reshape(len(frames), -1, 3) ** 2, axis=-1), axis=1))
        worst = np.maximum(worst, np.abs(r[:, n_points:]).max(axis=1, initial=0.0))
        keep = worst > tolerance
        frames, r = frames[keep], r[keep]
        if frames.size == 0:
            break
        current = rotvec[frames]
        jac = np.ascontiguousarray(((bumped_residuals(current, frames) - r) / eps).transpose(1, 2, 0))
        lhs = np.swapaxes(jac, 1, 2) @ jac + lam[frames, None, None] * np.eye(n_params)
        step = np.linalg.solve(lhs, -np.einsum("trk,tr->tk", jac, r)[..., None])[..., 0]
        trial = current.copy()
        trial[:, joints] += step.reshape(frames.size, len(joints), 3)
        trial = clip_to_limits(skeleton, trial, joints)
        r_trial = residual(trial, frames)
        better = np.sum(r_trial**2, axis=1) < np.sum(r**2, axis=1)
        rotvec[frames[better]] = trial[better]
        r = np.where(better[:, None], r_trial, r)
        lam[frames] = np.where(better, lam[frames] * 0.3, lam[frames] * 10.0)
    return rotvec


def solve_limb(
    skeleton: Skeleton,
    rotvec: np.ndarray,
    root: np.ndarray,
    limb: Limb,
    target: np.ndarray,
    pole: np.ndarray,
    end_rotation: np.ndarray | None = None,
    end_offset: np.ndarray | None = None,
    iterations: int = 6,
    helpers: Sequence[int] = (),
    rotation_weight: float = 0.01,
    smooth_frames: float = 0.0,
) -> np.ndarray:
    """``rotvec`` (T, 24, 3) with ``limb`` posed so that its end point reaches ``target`` (T, 3).

    The end point is the end joint plus ``end_offset`` (rest frame; e.g. the palm centre from the
    wrist). ``end_rotation`` (T, 3, 3), if given, is the end segment's wanted world rotation (a
    hand flat on a handle, a foot flat on the ground); it is reached as far as the end joint's
    limits allow (the polish weighs 1 rad of it like ``sqrt(rotation_weight)`` metres of
    position). ``helpers`` are joints above the limb the final polish may also turn (a collar,
    to reach a little further). Every joint stays within its anatomical limits.

    Frames are solved independently, so where limits clip differently from one frame to the
    next a solution can jump; with ``smooth_frames`` (a Gaussian's sigma, in frames) the limb's
    rotations are then smoothed in time and polished again from there (a frame the polish turns
    more than 0.15 rad away keeps the smoothed rotations), which keeps neighbouring frames on one
    branch.
    """
    rotvec = np.array(rotvec, dtype=np.float64).reshape(-1, 24, 3)
    root = np.asarray(root, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target, dtype=np.float64).reshape(-1, 3)
    pole = np.broadcast_to(np.asarray(pole, dtype=np.float64), target.shape)
    offset = np.zeros(3) if end_offset is None else np.asarray(end_offset, dtype=np.float64)
    chain = Chain.of(skeleton, (limb.end,))
    _, g_rot, g_pos = chain.local(rotvec)
    if end_rotation is None:
        end_rot_now = g_rot[:, chain.index(limb.end)]
        wrist_target = target - np.einsum("tij,j->ti", end_rot_now, offset)
    else:
        wrist_target = target - np.einsum("tij,j->ti", end_rotation, offset)
    parent = chain.index(skeleton.parents[limb.root])
    local_root, local_mid = two_bone(
        g_rot[:, parent], chain.placed(g_pos, root)[:, chain.index(limb.root)], skeleton.bone(limb.mid),
        skeleton.bone(limb.end), np.asarray(limb.hinge), wrist_target, pole,
    )
    rotvec[:, limb.root] = matrix_to_axis_angle(local_root)
    rotvec[:, limb.mid] = matrix_to_axis_angle(local_mid)
    rotvec = clip_to_limits(skeleton, rotvec, (limb.root, limb.mid))
    if end_rotation is not None:
        _, g_rot, _ = chain.local(rotvec)
        local_end = np.swapaxes(g_rot[:, chain.index(limb.mid)], -1, -2) @ end_rotation
        rotvec[:, limb.end] = matrix_to_axis_angle(local_end)
        rotvec = clip_to_limits(skeleton, rotvec, (limb.end,))
    effector = Effector(limb.end, offset, target, rotation=end_rotation, rotation_weight=rotation_weight)
    joints = (*helpers, limb.root, limb.mid, limb.end)
    rotvec = polish(skeleton, rotvec, root, joints, [effector], iterations=iterations)
    if smooth_frames >= 0.5 and len(rotvec) > 3:
        smoothed = rotvec.copy()
        smoothed[:, list(joints)] = smooth_rotations(rotvec[:, list(joints)], smooth_frames)
        smoothed = clip_to_limits(skeleton, smoothed, joints)
        rotvec = polish(skeleton, smoothed, root, joints, [effector], iterations=max(2, iterations // 2), damping=1e-2)
        # a frame the polish took to another branch keeps the smoothed rotations instead
        turn = np.linalg.norm(rotvec[:, list(joints)] - smoothed[:, list(joints)], axis=-1).max(axis=1)
        rotvec[turn > 0.15] = smoothed[turn > 0.15]
    return rotvec


def smooth_rotations(rotvec: np.ndarray, sigma: float) -> np.ndarray:
    """Rotation vectors (T, K, 3) smoothed in time: unit quaternions kept on one hemisphere from
    frame to frame, Gaussian-filtered (``sigma`` frames), renormalised."""
    from scipy.ndimage import gaussian_filter1d

    q = matrix_to_quaternion(axis_angle_to_matrix(rotvec))
    same = np.sum(q[1:] * q[:-1], axis=-1) >= 0
    sign = np.concatenate([np.ones((1,) + same.shape[1:]), np.cumprod(np.where(same, 1.0, -1.0), axis=0)])
    q = gaussian_filter1d(q * sign[..., None], sigma, axis=0, mode="nearest")
    return quaternion_to_axis_angle(q / np.linalg.norm(q, axis=-1, keepdims=True))


def reach_error(skeleton: Skeleton, rotvec: np.ndarray, root: np.ndarray, effector: Effector) -> np.ndarray:
    """Distance (T,) of an effector from its target."""
    g_rot, g_pos = fk(skeleton, rotvec, root)
    return np.linalg.norm(point_on(g_rot, g_pos, effector.joint, effector.offset) - effector.target, axis=-1)
