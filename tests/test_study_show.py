"""`antleg study show RESULTS`: bad folders and options end in one line; a row rebuilds its point."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest
from studyfolder import FEMURS_MM, write_study  # tests/studyfolder.py

from app.cli import main
from app.study.points import point_of
from app.viewer.study import StudyData, StudyViewError, start


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _unreadable(tmp: Path) -> Path:
    folder = tmp / "broken-results"
    folder.mkdir()
    (folder / "points-0.parquet").write_bytes(b"PAR1 this is not a parquet file")
    return folder


def _empty(tmp: Path) -> Path:
    folder = tmp / "empty-results"
    folder.mkdir()
    (folder / "notes.txt").write_text("nothing here")
    return folder


@pytest.mark.parametrize(
    ("make", "extra", "words"),
    [
        (lambda tmp: tmp / "missing-results", [], "no such results folder"),
        (_empty, [], "holds no study results"),
        (_unreadable, [], "cannot read the results"),
        (lambda tmp: write_study(tmp), ["--workers", "2"], "--workers belongs to a study's run"),
        (lambda tmp: write_study(tmp), ["--study", "nope.toml"], "cannot read study file"),
        (lambda tmp: None, [], "show needs the results folder"),
    ],
)
def test_bad_input_is_one_line(tmp_path, make, extra, words):
    folder = make(tmp_path)
    argv = ["study", "show", *([] if folder is None else [str(folder)]), *extra, "--port", "0"]
    code, out, err = _cli(argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("antleg study: error: "), err
    assert words in err


def test_a_study_file_that_is_not_the_folders(tmp_path):
    folder = write_study(tmp_path)
    other = tmp_path / "other.toml"
    other.write_text('measure = ["force"]\n[vary]\n"geometry.tibia_mm" = [30, 40]\n')
    with pytest.raises(StudyViewError, match=r"geometry\.tibia_mm"):
        StudyData.load(folder, study=other)


def test_a_row_rebuilds_its_point_with_the_studys_fixed_values(tmp_path):
    data = StudyData.load(write_study(tmp_path))  # femur.toml found beside femur-results
    assert data.spec is not None and data.varied == ("geometry.femur_mm", "seed")
    assert [r["geometry.femur_mm"] for r in data.rows] == sorted(f for f in FEMURS_MM for _ in range(2))
    assert "workspace.v_free_mm3" in data.numeric and "status" not in data.numeric
    for row in data.rows:
        point = point_of(data.spec, data.base, row)
        assert point.leg.geometry.femur_mm == row["geometry.femur_mm"]
        assert point.seed == row["seed"]
        assert point.walk.gait.stride_mm == 10.0  # [fixed] of the study file
    np.testing.assert_array_equal(data.values("seed"), [0, 1, 0, 1, 0, 1])


def test_values_the_page_did_not_offer_are_ignored(tmp_path):
    # A client can send any value for a dropdown or slider: the view keeps what it shows.
    view = start(StudyData.load(write_study(tmp_path)), host="127.0.0.1", port=0)
    try:
        plot, chosen, x = view.plot.content, view.chosen, view.x.value
        view.x.value = "status"  # a column, but not a number
        view.y_dir.value = "sideways"
        assert (view.x.value, view.y_dir.value, view.plot.content) == (x, "maximised", plot)
        view.slider.value = 99
        assert view.chosen == chosen == view.slider.value
        assert view.row.content.startswith(f"<b>row {chosen}</b>")
        view.y_dir.value = "minimised"  # an offered value does redraw
        assert view.plot.content != plot
    finally:
        view.close()
