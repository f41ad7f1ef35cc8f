"""hoilgen.body.model: the BodyModel against the ``smplx`` package on the same files, parts, inputs."""

import numpy as np
import pytest

from hoilgen.body import BodyModel, hand_pose_from_pca, load_body_model
from hoilgen.body.model import face_parts_from_vertex_parts, vertex_parts_from_weights
from hoilgen.errors import UserError
from tests.helpers.body_files import smplx_reference, write_model_file

torch = pytest.importorskip("torch")
B = 3
TOL = 1e-5  # metres; observed differences are ~1e-7 (smplx rounds model arrays through float32)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    rng = np.random.default_rng(20)
    return {
        ("smpl", "pkl"): write_model_file(root / "SMPL_NEUTRAL.pkl", "smpl", rng),
        ("smplh", "pkl"): write_model_file(root / "SMPLH_MALE.pkl", "smplh", rng),
        ("smplh", "npz"): write_model_file(root / "SMPLH_FEMALE.npz", "smplh", rng),
        ("smplx", "npz"): write_model_file(root / "SMPLX_NEUTRAL.npz", "smplx", rng),
    }


def _t(a):
    return torch.tensor(a, dtype=torch.float64)


def _smplx_inputs(family, pose, betas, transl, lpca=None, rpca=None, expression=None):
    kw = dict(betas=_t(betas), global_orient=_t(pose[:, :3]), transl=_t(transl), body_pose=_t(pose[:, 3:66]))
    if family == "smpl":
        kw["body_pose"] = _t(pose[:, 3:72])
        return kw
    hands = (slice(66, 111), slice(111, 156)) if family == "smplh" else (slice(75, 120), slice(120, 165))
    kw["left_hand_pose"] = _t(pose[:, hands[0]] if lpca is None else lpca)
    kw["right_hand_pose"] = _t(pose[:, hands[1]] if rpca is None else rpca)
    if family == "smplx":
        kw.update(jaw_pose=_t(pose[:, 66:69]), leye_pose=_t(pose[:, 69:72]), reye_pose=_t(pose[:, 72:75]),
                  expression=_t(expression))
    return kw


CASES = [
    ("smpl", "pkl", False, True),
    ("smplh", "pkl", False, True), ("smplh", "pkl", False, False),
    ("smplh", "pkl", True, True), ("smplh", "pkl", True, False),
    ("smplh", "npz", False, False), ("smplh", "npz", True, True),
    ("smplx", "npz", False, True), ("smplx", "npz", False, False),
    ("smplx", "npz", True, True), ("smplx", "npz", True, False),
]


@pytest.mark.parametrize("family,fmt,use_pca,flat", CASES)
def test_matches_smplx_package(files, family, fmt, use_pca, flat):
    path = files[(family, fmt)]
    model = load_body_model(path)
    assert model.family == family
    rng = np.random.default_rng(hash((family, fmt, use_pca, flat)) % 2**32)
    pose = rng.normal(0, 0.6, (B, model.pose_size))
    betas = rng.normal(0, 1.0, (B, 10))
    transl = rng.normal(0, 1.0, (B, 3))
    n_pca = 9
    lpca = rng.normal(0, 1.0, (B, n_pca)) if use_pca else None
    rpca = rng.normal(0, 1.0, (B, n_pca)) if use_pca else None
    expression = rng.normal(0, 1.0, (B, 10)) if family == "smplx" else None
    ref_model = smplx_reference(path, family, B, use_pca=use_pca, num_pca_comps=n_pca, flat_hand_mean=flat)
    with torch.no_grad():
        ref = ref_model(**_smplx_inputs(family, pose, betas, transl, lpca, rpca, expression))
    out = model.forward(pose, betas, transl, left_hand_pca=lpca, right_hand_pca=rpca, flat_hand_mean=flat,
                        expression=expression)
    ref_joints = ref.joints.numpy()[:, : model.num_joints]
    np.testing.assert_allclose(out.vertices, ref.vertices.numpy(), atol=TOL, rtol=0)
    np.testing.assert_allclose(out.joints, ref_joints, atol=TOL, rtol=0)
    np.testing.assert_allclose(out.joints24, ref_joints[:, model.joints24_index], atol=TOL, rtol=0)
    # the absolute pose reproduces the same bodies with the defaults (what Frame stores)
    absolute = model.absolute_pose(pose, left_hand_pca=lpca, right_hand_pca=rpca, flat_hand_mean=flat)
    again = model.forward(absolute, betas, transl, expression=expression)
    np.testing.assert_allclose(again.vertices, out.vertices, atol=1e-12)


def test_hand_mean_and_pca_move_only_the_hands(tmp_path):
    # without pose correctives (which couple every joint to every vertex) only hands may move
    path = write_model_file(tmp_path / "SMPLH_MALE.pkl", "smplh", np.random.default_rng(21), posedirs=False)
    model = load_body_model(path)
    pose = np.zeros((1, 156))
    flat = model.forward(pose).vertices
    meaned = model.forward(pose, flat_hand_mean=False).vertices
    hand = np.isin(model.vertex_parts, [22, 23])
    assert np.abs(meaned - flat)[0, hand].max() > 1e-3
    weights = model._data.weights
    body_only = weights[:, 22:].sum(axis=1) == 0
    assert body_only.sum() > 100
    np.testing.assert_allclose(meaned[0, body_only], flat[0, body_only], atol=1e-15)
    coeffs = np.array([[0.5, -0.3]])
    absolute = model.absolute_pose(pose, left_hand_pca=coeffs)
    np.testing.assert_allclose(absolute[0, 66:111], hand_pose_from_pca(coeffs, model._data.hands_components[0])[0])
    assert not absolute[0, 111:].any()


def test_joints24_follow_the_index_fingers(files):
    model = load_body_model(files[("smplx", "npz")])
    out = model.forward(np.random.default_rng(1).normal(0, 0.4, (2, 165)))
    np.testing.assert_array_equal(out.joints24[:, :22], out.joints[:, :22])
    np.testing.assert_array_equal(out.joints24[:, 22], out.joints[:, 25])
    np.testing.assert_array_equal(out.joints24[:, 23], out.joints[:, 40])


def test_attributes(files):
    model = load_body_model(files[("smplh", "npz")], gender="female")
    assert (model.family, model.gender, model.num_joints, model.pose_size) == ("smplh", "female", 52, 156)
    assert model.num_betas == 10 and model.num_expression == 0 and model.num_hand_components == 45
    assert model.faces.dtype == np.int64 and model.faces.shape[1] == 3
    assert model.vertex_parts.shape == (model.num_vertices,) and model.vertex_parts.max() <= 23
    assert model.face_parts.shape == (len(model.faces),)
    assert model.parents[0] == -1 and "non-commercial" in model.licence
    with pytest.raises(ValueError):
        model.faces[0, 0] = 5  # read-only
    info = model.summary()
    assert info["family"] == "smplh" and info["joints"] == "52" and info["hand PCA"] == "45 components per hand"


def test_vertex_parts_fold_fingers_into_hands_and_face_jaw_eyes_into_head():
    weights = np.zeros((5, 55))
    for v, j in enumerate([3, 23, 30, 44, 21]):
        weights[v, j] = 1.0
    assert list(vertex_parts_from_weights(weights, "smplx")) == [3, 15, 22, 23, 21]
    weights52 = np.zeros((2, 52))
    weights52[0, 36], weights52[1, 51] = 1.0, 1.0
    assert list(vertex_parts_from_weights(weights52, "smplh")) == [22, 23]


def test_face_parts_take_the_majority_else_the_lowest_part():
    vertex_parts = np.array([5, 5, 7, 2, 9, 4])
    faces = np.array([[0, 1, 2], [2, 0, 1], [2, 3, 3], [3, 4, 5], [4, 2, 5]])
    assert list(face_parts_from_vertex_parts(faces, vertex_parts)) == [5, 5, 2, 2, 4]


def test_input_checks(files):
    model = load_body_model(files[("smpl", "pkl")])
    with pytest.raises(UserError, match="needs 72 values"):
        model.forward(np.zeros((2, 66)))
    with pytest.raises(UserError, match="at most 10"):
        model.forward(np.zeros(72), np.zeros(11))
    with pytest.raises(UserError, match="no hand PCA"):
        model.forward(np.zeros(72), left_hand_pca=np.zeros(3))
    with pytest.raises(UserError, match="no expression"):
        model.forward(np.zeros(72), expression=np.zeros(3))
    with pytest.raises(UserError, match="rows"):
        model.forward(np.zeros((3, 72)), np.zeros((2, 10)))
    with pytest.raises(UserError, match="float32 or float64"):
        model.forward(np.zeros(72), dtype=np.int32)
    smplx_model = load_body_model(files[("smplx", "npz")])
    with pytest.raises(UserError, match="at most 45"):
        smplx_model.forward(np.zeros(165), left_hand_pca=np.zeros(46))


def test_dtype_follows_the_pose_and_betas_broadcast(files):
    model = load_body_model(files[("smpl", "pkl")])
    rng = np.random.default_rng(3)
    pose = rng.normal(0, 0.5, (4, 72))
    betas = rng.normal(size=(1, 5))
    out64 = model.forward(pose, betas, np.array([1.0, 2.0, 3.0]))
    out32 = model.forward(pose.astype(np.float32), betas)
    assert out64.vertices.dtype == np.float64 and out32.vertices.dtype == np.float32
    np.testing.assert_allclose(out32.vertices + np.array([1.0, 2.0, 3.0]), out64.vertices, atol=1e-5)
    single = model.forward(pose[2], betas[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(single.vertices[0], out64.vertices[2], atol=1e-12)
    assert model.forward(pose, dtype=np.float32).joints.dtype == np.float32


def test_rest_joints_match_the_zero_pose(files):
    model = load_body_model(files[("smplh", "npz")])
    betas = np.random.default_rng(4).normal(size=(2, 10))
    np.testing.assert_allclose(model.rest_joints(betas), model.forward(np.zeros((2, 156)), betas).joints, atol=1e-12)


def test_forward_is_deterministic_and_does_not_mutate_inputs(files):
    model = load_body_model(files[("smplx", "npz")])
    rng = np.random.default_rng(5)
    pose, betas = rng.normal(0, 0.5, (2, 165)), rng.normal(size=(2, 10))
    pose_copy = pose.copy()
    pca, expression = rng.normal(size=(2, 6)), rng.normal(size=(2, 10))
    a = model.forward(pose, betas, flat_hand_mean=False, left_hand_pca=pca, expression=expression)
    b = model.forward(pose, betas, flat_hand_mean=False, left_hand_pca=pca, expression=expression)
    np.testing.assert_array_equal(pose, pose_copy)
    assert a.vertices.tobytes() == b.vertices.tobytes()
    # a frame's bytes do not depend on the batch it is posed in
    one = model.forward(pose[1:], betas[1:], flat_hand_mean=False, left_hand_pca=pca[1:], expression=expression[1:])
    assert one.vertices.tobytes() == a.vertices[1:].tobytes() and one.joints.tobytes() == a.joints[1:].tobytes()


def test_body_model_can_be_built_from_checked_data(files):
    from hoilgen.body.loading import load_model_data

    model = BodyModel(load_model_data(files[("smpl", "pkl")]))
    assert model.num_joints == 24
