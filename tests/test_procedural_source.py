"""ProceduralSource and MixSource: the Source protocol, determinism, subjects, the mixture's ratios."""

import itertools

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.base import SequenceRef
from hoilgen.sources.procedural.actions import ACTIONS, REQUIRED_SPOTS
from hoilgen.sources.procedural.profiles import MIX_RATIOS, PROFILES
from hoilgen.sources.procedural.source import MixSource, ProceduralSource, mix_pattern
from hoilgen.sources.registry import open_source


@pytest.fixture(scope="module")
def model():
    return load_body_model("open")


def _frames(source, index):
    return list(source.frames(source.ref(index)))


def test_sequences_are_endless_named_and_sized_without_making_motion(model):
    source = ProceduralSource("behave", seed=3, body_model=model)
    refs = list(itertools.islice(source.sequences(), 50))
    assert [r.sequence for r in refs[:2]] == ["behave-p000000", "behave-p000001"]
    assert all(r.dataset == "behave" and r.fps == 30.0 and r.n_frames >= 60 for r in refs)
    assert len({r.n_frames for r in refs}) > 5
    assert not source._subjects  # planning alone calibrated no body and made no motion
    frames = _frames(source, 7)
    assert len(frames) == refs[7].n_frames
    assert [f.frame_index for f in frames] == list(range(len(frames)))
    np.testing.assert_allclose(np.diff([f.timestamp for f in frames]), 1 / 30.0)


def test_frames_are_open_body_smpl_frames_in_the_world(model):
    source = ProceduralSource("road", seed=0, body_model=model)
    frame = _frames(source, 2)[0]
    assert frame.body.family == "smpl" and frame.body.model == "open" and frame.body.pose.shape == (72,)
    assert frame.body.gender in ("male", "female") and frame.body.subject.startswith("road-s")
    np.testing.assert_array_equal(frame.to_world, np.eye(4))
    posed = model.forward(frame.body.pose[None], frame.body.betas[None], frame.body.transl[None]).vertices[0]
    assert -0.03 < posed[:, 2].min() < 0.35  # on (or, riding, above) the ground, never below it


def test_same_seed_same_frames_whatever_the_order(model):
    a = ProceduralSource("hodome", seed=11, body_model=model)
    b = ProceduralSource("hodome", seed=11, body_model=model)
    late_first = _frames(b, 5)
    _frames(b, 1)
    for fa, fb in zip(_frames(a, 5), late_first):
        np.testing.assert_array_equal(fa.body.pose, fb.body.pose)
        np.testing.assert_array_equal(fa.body.transl, fb.body.transl)
        if fa.object is not None:
            np.testing.assert_array_equal(fa.object.pose, fb.object.pose)
    other = ProceduralSource("hodome", seed=12, body_model=model)
    assert a.plan(5) != other.plan(5) or not np.array_equal(_frames(a, 5)[0].body.pose, _frames(other, 5)[0].body.pose)


def test_a_subject_keeps_one_shape_and_the_root_moves_continuously(model):
    source = ProceduralSource("intercap", seed=0, body_model=model)
    frames = _frames(source, 0)
    betas = np.stack([f.body.betas for f in frames])
    assert np.all(betas == betas[0])
    plan = source.plan(0)
    again = next(i for i in range(1, 200) if source.plan(i).subject == plan.subject)
    np.testing.assert_array_equal(_frames(source, again)[0].body.betas, betas[0])
    step = np.linalg.norm(np.diff(np.stack([f.body.transl for f in frames]), axis=0), axis=1)
    assert step.max() * source.fps < 8.0  # m/s: no jumps


def test_templates_come_from_the_profile_and_bad_names_are_user_errors(model):
    source = ProceduralSource("behave", seed=0, body_model=model)
    assert source.template("yogaball").name == "yogaball"
    with pytest.raises(UserError, match="no object"):
        source.template("sofa")
    with pytest.raises(UserError, match="not one of"):
        list(source.frames(SequenceRef("behave", "chairs-p000001", 10, 30.0)))
    with pytest.raises(UserError, match="unknown procedural profile"):
        ProceduralSource("nosuch")


def test_every_activity_names_an_action_whose_spots_its_objects_have():
    for profile in PROFILES.values():
        for activity in profile.activities:
            assert activity.action in ACTIONS
            for name in activity.objects[:3]:
                spots = set(profile.objects[name]().spots)
                if "top" in spots:
                    spots.add("seat")  # a box or ball top is sat on
                assert set(REQUIRED_SPOTS[activity.action]) <= spots, (profile.name, activity.action, name)


def test_pushed_objects_are_high_enough_to_push_while_walking_and_lifted_ones_to_grip():
    from hoilgen.sources.procedural.manipulation import LIFT_MIN_GRIP, PUSH_MIN_HEIGHT

    for profile in PROFILES.values():
        for activity in profile.activities:
            if activity.action in ("push", "pull"):
                for name in activity.objects[:4]:
                    spots = profile.objects[name]().spots
                    assert min(spots["push_left"].position[2], spots["push_right"].position[2]) >= PUSH_MIN_HEIGHT, name
            if activity.action == "lift":
                for name in activity.objects:
                    spots = profile.objects[name]().spots
                    assert min(spots["grip_left"].position[2], spots["grip_right"].position[2]) >= LIFT_MIN_GRIP, name


def test_profiles_carry_their_datasets_character():
    assert PROFILES["behave"].fps == 30 and PROFILES["hodome"].fps == 60 and PROFILES["road"].fps == 10
    assert len(PROFILES["behave"].subjects) == 8 and PROFILES["behave"].subjects.count("female") == 3
    assert len(PROFILES["chairs"].subjects) == 46 and len(PROFILES["chairs"].objects) == 81
    assert len(PROFILES["hodome"].objects) == 23 and len(PROFILES["omomo"].objects) == 15
    assert len(PROFILES["intercap"].objects) == 10
    assert {"ride_bicycle", "ride_scooter", "umbrella", "push_cart", "drag", "carry_side"} <= set(PROFILES["road"].actions)
    assert PROFILES["chairs"].objects["chair005"]().template.part_names[4] == "chair_seat"


def test_mix_pattern_follows_the_ratios_smoothly():
    pattern = mix_pattern(MIX_RATIOS)
    assert len(pattern) == 73
    assert {name: pattern.count(name) for name in MIX_RATIOS} == dict(MIX_RATIOS)
    first = pattern[:10]
    assert first.count("chairs") >= 4 and first.count("hodome") >= 3  # interleaved, not in blocks


def test_mix_source_interleaves_profiles_and_prefixes_templates(model):
    mix = MixSource(seed=0, body_model=model)
    assert mix.fps == 30.0 and mix.sources["hodome"].fps == 30.0  # one rate for every shard of the mixture
    refs = list(itertools.islice(mix.sequences(), 146))
    counts = {name: sum(r.dataset == name for r in refs) for name in MIX_RATIOS}
    assert counts == {name: 2 * ratio for name, ratio in MIX_RATIOS.items()}
    chairs = [r.sequence for r in refs if r.dataset == "chairs"]
    assert chairs[:3] == ["chairs-p000000", "chairs-p000001", "chairs-p000002"]
    ref = next(r for r in refs if r.dataset == "behave")
    frame = next(iter(mix.frames(ref)))
    assert frame.object.template.startswith("behave/")
    assert mix.template(frame.object.template).name == frame.object.template
    with pytest.raises(UserError):
        mix.template("road/bicycle")


def test_registry_serves_procedural_sources_without_root():
    assert isinstance(open_source("road"), ProceduralSource)
    assert isinstance(open_source("chairs", seed=4), ProceduralSource)
    assert isinstance(open_source("mix"), MixSource)
    with pytest.raises(UserError, match="procedural only"):
        open_source("mix", root="/tmp")
    with pytest.raises(UserError, match="procedural behave source has none"):
        open_source("behave", frames_per_sequence=3)
