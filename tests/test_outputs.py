"""Outputs never lose a file: every command's output options under one rule (`app.commands._files`).

Each case is hostile: the same file given twice (by name, by a symlink, by a hard link), a replay
asked to write the log it reads, an existing file without `--force`, `-` for standard output (a
pipe, a terminal), a FIFO, a device, a folder, a write that fails midway. Each refusal is one
line, exit 2, and leaves every file as it was.
"""

from __future__ import annotations

import os
import pty
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from test_fuzz_cli import assert_refused, run

from app.commands._files import Output, Pending, plan_outputs
from app.commands.errors import UsageError
from app.flightlog.reader import read_log

ANTLEG = str(Path(sys.executable).with_name("antleg"))
OLD = b"old contents\n"

# (argv before the outputs, the command's name, the output options it has and whether they are binary)
COMMANDS = [
    (["play", "line-z", "--duration", "0.2"], "play", ("--export", "--record", "--log")),
    (["hexapod", "play", "--duration", "0.2"], "hexapod play", ("--export", "--log")),
    (
        ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5"],
        "hexapod sim",
        ("--export", "--record", "--log"),
    ),
]


def _pairs() -> list[tuple[list[str], str, str, str]]:
    return [
        (argv, name, a, b) for argv, name, opts in COMMANDS for i, a in enumerate(opts) for b in opts[i + 1 :]
    ]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: (p.read_bytes() if p.is_file() else b"") for p in sorted(folder.iterdir())}


@pytest.mark.parametrize(("argv", "command", "first", "second"), _pairs())
def test_two_outputs_on_one_file_are_refused(tmp_path: Path, argv, command, first, second) -> None:
    """By the same name, through a symlink and through a hard link; nothing is written."""
    target = tmp_path / "f"
    target.write_bytes(OLD)
    (tmp_path / "sym").symlink_to(target)
    os.link(target, tmp_path / "hard")
    (tmp_path / "dangling").symlink_to(tmp_path / "new")
    before = _files(tmp_path)
    for a, b in (("f", "f"), ("f", "sym"), ("hard", "f"), ("sym", "hard"), ("new", "dangling")):
        code, _, err = run([*argv, first, str(tmp_path / a), second, str(tmp_path / b), "--force"])
        assert_refused(code, err, command, (a, b))
        assert "the same file as" in err, err
        assert _files(tmp_path) == before, (a, b)


def _log(tmp_path: Path) -> Path:
    path = tmp_path / "run.mcap"
    code, _, err = run(["play", "line-z", "--duration", "0.2", "--log", str(path)])
    assert code == 0, err
    return path


def test_a_replay_cannot_write_the_log_it_reads(tmp_path: Path) -> None:
    log = _log(tmp_path)
    (tmp_path / "sym.mcap").symlink_to(log)
    os.link(log, tmp_path / "hard.mcap")
    data = log.read_bytes()
    for name in ("run.mcap", "sym.mcap", "hard.mcap"):
        for option in ("--log", "--export", "--record"):
            for force in ([], ["--force"]):  # --force never makes an input an output
                argv = ["play", str(log), option, str(tmp_path / name), *force]
                code, _, err = run(argv)
                assert_refused(code, err, "play", argv)
                assert "which this command reads" in err, err
    assert log.read_bytes() == data and sorted(p.name for p in tmp_path.iterdir()) == [
        "hard.mcap",
        "run.mcap",
        "sym.mcap",
    ]


def test_no_output_onto_a_csv_leg_or_robot_file_read(tmp_path: Path) -> None:
    csv = tmp_path / "take.csv"
    assert run(["play", "line-z", "--export", str(csv)])[0] == 0
    leg = tmp_path / "leg.toml"
    leg.write_text(Path("app/default_leg.toml").read_text())
    robot = tmp_path / "robot.toml"
    robot.write_text(Path("app/default_robot.toml").read_text())
    before = _files(tmp_path)
    for argv, command in (
        (["play", str(csv), "--export", str(csv), "--force"], "play"),
        (["play", "line-z", "--leg", str(leg), "--log", str(leg), "--force"], "play"),
        (["hexapod", "play", "--robot", str(robot), "--export", str(robot), "--force"], "hexapod play"),
        (["hexapod", "play", "--leg", str(leg), "--log", str(leg), "--force"], "hexapod play"),
        (["workspace", "--leg", str(leg), "--export", str(leg), "--force"], "workspace"),
    ):
        code, _, err = run(argv)
        assert_refused(code, err, command, argv)
    assert _files(tmp_path) == before


@pytest.mark.parametrize(
    ("argv", "command", "option", "suffix"),
    [
        (["play", "line-z", "--check"], "play", "--export", ".csv"),
        (["play", "line-z", "--check"], "play", "--record", ".viser"),
        (["play", "line-z", "--duration", "0.2"], "play", "--log", ".mcap"),
        (["hexapod", "play", "--duration", "0.2"], "hexapod play", "--export", ".csv"),
        (["hexapod", "play", "--duration", "0.2"], "hexapod play", "--log", ".mcap"),
        (["workspace", "--step", "4"], "workspace", "--export", ".ply"),
    ],
)
def test_an_existing_file_is_kept_without_force(tmp_path: Path, argv, command, option, suffix) -> None:
    path = tmp_path / f"out{suffix}"
    path.write_bytes(OLD)
    code, _, err = run([*argv, option, str(path)])
    assert_refused(code, err, command, argv)
    assert "exists (add --force" in err and path.read_bytes() == OLD
    os.link(path, tmp_path / "other")  # a hard link elsewhere keeps the old contents
    code, _, err = run([*argv, option, str(path), "--force"])
    assert code == 0, err
    assert path.read_bytes() != OLD and (tmp_path / "other").read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["other", path.name]), "a temporary file left"


def test_special_files_and_folders_are_refused_as_any_output(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.ply"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.ply"
    folder.mkdir()
    targets = ("/dev/null", fifo, folder, tmp_path / "missing" / "x.ply")
    for argv, command, options in (
        (["play", "line-z", "--duration", "0.2"], "play", ("--export", "--record", "--log")),
        (["hexapod", "play", "--duration", "0.2"], "hexapod play", ("--export", "--log")),
        (["serve", "--port", "0"], "serve", ("--log",)),
        (["workspace", "--step", "4"], "workspace", ("--export",)),
    ):
        for option in options:
            for target in targets:
                for force in ([], ["--force"]):
                    code, _, err = run([*argv, option, str(target), *force])
                    assert_refused(code, err, command, (option, target))
    assert fifo.exists() and folder.is_dir() and not any(folder.iterdir())
    assert Path("/dev/null").is_char_device()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.ply", "folder.ply"]


def _in(tmp_path: Path, argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([ANTLEG, *argv], cwd=tmp_path, capture_output=True, timeout=120, **kwargs)


def test_dash_is_standard_output_never_a_file_named_dash(tmp_path: Path) -> None:
    done = _in(tmp_path, ["play", "line-z", "--check", "--export", "-"])
    assert done.returncode == 0, done.stderr
    lines = done.stdout.decode().splitlines()
    assert (
        lines[0].startswith("t_s,input1_deg") and len(lines) == 202
    )  # the CSV only: people's lines on stderr
    assert b"wrote standard output" in done.stderr
    done = _in(tmp_path, ["play", "line-z", "--duration", "0.2", "--log", "-"])  # a pipe: fine
    assert done.returncode == 0, done.stderr
    (tmp_path / "piped.mcap").write_bytes(done.stdout)
    log = read_log(tmp_path / "piped.mcap")
    assert log.complete and len(log.topic("/antleg/tick")) == 11
    code, out, err = run(["hexapod", "play", "--duration", "0.2", "--export", "-"])  # (to a text stream)
    assert code == 0 and out.startswith("t_s,body_x_mm") and "wrote standard output" in err, err
    done = _in(tmp_path, ["play", "line-z", "--check", "--record", "-"])
    assert done.returncode == 0 and len(done.stdout) > 1000, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["piped.mcap"]


def test_dash_twice_and_beside_json_are_refused(tmp_path: Path) -> None:
    for argv, command in (
        (["play", "line-z", "--export", "-", "--log", "-"], "play"),
        (["play", "line-z", "--check", "--export", "-", "--record", "-"], "play"),
        (["workspace", "--step", "4", "--json", "--export", "-"], "workspace"),
        (["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--json", "--export", "-"], "hexapod sim"),
    ):
        code, out, err = run(argv)
        assert_refused(code, err, command, argv)
        assert out == ""
    assert not Path("-").exists()


def test_binary_to_a_terminal_is_refused(tmp_path: Path) -> None:
    """MCAP, .viser and PLY are binary: not to a terminal (CSV is text: it may)."""
    main_fd, tty_fd = pty.openpty()
    try:
        for argv, command in (
            (["play", "line-z", "--duration", "0.2", "--log", "-"], "play"),
            (["play", "line-z", "--check", "--record", "-"], "play"),
        ):
            done = subprocess.run(
                [ANTLEG, *argv], cwd=tmp_path, stdout=tty_fd, stderr=subprocess.PIPE, timeout=60
            )
            err = done.stderr.decode()
            assert_refused(done.returncode, err, command, argv)
            assert "standard output is a terminal" in err
        done = subprocess.run(
            [
                ANTLEG,
                "play",
                "line-z",
                "--duration",
                "0.1",
                "--check",
                "--export",
                "-",
            ],  # (a pty holds ~4 KiB)
            cwd=tmp_path,
            stdout=tty_fd,
            stderr=subprocess.PIPE,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
    finally:
        os.close(main_fd)
        os.close(tty_fd)
    assert not any(tmp_path.iterdir())


def _limit_file_size() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (3000, 3000))  # stands in for a full disk
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def test_a_write_that_fails_midway_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    path.write_bytes(OLD)
    done = _in(
        tmp_path, ["play", "line-z", "--check", "--export", str(path), "--force"], preexec_fn=_limit_file_size
    )
    err = done.stderr.decode()
    assert_refused(done.returncode, err, "play", "full disk")
    assert "File too large" in err
    assert path.read_bytes() == OLD and sorted(p.name for p in tmp_path.iterdir()) == ["take.csv"]


def test_a_file_that_appears_while_written_is_not_replaced(tmp_path: Path) -> None:
    """Checked free, then someone else's file appears: neither the rename nor a log's creation replaces it."""
    path, log = tmp_path / "late.csv", tmp_path / "late.mcap"
    outputs = plan_outputs(
        [Output("--export", str(path), binary=False), Output("--log", str(log), binary=True)]
    )
    pending = outputs.pending("--export")
    assert isinstance(pending, Pending)
    path.write_bytes(OLD)
    log.write_bytes(OLD)
    with pytest.raises(OSError, match="appeared"):
        pending.commit()
    with pytest.raises(UsageError, match="appeared"):
        outputs.create("--log")
    assert path.read_bytes() == OLD and log.read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.csv", "late.mcap"]


def test_urdf_out_dash_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["urdf", "--out", "-"])
    assert_refused(code, err, "urdf", "-")
    assert not any(tmp_path.iterdir())
