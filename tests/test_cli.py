"""The command line: fk / ik output, JSON keys, and one-line errors with exit status 2."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.kinematics import Leg

ANTLEG = str(Path(sys.executable).parent / "antleg")  # the console script next to this Python


def _record(out: str) -> dict:
    # The one JSON line; a server stopped by an earlier test may still print its farewell here.
    return json.loads(next(line for line in out.splitlines() if line.startswith("{")))


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_ik_json_reproduces_the_reference(capsys):
    code, out, err = run_cli(capsys, "ik", "10", "5", "-40", "--json")
    assert code == 0 and err == ""
    record = _record(out)
    assert set(record) == {
        "foot_mm",
        "theta3_deg",
        "virtual_deg",
        "inputs_deg",
        "pulses_us",
        "reachable",
        "reason",
    }
    np.testing.assert_allclose(record["inputs_deg"], [1.6999, -8.0023, 21.5529, 17.9032], atol=6e-5)
    np.testing.assert_allclose(record["foot_mm"], [10, 5, -40], atol=1e-9)
    assert record["reachable"] is True


def test_ik_with_theta3_and_negative_numbers(capsys):
    code, out, _ = run_cli(capsys, "ik", "10", "5", "-40", "--theta3", "15", "--json")
    assert code == 0
    np.testing.assert_allclose(_record(out)["inputs_deg"], [-2.7814, -0.8961, 27.5473, 11.9723], atol=6e-5)


def test_fk_human_readable(capsys):
    code, out, _ = run_cli(capsys, "fk", "10", "-10", "10", "-10")
    assert code == 0
    assert "16.9286" in out and "14.4011" in out and "-40.8692" in out and "reachable   yes" in out


def test_fk_json_pulses_follow_the_calibration(capsys):
    code, out, _ = run_cli(capsys, "fk", "0", "10", "-10", "0", "--json")
    assert code == 0
    np.testing.assert_allclose(_record(out)["pulses_us"], [1500.0, 1611.11, 1388.89, 1500.0], atol=0.01)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["ik", "100", "0", "0"], "too far from the hip: at most 50.0 mm"),
        (["ik", "10", "nan", "-40"], "Y must be a finite number"),
        (["ik", "10", "x", "-40"], "invalid float value: 'x'"),
        (["ik", "10", "0", "-40", "--theta3", "inf"], "--theta3 must be a finite number"),
        (["fk", "0", "40", "0", "0"], "channel 2 beyond its stroke or pulse limit"),
        (["fk", "0", "0", "0"], "the following arguments are required"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, argv, expected):
    code = None
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors exit from inside parse_args
        code = exc.code
    _, err = capsys.readouterr()
    assert code == 2
    assert expected in err and err.count("\n") == 1 and "Traceback" not in err


def test_broken_leg_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nfemur_mm = -2\n")
    code, _, err = run_cli(capsys, "ik", "10", "5", "-40", "--leg", str(bad))
    assert code == 2 and str(bad) in err and "femur_mm" in err and err.count("\n") == 1


def test_unreachable_json_still_prints_the_record(capsys):
    code, out, err = run_cli(capsys, "ik", "100", "0", "0", "--json")
    assert code == 2 and _record(out)["reachable"] is False and "too far from the hip" in err


def test_the_installed_console_script_runs():
    """The real entry point, in a fresh process (negative numbers as positionals)."""
    proc = subprocess.run(
        [ANTLEG, "ik", "10", "0", "-40", "--json"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["reachable"] is True
    proc = subprocess.run([ANTLEG, "ik", "10", "0"], capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


# ------------------------------------------------------------------------------ polish
def test_json_numbers_carry_the_precision_they_have(capsys):
    code, out, _ = run_cli(capsys, "fk", "20", "-5", "12", "-30", "--json")
    record = _record(out)
    assert code == 0 and record["inputs_deg"] == [20.0, -5.0, 12.0, -30.0]  # not 12.000000000000002
    for key, decimals in (("foot_mm", 4), ("virtual_deg", 4), ("inputs_deg", 4), ("pulses_us", 2)):
        for value in record[key]:
            assert round(value, decimals) == value
    assert "e-" not in out  # no 1.29e-15 for a zero


def test_workspace_json_volumes_are_whole_mm3(capsys):
    code, out, _ = run_cli(capsys, "workspace", "--step", "3", "--reading", "theta3", "--json")
    record = _record(out)
    assert code == 0 and isinstance(record["v_fixed_mm3"], int) and isinstance(record["v_free_mm3"], int)
    assert record["ratio"] == round(record["ratio"], 4) and record["theta3_step_deg"] == 10.0


def test_ik_columns_line_up(capsys):
    code, out, _ = run_cli(capsys, "ik", "10", "5", "-40")
    assert code == 0
    rows = [line for line in out.splitlines() if not line.startswith("reachable")]
    # Every number ends in the same columns: 12 for the label, then 12 per value.
    for line in rows:
        numbers = line[12:60]
        for k in range(4):
            cell = numbers[12 * k : 12 * (k + 1)]
            assert cell.strip() == "" or (cell[-1].isdigit() and cell[0] == " "), (line, cell)
    assert out.splitlines()[-1] == "reachable   yes"


@pytest.mark.parametrize(
    "argv",
    [
        ["ports", "--leg", "x.toml"],
        ["fk", "0", "0", "0"],
        ["play", "nope", "--check"],
        ["ik", "100", "0", "0"],
        ["workspace", "--step", "0"],
        ["bench", "--only", "gpu"],
    ],
)
def test_every_error_names_its_command(capsys, argv):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2 and err.startswith(f"antleg {argv[0]}: error: ") and err.count("\n") == 1


def test_leg_only_where_a_leg_file_is_read():
    from app.cli import build_parser
    from app.commands import COMMANDS

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    takes_leg = {
        name for name, p in sub.choices.items() if any("--leg" in a.option_strings for a in p._actions)
    }
    # `ports` lists serial ports, `recording` serves a saved .viser file, `log` summarises a
    # flight log (which says what it drove) and `study` names its leg in the study file: none
    # reads a leg from --leg.
    assert takes_leg == set(COMMANDS) - {"ports", "recording", "log", "study"}


def test_help_lists_every_command_without_importing_them():
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from app.cli import main; main(['--help']); print(sorted(sys.modules))",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    for name in ("fk", "ik", "workspace", "urdf", "play", "simboard", "ports", "bench", "serve"):
        assert f"    {name}" in proc.stdout
    assert "'numpy'" not in proc.stdout and "'viser'" not in proc.stdout


# ------------------------------------------------------------------------------ bench
def test_bench_figures_are_plain_python_whatever_a_section_computes():
    from app.bench import Figure

    f = Figure("x", "x", np.float64(1.5), "ms", "<= 2", np.bool_(True))
    assert type(f.value) is float and f.met is True and type(f.met) is bool
    assert not Figure("y", "y", float("nan"), "").measured


def test_bench_json_of_the_quick_sections():
    """kinematics, workspace and hardware in one real run of `antleg bench --quick --json`."""
    proc = subprocess.run(
        [
            ANTLEG,
            "bench",
            "--quick",
            "--json",
            "--only",
            "kinematics",
            "--only",
            "workspace",
            "--only",
            "hardware",
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads(proc.stdout)  # one object, nothing before it (no banner)
    assert set(record["sections"]) == {"kinematics", "workspace", "hardware"}
    for figures in record["sections"].values():
        assert figures
        for fig in figures.values():
            assert fig["value"] is None or isinstance(fig["value"], (int, float))
            assert fig["met"] in (None, True, False)


def test_bench_viewer_json_and_no_viser_banner(capsys):
    """The viewer section's server-side figures through the JSON path, with viser kept quiet."""
    from app.bench import quiet_viser
    from app.bench.viewer import _event_cost
    from app.commands.bench import json_report
    from app.viewer.serve import start

    app = start(Leg(), port=0, compute_workspace=False)
    app.close()
    assert "viser" in capsys.readouterr().out  # the banner this test must not see below
    with quiet_viser():
        app = start(Leg(), port=0, compute_workspace=False)
        try:
            figures = _event_cost(app, events=20)
        finally:
            app.close()
    assert "viser" not in capsys.readouterr().out
    record = json.loads(json_report({"viewer": figures}, core=None, quick=True))
    assert record["sections"]["viewer"]["drag_event_ms"]["met"] in (True, False)


# ------------------------------------------------------------------------------ the docs' figures
# README keeps the tour; the figures live on their pages in docs/, and these tests follow them there.
DOCS = Path(__file__).resolve().parents[1] / "docs"


def _readme_number(text: str) -> float:
    return float(text.replace(" ", "").replace(",", "").replace("\u202f", ""))


def test_docs_workspace_figures_are_what_the_cli_prints(capsys):
    text = (DOCS / "workspace.md").read_text(encoding="utf-8")
    rows = {}
    for line in text.splitlines():
        for reading, label in (("theta3", "leg-plane roll"), ("channel3", "input channel 3")):
            if line.startswith(f"| {label}"):
                cells = [c.strip() for c in line.strip("|").split("|")]
                fixed = [_readme_number(v) for v in cells[1].replace("mm³", "").split("·")]
                free = [_readme_number(v) for v in cells[2].replace("mm³", "").split("·")]
                rows[reading] = (fixed, free, float(cells[3]))
    assert set(rows) == {"theta3", "channel3"}
    for reading, (fixed, free, ratio) in rows.items():
        code, out, _ = run_cli(capsys, "workspace", "--reading", reading, "--converge", "--json")
        record = _record(out)
        assert code == 0
        assert fixed == [record["v_fixed_mm3"], record["convergence"]["v_fixed_mm3"]]
        assert free == [record["v_free_mm3"], record["convergence"]["v_free_mm3"]]
        assert ratio == round(record["ratio"], 2)


def test_docs_ik_example_is_what_the_cli_prints(capsys):
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    line = next(ln for ln in text.splitlines() if ln.startswith('{"foot_mm": [10.0, 5.0, -40.0]'))
    code, out, _ = run_cli(capsys, "ik", "10", "5", "-40", "--json")
    assert code == 0 and out.strip() == line
