"""``hoilgen body info | preview | export``: output, files, and one-line errors with exit status 2."""

import numpy as np
import pytest

from hoilgen.body import loading
from hoilgen.cli import main
from tests.helpers.body_files import write_model_dir, write_model_file


@pytest.fixture(scope="module")
def smpl_file(tmp_path_factory):
    return write_model_file(tmp_path_factory.mktemp("m") / "SMPL_NEUTRAL.pkl", "smpl", np.random.default_rng(40))


def _run(capsys, *argv):
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def _assert_one_line_error(code, err, text):
    assert code == 2 and err.startswith("hoilgen: error:") and err.strip().count("\n") == 0
    assert text in err


def test_info_describes_the_model(capsys, tmp_path):
    write_model_dir(tmp_path, "smplx", "female", np.random.default_rng(41))
    code, out, _ = _run(capsys, "body", "info", "--model", str(tmp_path), "--gender", "female")
    assert code == 0
    lines = dict(line.split(":", 1) for line in out.strip().splitlines())
    assert lines["family"].strip() == "smplx" and lines["joints"].strip() == "55"
    assert lines["expression"].strip() == "10" and "non-commercial" in lines["licence"]


def test_preview_and_export_write_files(capsys, tmp_path, smpl_file):
    png, ply = tmp_path / "body.png", tmp_path / "body.ply"
    code, out, _ = _run(capsys, "body", "preview", "--model", str(smpl_file), "--pose", "sit", "--betas", "1,-1", "--out", str(png))
    assert code == 0 and png.read_bytes()[:4] == b"\x89PNG" and str(png) in out
    code, out, _ = _run(capsys, "body", "export", "--model", str(smpl_file), "--pose", "walk", "--out", str(ply))
    assert code == 0 and ply.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")


@pytest.mark.parametrize("args,text", [
    (["--pose", "jump"], "unknown pose 'jump'"),
    (["--betas", "1,x"], "comma-separated"),
    (["--betas", ",".join(["1"] * 11)], "at most 10"),
    (["--out", "/nonexistent-dir/body.png"], "does not exist"),
    (["--out", "body.gif"], "must end in .png"),
    (["--gender", "other"], "unknown gender"),
])
def test_preview_errors_are_one_line(capsys, tmp_path, smpl_file, args, text):
    argv = ["body", "preview", "--model", str(smpl_file), "--out", str(tmp_path / "b.png")] + args
    _assert_one_line_error(*_run(capsys, *argv)[::2], text)


def test_bad_model_paths_are_one_line(capsys, tmp_path, monkeypatch):
    _assert_one_line_error(*_run(capsys, "body", "info", "--model", str(tmp_path / "nope.pkl"))[::2], "not found")
    (tmp_path / "bad.pkl").write_bytes(b"\x80\x02garbage")
    _assert_one_line_error(*_run(capsys, "body", "export", "--model", str(tmp_path / "bad.pkl"), "--out", str(tmp_path / "a.ply"))[::2],
                           "truncated or corrupt")
    monkeypatch.setattr(loading, "open_body_file", lambda: tmp_path / "open_body.npz")
    _assert_one_line_error(*_run(capsys, "body", "info")[::2], "open body file")


def test_unwritable_output_is_one_line(capsys, tmp_path, smpl_file):
    (tmp_path / "taken.ply").mkdir()
    code, _, err = _run(capsys, "body", "export", "--model", str(smpl_file), "--out", str(tmp_path / "taken.ply"))
    _assert_one_line_error(code, err, "cannot write")
