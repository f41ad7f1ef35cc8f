"""``hoil pretrain`` / ``evaluate`` / ``show`` end to end on tiny data, and their one-line errors."""

import json

import numpy as np
import pytest

from hoil_model.cli import main
from tests.helpers.runs import tiny_recipe, tiny_shards, train_rows

EVAL_KEYS = {"mpjpe_mm", "pck3", "pck5", "per_joint_mm", "wrists_mm", "ankles_mm", "baseline_mpjpe_mm", "baseline_pck3",
             "baseline_pck5", "baseline_centre_mpjpe_mm", "ratio_to_floor", "seg_miou", "contact_f1",
             "keypoint_contact_f1", "frames"}


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in argv])
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One tiny pre-training through the CLI: (run folder, recipe, val shards, captured stdout)."""
    root = tmp_path_factory.mktemp("cli")
    train = tiny_shards(root / "train", n_frames=8, seed=0)
    val = tiny_shards(root / "val", n_frames=6, seed=1)
    recipe = tiny_recipe(root / "tiny.toml", [train], [val], steps=3, eval_every=2)
    out = root / "run"
    with pytest.raises(SystemExit) as exit_info:
        main(["pretrain", "--recipe", str(recipe), "--out", str(out), "--no-progress", "--set", "data.batch_size=2"])
    assert exit_info.value.code == 0
    return out, recipe, val


def test_pretrain_writes_the_run_folder(run):
    out, _, _ = run
    assert (out / "checkpoints" / "last.pt").is_file() and (out / "checkpoints" / "step-3.pt").is_file()
    assert (out / "curves.png").stat().st_size > 10_000
    assert list((out / "tb").glob("events.out.tfevents.*"))
    assert "batch_size = 2" in (out / "recipe.toml").read_text()  # the resolved recipe, with --set applied
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    train = train_rows(out)
    assert [r["step"] for r in train] == [1, 2, 3]
    assert {"lr", "total", "seg", "coord", "samples_per_s", "epoch"} <= set(train[0])
    val = [r for r in rows if r["split"] == "val"]
    assert [r["step"] for r in val] == [2, 3]
    assert {"epoch", "mpjpe_mm", "pck3", "pck5", "baseline_mpjpe_mm", "per_joint_mm"} <= set(val[0])


def test_evaluate_prints_and_writes_json(run, tmp_path, capsys):
    out, _, val = run
    code, stdout, _ = _run(["evaluate", "--checkpoint", out / "checkpoints" / "last.pt", "--data", val,
                            "--json", tmp_path / "e.json"], capsys)
    assert code == 0 and "MPJPE" in stdout and "mean pose in the box frame" in stdout
    result = json.loads((tmp_path / "e.json").read_text())
    assert EVAL_KEYS <= set(result) and result["frames"] == 6
    assert result["mpjpe_mm"] > 0 and result["baseline_mpjpe_mm"] > 0
    assert result["ratio_to_floor"] == pytest.approx(result["mpjpe_mm"] / result["baseline_mpjpe_mm"])


def test_show_writes_a_picture(run, tmp_path, capsys):
    out, _, val = run
    png = tmp_path / "frame.png"
    code, stdout, _ = _run(["show", "--checkpoint", out / "checkpoints" / "last.pt", "--data",
                            val / "shard-00000.zarr", "--frame", 2, "--png", png], capsys)
    assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "MPJPE" in stdout


def test_show_rerun_logs_predicted_beside_true(run, tmp_path, capsys):
    """The .rrd read back with Rerun's reader: per frame, true and predicted skeletons and points by part."""
    pytest.importorskip("rerun", reason="the view extra (pip install 'hoil[view]') is not installed")
    from hoilgen.shards import open_shard, sequence_names
    from tests.helpers.views import rrd_rows

    out, _, val = run
    shard = val / "shard-00000.zarr"
    rrd = tmp_path / "show.rrd"
    code, stdout, _ = _run(["show", "--checkpoint", out / "checkpoints" / "last.pt", "--data", shard,
                            "--frames", "1:5", "--rerun", rrd], capsys)
    assert code == 0 and f"wrote {rrd}: 4 frames, MPJPE" in stdout
    frames = open_shard(shard).frames(1, 5, keys=("sequence", "frame_index", "keypoints", "keypoint_visible"))
    names = [sequence_names(open_shard(shard).attrs)[k] for k in frames["sequence"]]
    timed, _ = rrd_rows(rrd)
    for name in set(names):
        mine = sorted(int(k) for n, k in zip(names, frames["frame_index"]) if n == name)
        for part in ("true/points", "predicted/points", "true/skeleton", "predicted/skeleton", "true/keypoints",
                     "predicted/keypoints", "mpjpe_mm"):
            assert sorted(timed[f"/{name}/{part}"]) == mine, part
    i = 0
    name, k = names[i], int(frames["frame_index"][i])
    visible = frames["keypoint_visible"][i]
    true = np.asarray(timed[f"/{name}/true/keypoints"][k]["Points3D:positions"])
    np.testing.assert_allclose(true, frames["keypoints"][i][visible], atol=1e-4)  # back in the sensor frame
    predicted = np.asarray(timed[f"/{name}/predicted/keypoints"][k]["Points3D:positions"])
    assert predicted.shape == (16, 3) and np.all(np.isfinite(predicted))
    assert len(timed[f"/{name}/true/points"][k]["Points3D:colors"]) == len(
        timed[f"/{name}/predicted/points"][k]["Points3D:positions"])


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--checkpoint", "{tmp}/none.pt", "--data", "{val}"], "checkpoint not found"),
    (["evaluate", "--checkpoint", "{tmp}/junk.pt", "--data", "{val}"], "not a readable hoil checkpoint"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr", "--frame", "99", "--png", "{tmp}/x.png"],
     "--frame 99"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr"], "give one of --png OUT.png and --rerun"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr", "--png", "{tmp}/x.png", "--rerun",
      "{tmp}/x.rrd"], "give one of --png OUT.png and --rerun"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr", "--rerun", "{tmp}/x.rrd", "--frames",
      "2:99"], "--frames 2:99"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr", "--rerun", "{tmp}/x.rrd", "--frames",
      "two"], "--frames 'two'"),
    (["show", "--checkpoint", "{last}", "--data", "{val}/shard-00000.zarr", "--rerun", "{tmp}/no/x.rrd"], "no folder"),
    (["pretrain", "--recipe", "{recipe}", "--out", "{tmp}/r", "--set", "train.speed=3"], "train.speed: unknown key"),
    (["pretrain", "--recipe", "{recipe}", "--out", "{tmp}/r", "--set", "train.lr=fast"],
     "train.lr: expected a number, got a string ('fast')"),
    (["pretrain", "--recipe", "{recipe}", "--out", "{tmp}/r", "--set", "lr"], "expected section.key=value"),
    (["pretrain", "--recipe", "{tmp}/binary.toml", "--out", "{tmp}/r"], "binary.toml: not a TOML text file"),
    (["pretrain", "--recipe", "{tmp}/empty.toml", "--out", "{tmp}/r"], "empty.toml: a recipe must have a [model]"),
    (["pretrain", "--recipe", "{recipe}", "--out", "{out}"], "already holds a run"),
])
def test_bad_input_is_one_line_and_exit_2(run, tmp_path, capsys, argv, message):
    out, recipe, val = run
    (tmp_path / "junk.pt").write_bytes(b"PK\x03\x04 not really a zip")
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    (tmp_path / "empty.toml").write_text("")
    fill = {"tmp": tmp_path, "val": val, "recipe": recipe, "out": out, "last": out / "checkpoints" / "last.pt"}
    code, _, stderr = _run([a.format(**fill) for a in argv], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], stderr


def test_resume_of_a_finished_run_trains_nothing(run, capsys):
    out, recipe, _ = run
    code, stdout, _ = _run(["pretrain", "--recipe", recipe, "--out", out, "--resume", "--no-progress",
                            "--set", "data.batch_size=2"], capsys)
    assert code == 0 and "nothing left to train" in stdout
    assert [r["step"] for r in train_rows(out)] == [1, 2, 3]


def test_a_blown_up_run_stops_with_one_line_and_exit_2(run, tmp_path, capsys):
    _, recipe, _ = run
    code, _, stderr = _run(["pretrain", "--recipe", recipe, "--out", tmp_path / "nan", "--no-progress",
                            "--set", "train.lr=1e30", "--set", "train.steps=4", "--set", "data.val=[]"], capsys)
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert "is nan at step 2; the last good state (step 1) is saved in" in lines[0]
    assert (tmp_path / "nan" / "checkpoints" / "last.pt").is_file()


@pytest.mark.parametrize("kind", ["a folder", "below a file", "a missing folder"])
def test_unwritable_outputs_are_one_error_line_and_leave_nothing(run, tmp_path, capsys, kind):
    """``evaluate --json`` and ``show --png`` to a path that cannot be a file: one line, exit 2, nothing written."""
    out, _, val = run
    (tmp_path / "file").write_text("x")
    bad = {"a folder": tmp_path, "below a file": tmp_path / "file" / "e.json",
           "a missing folder": tmp_path / "nowhere" / "e.png"}[kind]
    before = sorted(tmp_path.rglob("*"))
    for argv in (["evaluate", "--checkpoint", out / "checkpoints" / "last.pt", "--data", val, "--json", bad],
                 ["show", "--checkpoint", out / "checkpoints" / "last.pt", "--data", val / "shard-00000.zarr",
                  "--png", bad]):
        code, _, stderr = _run(argv, capsys)
        if kind == "a missing folder" and argv[0] == "evaluate":  # --json makes its folders
            assert code == 0 and bad.is_file()
            bad.unlink()
            bad.parent.rmdir()
            continue
        assert code == 2 and stderr.startswith("hoil: error:") and stderr.count("\n") == 1, stderr
        assert "Traceback" not in stderr and str(bad) in stderr
    assert sorted(tmp_path.rglob("*")) == before
