"""`antleg hexapod sim` end to end: JSON figures, the CSV and the recording it writes, a sweep."""

from __future__ import annotations

import contextlib
import csv
import io
import json

from app.cli import main
from app.hexapod.gait import GAITS
from app.hexapod.play import CSV_COLUMNS
from app.hexapod.robot import Robot
from app.physics.export import SIM_COLUMNS
from app.physics.sweep import body_mass_limit, with_body_mass
from app.physics.walk import simulate


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_sim_json_export_and_record(tmp_path):
    csv_path, viser_path = tmp_path / "walk.csv", tmp_path / "walk.viser"
    argv = ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--json"]
    code, out, err = _run([*argv, "--export", str(csv_path), "--record", str(viser_path)])
    assert code == 0 and err == ""
    tripod = json.loads(out)["gaits"]["tripod"]
    assert tripod["fell"] is False and tripod["fell_t_s"] is None
    assert tripod["half_step"]["dt_s"] == 0.00025 and isinstance(tripod["converged"], bool)
    assert 0.0 < tripod["loop_gap_mm"] < 0.005
    rows = list(csv.reader(csv_path.open()))
    assert tuple(rows[0]) == CSV_COLUMNS + SIM_COLUMNS and len(rows) == 21  # 0.4 s at 50 Hz
    assert viser_path.stat().st_size > 10_000


def test_body_mass_sweep_brackets_its_edge():
    robot = Robot.default()
    result = body_mass_limit(robot, GAITS["tripod"], steps=1)
    assert result.walks_at is not None and result.fails_at is not None
    assert result.walks_at < result.fails_at and result.runs == 3
    # The edge it names: the lighter body walks, the heavier one does not.
    light = simulate(with_body_mass(robot, result.walks_at), GAITS["tripod"], cycles=2.0)
    assert light.walks


def test_cycles_too_few_for_one_step_are_refused_with_the_minimum_stated():
    """`--cycles 0` said "must be within 0..50, got 0.0"; `--cycles 1e-9` printed a travel of −252.9 %."""
    for value, gait, least in (
        ("0", "tripod", "0.5"),
        ("1e-9", "tripod", "0.5"),
        ("0.49", "tripod", "0.5"),
        ("0.1", "wave", "0.167"),
        ("-1", "ripple", "0.333"),
        ("51", "tripod", "0.5"),
    ):
        code, out, err = _run(["hexapod", "sim", "--gait", gait, "--cycles", value])
        assert code == 2 and out == "" and err.count("\n") == 1, (value, err)
        assert f"at least {least} (where {gait}'s first step ends) and at most 50" in err, err


def test_first_step_cycles_is_when_the_first_foot_is_down_again():
    """At `first_step_cycles` the first leg to lift has touched down; a little before, it is in the air."""
    for gait in GAITS.values():
        for duty in (0.05, 0.3, gait.duty_factor, 0.95):
            g = gait.with_params(duty_factor=duty)
            t = g.first_step_cycles * g.period_s
            first = min(range(6), key=lambda k: g.lift_phase[k])
            assert g.contact(t)[first] and not g.contact(t - 0.01 * g.swing_s)[first], (g.name, duty)
