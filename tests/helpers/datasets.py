"""Tiny fixture trees in each HOI dataset's release layout, with the truth they were made from.

Every builder writes random parameters of a person walking on a known ground plane, expressed
in the dataset's native frame (a tilted y-down camera for BEHAVE and InterCap, an arbitrary
capture frame for CHAIRS, y-up for HODome, z-up for OMOMO and AMASS), small object meshes, and
returns the truth per sequence: the body parameters as the dataset stores them, the absolute
pose a reader must produce, the native ground (``up``, ``height``: points p on it satisfy
``up . p = height``) and the template-to-native object poses.

The person is posed with the fixture model (random SMPL-format files from
:mod:`tests.helpers.body_files`) so that its lowest foot vertex touches the ground in every
frame: a reader that places the ground right puts the lowest vertex at z = 0.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from hoilgen.body import load_body_model
from hoilgen.body.pose import axis_angle_to_matrix, matrix_to_axis_angle
from tests.helpers.body_files import write_model_dir


@dataclass
class Truth:
    """What a fixture sequence was made from (native frame)."""

    subject: str
    gender: str
    family: str
    pose: np.ndarray  # (T, 3J) absolute pose a reader must yield
    betas: np.ndarray  # (T, B)
    transl: np.ndarray  # (T, 3)
    up: np.ndarray  # native ground normal
    height: float  # native ground offset
    times: np.ndarray
    object: str | None = None
    object_pose: np.ndarray | None = None  # (T, 4, 4) template -> native
    part_poses: np.ndarray | None = None
    expression: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def model_dir(root: Path, family: str, genders: tuple[str, ...], seed: int = 0, **kw) -> Path:
    """Random model files of ``family`` for ``genders`` under ``root`` in the ``smplx`` layout."""
    rng = np.random.default_rng(seed)
    for gender in genders:
        write_model_dir(root, family, gender, rng, **kw)
    return root


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rigid(rot: np.ndarray, trans) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = trans
    return m


# The y-up "ground frame" (ground y = 0, SMPL rest axes) as each native frame sees it.
CAMERA_TILTED = rigid(rot_x(np.deg2rad(12.0)) @ rot_x(np.pi), [0.2, 1.1, 3.5])  # y-down camera, pitched
Y_UP = np.eye(4)
Z_UP = rigid(rot_x(np.pi / 2), [0.0, 0.0, 0.0])  # y-up ground frame -> z-up native
ODD_FRAME = rigid(rot_x(0.3) @ rot_y(0.7) @ rot_x(-1.9), [0.5, -0.2, 1.0])


def walking_motion(model, rng: np.random.Generator, n_frames: int, ground_to_native: np.ndarray, hands: bool = True,
                   fps: float = 30.0, lean_deg: float = 8.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose (T, 3J), betas (T, B), transl (T, 3)) of a person walking on the ground, native frame.

    Built in the y-up ground frame (legs swinging, so one foot at a time leaves the ground, the
    path 1 m/s along a random heading, the whole body leaning ``lean_deg`` forward so its own
    upright direction is not the ground's), lifted so the lowest vertex touches y = 0, then moved
    rigidly into the native frame: ``R' = A R``, ``t' = A (J0 + t) + b - J0``.
    """
    n_joints = model.num_joints
    pose = np.zeros((n_frames, n_joints, 3))
    pose[:, 1:] = rng.normal(0.0, 0.05, (n_frames, n_joints - 1, 3))
    if not hands:
        pose[:, 22:] = 0.0
    phase = np.linspace(0.0, 2.0 * np.pi * max(n_frames / fps, 1.0), n_frames) + rng.uniform(0, np.pi)
    pose[:, 1, 0] += 0.4 * np.sin(phase)
    pose[:, 2, 0] -= 0.4 * np.sin(phase)
    pose[:, 4, 0] += 0.3 * (1 + np.cos(phase))
    pose[:, 5, 0] += 0.3 * (1 - np.cos(phase))
    heading = rng.uniform(-np.pi, np.pi)
    lean = np.deg2rad(lean_deg) * np.array([np.cos(heading), 0.0, -np.sin(heading)])  # forward, about the body's x
    pose[:, 0] = matrix_to_axis_angle(axis_angle_to_matrix(lean) @ axis_angle_to_matrix(np.array([0.0, heading, 0.0])))
    pose = pose.reshape(n_frames, -1)
    betas = np.repeat(rng.normal(0.0, 1.0, (1, model.num_betas)), n_frames, axis=0)
    rest = model.forward(pose, betas).vertices
    lift = -rest[:, :, 1].min(axis=1)
    times = np.arange(n_frames) / fps
    direction = np.array([np.sin(heading), 0.0, np.cos(heading)])
    start = np.array([rng.uniform(-0.5, 0.5), 0.0, rng.uniform(-0.5, 0.5)])
    transl = start + times[:, None] * direction * max(1.0, 1.2 * fps / n_frames)
    transl[:, 1] = lift
    a, b = ground_to_native[:3, :3], ground_to_native[:3, 3]
    j0 = model.rest_joints(betas)[:, 0]
    native_pose = pose.copy()
    native_pose[:, :3] = matrix_to_axis_angle(a @ axis_angle_to_matrix(pose[:, :3]))
    native_transl = (j0 + transl) @ a.T + b - j0
    return native_pose, betas, native_transl


def native_ground(ground_to_native: np.ndarray) -> tuple[np.ndarray, float]:
    up = ground_to_native[:3, :3] @ np.array([0.0, 1.0, 0.0])
    return up, float(up @ ground_to_native[:3, 3])


def random_object_poses(rng: np.random.Generator, transl: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """Template-to-native poses near the body (4x4 per frame), random rotations."""
    n = len(transl)
    rotvec = rng.normal(0.0, 1.0, (n, 3))
    pose = np.zeros((n, 4, 4))
    pose[:, :3, :3] = axis_angle_to_matrix(rotvec)
    if scale is not None:
        pose[:, :3, :3] *= scale[:, None, None]
    pose[:, :3, 3] = transl + rng.normal(0.0, 0.3, (n, 3))
    pose[:, 3, 3] = 1.0
    return pose


def box_mesh(extents=(0.4, 0.3, 0.2), offset=(0.3, 0.1, -0.2), subdivisions: int = 1) -> trimesh.Trimesh:
    """An off-centre box (so centring conventions matter)."""
    mesh = trimesh.creation.box(extents=extents)
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    mesh.apply_translation(offset)
    return mesh


def dump_pickle(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(value, protocol=2))


# ---------------------------------------------------------------------------------------------
# BEHAVE


def write_behave(root: Path, models: Path, rng: np.random.Generator, sequences: dict[str, int], release: str = "frames",
                 objects: tuple[str, ...] = ("boxlarge", "chairwood", "yogaball")) -> dict[str, Truth]:
    """A BEHAVE tree: ``sequences`` maps ids (``Date01_Sub01_boxlarge_hand``) to frame counts.

    ``release`` is ``frames`` (per-frame pkl fits, 1 fps), ``30fps`` (the npz release) or
    ``both``. Sub01-05 are male, Sub06-08 female, as in the release.
    """
    truths = {}
    for name in objects:
        folder = root / "objects" / name
        folder.mkdir(parents=True, exist_ok=True)
        scan = box_mesh(subdivisions=2)
        scan.export(folder / f"{name}.obj")
        simplified = box_mesh(offset=(0.31, 0.09, -0.18))
        simplified.export(folder / f"{name}_f{2500 if 'chair' in name else 1000}.ply")
    for seq_id, n in sequences.items():
        subject = seq_id.split("_")[1]
        gender = "male" if int(subject[3:]) <= 5 else "female"
        obj = seq_id.split("_")[2]
        model = load_body_model(models, gender=gender, family="smplh")
        fps = 30.0 if release != "frames" else 1.0
        pose, betas, transl = walking_motion(model, rng, n, CAMERA_TILTED, fps=fps)
        obj_pose = random_object_poses(rng, transl)
        angles = matrix_to_axis_angle(obj_pose[:, :3, :3])
        up, height = native_ground(CAMERA_TILTED)
        start = 3.0
        times = start + np.arange(n) / fps
        names = [f"t{t:08.3f}" for t in times]
        info = {"config": "calibs/Date01/config", "intrinsic": "calibs/intrinsics", "cat": obj, "gender": gender,
                "empty": None, "kinects": [0, 1, 2, 3], "beta": "betas.pkl"}
        if release in ("frames", "both"):
            seq = root / "sequences" / seq_id
            seq.mkdir(parents=True, exist_ok=True)
            (seq / "info.json").write_text(json.dumps(info))
            for i, frame in enumerate(names):
                dump_pickle(seq / frame / "person" / "fit02" / "person_fit.pkl",
                            {"pose": pose[i].astype(np.float32), "betas": betas[i].astype(np.float32), "trans": transl[i].astype(np.float32)})
                folder_name = "chair" if "chair" in obj else ("sports ball" if "ball" in obj else obj)
                dump_pickle(seq / frame / folder_name / "fit01" / f"{folder_name}_fit.pkl",
                            {"angle": angles[i].astype(np.float32), "trans": obj_pose[i, :3, 3].astype(np.float32)})
            pose, betas, transl = (a.astype(np.float32).astype(np.float64) for a in (pose, betas, transl))
            obj_pose[:, :3, :3] = axis_angle_to_matrix(angles.astype(np.float32).astype(np.float64))
            obj_pose[:, :3, 3] = obj_pose[:, :3, 3].astype(np.float32)
        if release in ("30fps", "both"):
            seq = root / "behave-30fps-params-v1" / seq_id
            seq.mkdir(parents=True, exist_ok=True)
            np.savez(seq / "smpl_fit_all.npz", poses=pose, betas=betas, trans=transl, frame_times=np.array(names), gender=gender)
            np.savez(seq / "object_fit_all.npz", angles=angles, trans=obj_pose[:, :3, 3], frame_times=np.array(names))
            (seq / "info.json").write_text(json.dumps(info))
        truths[seq_id] = Truth(subject, gender, "smplh", pose, betas, transl, up, height, times, obj, obj_pose)
    return truths
