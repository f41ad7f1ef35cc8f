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
                   fps: float = 30.0, lean_deg: float = 8.0, expression: np.ndarray | None = None,
                   overrides: tuple[tuple[slice, np.ndarray], ...] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose (T, 3J), betas (T, B), transl (T, 3)) of a person walking on the ground, native frame.

    Built in the y-up ground frame (legs swinging, so one foot at a time leaves the ground, the
    path an arc of 1 m radius from a random heading, the whole body leaning ``lean_deg`` forward so its own
    upright direction is not the ground's), ``overrides`` (slice, values) written into the pose,
    lifted so the lowest vertex touches y = 0, then moved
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
    for where, values in overrides:  # e.g. absolute hand poses: pose correctives couple every joint
        pose[:, where] = values
    betas = np.repeat(rng.normal(0.0, 1.0, (1, model.num_betas)), n_frames, axis=0)
    rest = model.forward(pose, betas, expression=expression).vertices
    lift = -rest[:, :, 1].min(axis=1)
    arc = np.linspace(0.0, 2.0, n_frames)  # a 1 m radius arc of 2 rad, so the path spreads both ways
    along = np.stack([np.sin(arc), np.zeros(n_frames), 1.0 - np.cos(arc)], axis=1)
    start = np.array([rng.uniform(-0.5, 0.5), 0.0, rng.uniform(-0.5, 0.5)])
    transl = start + along @ rot_y(heading).T
    transl[:, 1] = lift
    a, b = ground_to_native[:3, :3], ground_to_native[:3, 3]
    j0 = model.forward(np.zeros_like(pose), betas, expression=expression).joints[:, 0]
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


# ---------------------------------------------------------------------------------------------
# InterCap


def hand_pca(model_file: Path) -> tuple[np.ndarray, np.ndarray]:
    """(components (2, 45, 45), means (2, 45)) straight from a fixture SMPL-H / SMPL-X file."""
    data = np.load(model_file, allow_pickle=True) if model_file.suffix == ".npz" else pickle.loads(model_file.read_bytes())
    comps = np.stack([np.asarray(data[f"hands_components{s}"]) for s in "lr"])
    means = np.stack([np.asarray(data[f"hands_mean{s}"]) for s in "lr"])
    return comps, means


def write_intercap(root: Path, models: Path, rng: np.random.Generator, sequences: dict[tuple[str, str, int], int],
                   layout: str = "split", n_pca: int = 12) -> dict[str, Truth]:
    """An InterCap tree; ``sequences`` maps (subject '01', object '01', segment k) to frame counts.

    ``layout`` ``split``: ``res_1.pkl`` per-frame dicts (batch axis 1) + ``res_2.pkl`` object arrays;
    ``stacked``: one ``res_2.pkl`` with every array stacked over frames (the later release).
    """
    genders = {"01": "male", "02": "male", "03": "female"}
    truths = {}
    (root / "objs").mkdir(parents=True, exist_ok=True)
    for obj_id in sorted({o for _, o, _ in sequences}):
        box_mesh(offset=(0.2 + 0.1 * int(obj_id), -0.1, 0.05)).export(root / "objs" / f"{obj_id}.ply")
    for (sub, obj_id, seg), n in sequences.items():
        gender = genders[sub]
        path = models / "smplx" / f"SMPLX_{gender.upper()}.npz"
        model = load_body_model(path)
        expression = rng.normal(0.0, 0.5, (n, 10)).astype(np.float32).astype(np.float64)
        comps, means = hand_pca(path)
        coeffs = rng.normal(0.0, 1.0, (2, n, n_pca)).astype(np.float32)
        hands = [coeffs[side].astype(np.float64) @ comps[side][:n_pca] + means[side] for side in (0, 1)]
        pose, betas, transl = walking_motion(model, rng, n, CAMERA_TILTED, hands=False, expression=expression,
                                             overrides=((slice(75, 120), hands[0]), (slice(120, 165), hands[1])))
        absolute = pose.copy()
        pose, betas, transl, expression = (a.astype(np.float32) for a in (pose, betas, transl, expression))
        template = trimesh.load(root / "objs" / f"{obj_id}.ply", process=False).vertices
        obj_pose = random_object_poses(rng, transl)
        angles = matrix_to_axis_angle(obj_pose[:, :3, :3]).astype(np.float32)
        ob_trans = obj_pose[:, :3, 3].astype(np.float32)
        frames = [{
            "global_orient": pose[None, i, :3], "body_pose": pose[None, i, 3:66], "jaw_pose": pose[None, i, 66:69],
            "leye_pose": pose[None, i, 69:72], "reye_pose": pose[None, i, 72:75],
            "left_hand_pose": coeffs[0, i][None], "right_hand_pose": coeffs[1, i][None],
            "betas": betas[None, i], "expression": expression[None, i], "transl": transl[None, i],
        } for i in range(n)]
        folder = root / "Res" / sub / obj_id / f"Seg_{seg}"
        if layout == "split":
            dump_pickle(folder / "res_1.pkl", frames)
            dump_pickle(folder / "res_2.pkl", {"ob_pose": angles, "ob_trans": ob_trans})
        else:
            stacked = {k: np.concatenate([f[k] for f in frames]) for k in frames[0]}
            stacked["body_pose"] = stacked["body_pose"].reshape(n, 21, 3)
            dump_pickle(folder / "res_2.pkl", {**stacked, "ob_pose": angles, "ob_trans": ob_trans})
        absolute[:, :75] = pose[:, :75]
        rot = axis_angle_to_matrix(angles.astype(np.float64))
        posed = np.einsum("tij,vj->tvi", rot, template) + ob_trans.astype(np.float64)[:, None]
        up, height = native_ground(CAMERA_TILTED)
        name = {"01": "suitcase1", "02": "skate", "07": "chair1"}[obj_id]
        truths[f"{sub}_{obj_id}_{seg}"] = Truth(
            sub, gender, "smplx", absolute, betas.astype(np.float64), transl.astype(np.float64), up, height,
            np.arange(n) / 30.0, name, None, expression=expression.astype(np.float64), extra={"posed_object": posed})
    return truths
