"""hoilgen.body.lbs against a plain per-frame, per-joint reference written from the SMPL equations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hoilgen.body import lbs as L
from tests.helpers.body_files import family_parents, random_model


def _reference(arrays, coeffs, rotvecs):
    """SMPL LBS for one frame, spelled out: blend, regress, correct, chain 4x4s, skin."""
    v_template, dirs = arrays["v_template"], arrays["shapedirs"]
    v_shaped = v_template + np.einsum("vck,k->vc", dirs[:, :, : len(coeffs)], coeffs)
    joints = arrays["J_regressor"] @ v_shaped
    parents = family_parents(arrays["family"])
    rot = Rotation.from_rotvec(rotvecs).as_matrix()
    feat = np.concatenate([(rot[j] - np.eye(3)).ravel() for j in range(1, len(parents))])
    v_posed = v_shaped + np.einsum("vcp,p->vc", arrays["posedirs"], feat)
    world = []
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = rot[j]
        local[:3, 3] = joints[j] - (joints[p] if p >= 0 else 0)
        world.append(local if p < 0 else world[p] @ local)
    rel = []
    for j in range(len(parents)):
        undo = np.eye(4)
        undo[:3, 3] = -joints[j]
        rel.append(world[j] @ undo)
    out = np.zeros_like(v_posed)
    for i, v in enumerate(v_posed):
        T = sum(arrays["weights"][i, j] * rel[j] for j in range(len(parents)))
        out[i] = (T @ np.append(v, 1.0))[:3]
    return out, np.stack([w[:3, 3] for w in world])


@pytest.mark.parametrize("family", ["smpl", "smplh", "smplx"])
def test_lbs_matches_the_reference(family):
    rng = np.random.default_rng(10)
    arrays = dict(random_model(family, rng), family=family)
    n_joints = len(family_parents(family))
    rotvecs = rng.normal(0, 0.6, (2, n_joints, 3))
    coeffs = rng.normal(0, 1.0, (2, 7))
    verts, joints = L.lbs_arrays(
        arrays["v_template"], arrays["shapedirs"], arrays["posedirs"], arrays["J_regressor"],
        arrays["weights"], family_parents(family), coeffs, Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_matrix().reshape(2, -1, 3, 3),
    )
    for b in range(2):
        ref_v, ref_j = _reference(arrays, coeffs[b], rotvecs[b])
        np.testing.assert_allclose(verts[b], ref_v, atol=1e-12)
        np.testing.assert_allclose(joints[b], ref_j, atol=1e-12)


def test_prepare_precomputes_pose_independent_parts_and_drops_zero_correctives():
    rng = np.random.default_rng(11)
    arrays = random_model("smpl", rng, posedirs=False)
    n = len(arrays["v_template"])
    prepared = L.prepare(arrays["v_template"], arrays["shapedirs"], arrays["posedirs"], arrays["J_regressor"],
                         arrays["weights"], family_parents("smpl"))
    assert prepared.posedirs is None
    np.testing.assert_allclose(prepared.joint_template, arrays["J_regressor"] @ arrays["v_template"])
    beta = np.zeros((1, 10))
    beta[0, 3] = 1.0
    shaped = arrays["v_template"] + arrays["shapedirs"] @ beta[0]
    np.testing.assert_allclose(L.rest_joints(prepared, beta)[0], arrays["J_regressor"] @ shaped, atol=1e-14)
    np.testing.assert_array_equal(prepared.shapedirs[3].reshape(3, n).T, arrays["shapedirs"][:, :, 3])
    np.testing.assert_array_equal(prepared.template.T, arrays["v_template"])
    with_dirs = L.prepare(arrays["v_template"], arrays["shapedirs"], rng.normal(0, 1e-3, (n, 3, 207)),
                          arrays["J_regressor"], arrays["weights"], family_parents("smpl"))
    assert with_dirs.posedirs.shape == (207, 3 * n)


def test_zero_pose_and_zero_betas_give_the_template_and_fewer_coefficients_mean_zeros():
    rng = np.random.default_rng(12)
    a = random_model("smpl", rng)
    prepared = L.prepare(a["v_template"], a["shapedirs"], a["posedirs"], a["J_regressor"], a["weights"], family_parents("smpl"))
    eye = np.broadcast_to(np.eye(3), (3, 24, 3, 3))
    verts, joints = L.lbs(prepared, np.zeros((3, 0)), eye)
    np.testing.assert_allclose(verts, np.broadcast_to(a["v_template"], verts.shape), atol=1e-14)
    np.testing.assert_allclose(joints[0], a["J_regressor"] @ a["v_template"], atol=1e-14)
    rot = Rotation.random(24, random_state=1).as_matrix()[None]
    short = L.lbs(prepared, np.array([[0.5, -1.0]]), rot)[0]
    padded = L.lbs(prepared, np.array([[0.5, -1.0] + [0.0] * 8]), rot)[0]
    np.testing.assert_allclose(short, padded, atol=1e-14)


@pytest.mark.parametrize("posedirs", [False, True])
def test_a_frames_result_does_not_depend_on_its_batch(posedirs):
    rng = np.random.default_rng(15)
    a = random_model("smpl", rng, posedirs=posedirs)
    prepared = L.prepare(a["v_template"], a["shapedirs"], a["posedirs"], a["J_regressor"], a["weights"], family_parents("smpl"))
    rot = Rotation.from_rotvec(rng.normal(0, 0.5, (7 * 24, 3))).as_matrix().reshape(7, 24, 3, 3)
    coeffs = rng.normal(size=(7, 10))
    batch_v, batch_j = L.lbs(prepared, coeffs, rot)
    for b in (0, 3, 6):
        one_v, one_j = L.lbs(prepared, coeffs[b : b + 1], rot[b : b + 1])
        assert one_v.tobytes() == batch_v[b : b + 1].tobytes() and one_j.tobytes() == batch_j[b : b + 1].tobytes()


def test_float32_prepared_arrays_stay_close_to_float64():
    rng = np.random.default_rng(13)
    a = random_model("smplh", rng)
    args = (a["v_template"], a["shapedirs"], a["posedirs"], a["J_regressor"], a["weights"], family_parents("smplh"))
    rot = Rotation.from_rotvec(rng.normal(0, 0.5, (4 * 52, 3))).as_matrix().reshape(4, 52, 3, 3)
    coeffs = rng.normal(size=(4, 10))
    v64, _ = L.lbs(L.prepare(*args), coeffs, rot)
    v32, j32 = L.lbs(L.prepare(*args, dtype=np.float32), coeffs, rot)
    assert v32.dtype == np.float32 and j32.dtype == np.float32
    np.testing.assert_allclose(v32, v64, atol=2e-6)


def test_skin_frame_with_one_joint_is_that_joints_rigid_transform():
    rng = np.random.default_rng(14)
    verts = rng.normal(size=(50, 3))
    R = Rotation.random(random_state=2).as_matrix()
    t = np.array([0.1, -0.2, 0.3])
    transforms = np.concatenate([R, t[:, None]], axis=1)[None]
    out = L.skin_frame(np.ascontiguousarray(verts.T), np.ones((1, 50)), transforms)
    np.testing.assert_allclose(out.T, verts @ R.T + t, atol=1e-14)
