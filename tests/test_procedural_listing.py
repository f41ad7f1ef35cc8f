"""``hoilgen datasets`` and ``hoilgen preview``: the listing's content and the contact sheet, end to end."""

import json

import pytest

from hoilgen.cli import main
from hoilgen.sources.procedural.listing import dataset_infos, format_datasets
from hoilgen.sources.registry import dataset_names


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in argv])
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def test_listing_covers_every_dataset_name_with_its_character():
    infos = {i.name: i for i in dataset_infos()}
    assert list(infos) == list(dataset_names())
    assert infos["behave"].fps == 30 and infos["behave"].family == "smplh" and len(infos["behave"].objects) == 20
    assert "ride_bicycle" in infos["road"].actions and infos["road"].root_layout is None
    assert all(infos[n].root_layout for n in ("behave", "chairs", "hodome", "omomo", "intercap"))
    text = format_datasets([infos["behave"]], detail=True)
    assert "yogamat" in text and "lift:" in text and "--root:   the release folder, laid out as" in text
    assert "lean_wall" in infos["road"].actions and "lean_wall" in infos["mix"].actions
    assert "lean_wall: Leaning on a wall" in format_datasets([infos["road"]], detail=True)


def test_datasets_command_prints_text_and_json(capsys):
    code, out, _ = _run(["datasets", "road", "chairs"], capsys)
    assert code == 0 and out.startswith("chairs:") and "road:" in out and "behave:" not in out
    code, out, _ = _run(["datasets", "--json", "omomo"], capsys)
    rows = json.loads(out)
    assert code == 0 and rows[0]["name"] == "omomo" and "floorlamp" in rows[0]["objects"]


def test_unknown_dataset_is_one_line_and_exit_2(capsys):
    code, out, err = _run(["datasets", "nosuch"], capsys)
    assert code == 2 and err.startswith("hoilgen: error: unknown dataset 'nosuch'") and err.count("\n") == 1


def test_preview_draws_a_contact_sheet(tmp_path, capsys):
    out = tmp_path / "sheet.png"
    code, stdout, _ = _run(["preview", "--dataset", "road", "--frames", "2", "--beams", "32", "--out", out], capsys)
    assert code == 0 and f"wrote {out}" in stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


@pytest.mark.parametrize("extra, message", [(["--frames", "0"], "between 1 and 12"),
                                            (["--dataset", "mix", "--root", "/nowhere"], "procedural only")])
def test_preview_bad_flags_end_in_one_line(tmp_path, capsys, extra, message):
    argv = ["preview", "--dataset", "behave", "--out", tmp_path / "x.png", *extra]
    code, _, err = _run(argv, capsys)
    assert code == 2 and message in err and err.count("\n") == 1
