"""Hostile bench.json files and outputs of ``python -m tests.bench.report``: one error line, exit status 2."""

import pytest

from tests.bench.report.__main__ import main
from tests.helpers.cli import assert_one_error_line

BROKEN = [
    b"",
    b"{",
    b"\xff\xfe\x00\x01",
    b"[]",
    b'"text"',
    b'{"machine": {}}',
    b'{"benchmarks": []}',
    b'{"benchmarks": {"render": {"frames_per_s": {"workers_1": "fast", "workers_2": 2}, '
    b'"floor_frames_per_s": {"workers_1": 1, "workers_2": 2}}}}',
    b'{"benchmarks": {"render_stages": {"default": {"stages_ms": {"scan": {"median": 1}}, "parts_of": {"scan": 3}}}}}',
    b'{"benchmarks": {"render": {"like_for_like": {"frames_per_s": [1, 2]}}}}',
]


def _one_line(code, err, *words):
    assert_one_error_line(code, err, "bench report", *words)


@pytest.mark.parametrize("content", BROKEN)
def test_a_broken_bench_json_is_one_line(tmp_path, capsys, content):
    bench = tmp_path / "bench.json"
    bench.write_bytes(content)
    code = main([str(bench), "--out", str(tmp_path / "REPORT.md")])
    _one_line(code, capsys.readouterr().err)
    assert not (tmp_path / "REPORT.md").exists()


def test_a_missing_bench_json_names_the_command(tmp_path, capsys):
    code = main([str(tmp_path / "none.json"), "--out", str(tmp_path / "REPORT.md")])
    _one_line(code, capsys.readouterr().err, "none.json", "make bench")


def test_out_is_a_folder(tmp_path, capsys):
    bench = tmp_path / "bench.json"
    bench.write_text('{"benchmarks": {}}')
    (tmp_path / "REPORT.md").mkdir()
    code = main([str(bench), "--out", str(tmp_path / "REPORT.md")])
    _one_line(code, capsys.readouterr().err, "folder")


def test_odd_values_are_shown_not_plotted(tmp_path, capsys):
    bench = tmp_path / "bench.json"
    bench.write_text('{"benchmarks": {"procedural": {"profiles": {"road": {"render_fps": "x"}}}, "shards": 3}}')
    assert main([str(bench), "--out", str(tmp_path / "REPORT.md")]) == 0
    text = (tmp_path / "REPORT.md").read_text()
    assert "| render_fps | x |" in text and not list(tmp_path.glob("*.png"))


def test_odd_stage_figures_are_shown(tmp_path):
    bench = tmp_path / "bench.json"
    bench.write_text('{"benchmarks": {"render_stages": {"default": {"stages_ms": {"scan": {"median": "x"}, "cast": 3}},'
                     ' "other": {"stages_ms": []}}}}')
    assert main([str(bench), "--out", str(tmp_path / "REPORT.md")]) == 0
    assert "| scan | x | – | – |" in (tmp_path / "REPORT.md").read_text()
