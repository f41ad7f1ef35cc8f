"""Recipes: the shipped files load and build; every mistake names its key; ``hoil info`` reports sizes."""

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

import hoil_model
from hoil_model.recipe import Recipe, dump_toml, load_recipe, parse_recipe, recipe_table
from hoilgen.errors import UserError
from tests.helpers.point_batches import make_batch

RECIPES = Path(__file__).resolve().parents[1] / "recipes"


def test_cpu_recipe_builds_a_model_that_trains_one_step():
    recipe = hoil_model.load_recipe(RECIPES / "pretrain_cpu.toml")
    assert isinstance(recipe, Recipe) and recipe.in_channels == 3
    model = hoil_model.build_model(recipe).train()
    batch = make_batch(np.random.default_rng(0), [300, 900])
    terms = model.losses(model(batch), batch)
    terms["total"].backward()
    assert torch.isfinite(terms["total"])
    assert model.parameter_counts()["total"] < 10_000_000


def test_paper_recipe_is_the_papers_configuration():
    recipe = load_recipe(RECIPES / "pretrain_paper.toml")
    b = recipe.model.backbone
    assert b.enc_depths == (2, 2, 2, 6, 2) and b.enc_channels == (32, 64, 128, 256, 512)
    assert b.enc_heads == (2, 4, 8, 16, 32) and b.enc_patch_size == (1024,) * 5
    assert b.dec_depths == (2, 2, 2, 2) and b.dec_channels == (64, 64, 128, 256) and b.dec_heads == (4, 4, 8, 16)
    assert b.drop_path == 0.3
    assert recipe.model.heads.feature_dim == 256 and recipe.model.heads.num_keypoints == 16
    assert recipe.data.batch_size == 64 and recipe.data.ratios == (1, 40, 30, 1, 1)
    loss = recipe.loss
    assert (loss.seg, loss.contact, loss.coord, loss.keypoint_contact, loss.hoicl, loss.cppool) == (1, 1, 0.5, 0.02, 1, 1)
    assert (loss.hoicl_hmlc, loss.hoicl_tsc, loss.hoicl_fir, loss.hoicl_hoc, loss.temperature) == (0.05, 0.05, 1, 1, 0.07)
    weights = recipe.model.cppool.part_weights
    assert [c for c, w in enumerate(weights) if w == 2.0] == [7, 8, 10, 11, 20, 21, 22, 23]


def test_empty_recipe_takes_the_defaults():
    recipe = parse_recipe({})
    assert recipe.model.backbone.enc_channels == (32, 64, 128, 256, 512) and recipe.in_channels == 3


def test_intensity_feature_adds_an_input_channel():
    assert parse_recipe({"data": {"features": ["coord", "intensity"]}}).in_channels == 4


@pytest.mark.parametrize(
    "table, message",
    [
        ({"optim": {"lr": 1e-3}}, "optim: unknown section"),
        ({"model": {"backbone": {"depth": 3}}}, "model.backbone.depth: unknown key"),
        ({"model": {"backbone": {"enc_depths": "2"}}}, "model.backbone.enc_depths: expected an array"),
        ({"model": {"backbone": {"enc_depths": [1.5, 1, 1, 1, 1]}}}, r"model.backbone.enc_depths\[0\]: expected an integer"),
        ({"model": {"backbone": {"drop_path": "high"}}}, "model.backbone.drop_path: expected a number"),
        ({"model": {"backbone": {"shuffle_orders": 1}}}, "model.backbone.shuffle_orders: expected true or false"),
        ({"model": {"backbone": "small"}}, "model.backbone: expected a table"),
        ({"model": {"cppool": {"mode": "mean"}}}, "model.cppool.mode: expected one of 'cppool', 'max'"),
        ({"model": {"backbone": {"enc_heads": [3, 4, 8, 16, 32]}}}, "model.backbone.enc_heads: 3 heads do not divide 32"),
        ({"model": {"heads": {"num_classes": 20}}}, "model.cppool.part_weights: expected 20 weights"),
        ({"data": {"batch_size": 0}}, "data.batch_size"),
        ({"data": {"featurez": ["coord"]}}, "data.featurez: unknown key"),
        ({"loss": {"seg": -1.0}}, "loss.seg"),
        ({"loss": {"hoicl": True}}, "loss.hoicl: expected a number"),
    ],
)
def test_mistakes_raise_user_errors_naming_the_key(table, message):
    with pytest.raises(UserError, match=message):
        parse_recipe(table)


def test_file_problems_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="recipe not found"):
        load_recipe(tmp_path / "missing.toml")
    with pytest.raises(UserError, match="directory"):
        load_recipe(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text("[model\nx = 1\n")
    with pytest.raises(UserError, match="not valid TOML"):
        load_recipe(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[model.backbone]\nenc_depths = 3\n")
    with pytest.raises(UserError, match=r"wrong.toml: model.backbone.enc_depths: expected an array"):
        load_recipe(wrong)


def _hoil(*args: str) -> subprocess.CompletedProcess:
    code = f"import hoil_model.cli as c; c.main({list(args)!r})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=RECIPES.parent)


TINY_RECIPE = """
[model.backbone]
enc_depths = [1, 1]
enc_channels = [8, 16]
enc_heads = [1, 2]
enc_patch_size = [32, 32]
dec_depths = [1]
dec_channels = [8]
dec_heads = [1]
dec_patch_size = [32]
[model.heads]
feature_dim = 16
embed_dim = 8
[data]
features = ["coord", "intensity"]
[loss]
hoicl = 0.0
"""


def test_hoil_info_prints_parameters_per_component(tmp_path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY_RECIPE)
    proc = _hoil("info", str(recipe))
    assert proc.returncode == 0, proc.stderr
    assert "coord, intensity (4 channels)" in proc.stdout
    lines = {line.split()[0]: line.split()[1] for line in proc.stdout.splitlines()[4:]}
    assert {"ptv3.encoder", "cppool", "keypoint_decoder", "point_heads", "total"} <= set(lines)
    parts = sum(int(v.replace(",", "")) for k, v in lines.items() if k != "total")
    assert parts == int(lines["total"].replace(",", ""))
    expected = hoil_model.build_model(load_recipe(recipe)).parameter_counts()["total"]
    assert int(lines["total"].replace(",", "")) == expected


def test_hoil_info_reports_a_bad_recipe_in_one_line(tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text("[model.backbone]\nenc_depthz = [1]\n")
    proc = _hoil("info", str(bad))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "model.backbone.enc_depthz: unknown key" in proc.stderr


def test_recipe_files_without_a_model_section_and_binary_files_are_refused(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing here\n")
    with pytest.raises(UserError, match=r"empty.toml: a recipe must have a \[model\] section \(found nothing\)"):
        load_recipe(empty)
    data_only = tmp_path / "data_only.toml"
    data_only.write_text("[data]\nbatch_size = 4\n")
    with pytest.raises(UserError, match=r"found \[data\]"):
        load_recipe(data_only)
    binary = tmp_path / "model.pt"
    binary.write_bytes(b"PK\x03\x04\xff\xfe\x00\x01" * 64)
    with pytest.raises(UserError, match=r"model.pt: not a TOML text file \(not UTF-8 at byte 4\)"):
        load_recipe(binary)


def test_set_overrides_get_the_recipes_own_checks():
    path = RECIPES / "pretrain_cpu.toml"
    recipe = load_recipe(path, ["data.batch_size=8", "train.lr=1e-3", "train.schedule=onecycle",
                                'data.train=["a", "b"]', "model.backbone.drop_path=0"])
    assert recipe.data.batch_size == 8 and recipe.train.lr == 1e-3 and recipe.train.schedule == "onecycle"
    assert recipe.data.train == ("a", "b") and recipe.model.backbone.drop_path == 0.0
    for item, message in (("train.lr=fast", r"train.lr: expected a number, got a string \('fast'\)"),
                          ("data.batch_size=2.5", "data.batch_size: expected an integer"),
                          ("train.nope=1", "train.nope: unknown key"),
                          ("data.batch_size.x=1", "data.batch_size is a value, not a section"),
                          ("train.schedule=linear", "train.schedule: expected one of 'cosine', 'onecycle', 'constant'")):
        with pytest.raises(UserError, match=message):
            load_recipe(path, [item])


def test_recipe_round_trips_through_its_toml_dump():
    for name in ("pretrain_cpu.toml", "pretrain_paper.toml"):
        recipe = load_recipe(RECIPES / name)
        assert parse_recipe(tomllib.loads(dump_toml(recipe_table(recipe)))) == recipe


def test_shipped_recipes_have_a_train_section():
    cpu, paper = load_recipe(RECIPES / "pretrain_cpu.toml"), load_recipe(RECIPES / "pretrain_paper.toml")
    assert cpu.train.steps > 0 and cpu.data.train and cpu.data.val
    t = paper.train
    assert (t.epochs, t.lr, t.schedule, t.amp, t.device) == (50, 3e-4, "cosine", "bf16", "auto")
    assert paper.data.batch_size == 64 and paper.data.grid_size == 0.01
