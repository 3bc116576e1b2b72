"""Fuzzing the flight log's command-line paths: `antleg log`, `antleg play FILE.mcap`, `--log`.

In the style of test_fuzz_cli.py (whose helpers it uses): every case ends with exit status 0
and a silent stderr, or exit status 2 and one line naming the command, never a traceback and
never a hang. The inputs are a real log cut at any byte, with bytes changed anywhere, random
bytes with and without MCAP's magic, topic names, and files that are not regular files.
"""

from __future__ import annotations

import functools
import io
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_cli import assert_clean, assert_refused, fuzz, run

MAGIC = b"\x89MCAP0\r\n"
ANTLEG = str(Path(sys.executable).with_name("antleg"))


@functools.cache
def log_bytes() -> bytes:
    """A real log of a short play (written once per session)."""
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"antleg-fuzz-{os.getpid()}.mcap"
    code, _, err = run(["play", "line-z", "--duration", "0.3", "--log", str(path)])
    assert code == 0, err
    data = path.read_bytes()
    path.unlink()
    return data


def _write(tmp_path_factory, data: bytes) -> Path:
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    path.write_bytes(data)
    return path


def test_the_unchanged_log_reads_and_replays(tmp_path_factory) -> None:
    """The fuzzer's starting point is valid: each refusal below comes from its change."""
    path = _write(tmp_path_factory, log_bytes())
    code, out, err = run(["log", str(path)])
    assert code == 0 and err == "" and "complete" in out
    code, out, err = run(["play", str(path), "--check"])
    assert code == 0 and err == "" and "samples over" in out


@fuzz(120)
@given(fraction=st.floats(0.0, 1.0))
def test_fuzz_logs_cut_anywhere(tmp_path_factory, fraction: float) -> None:
    data = log_bytes()
    cut = data[: int(len(data) * fraction)]
    path = _write(tmp_path_factory, cut)
    code, out, err = run(["log", str(path)])
    assert_clean(code, err, "log", len(cut))
    if code == 0 and len(cut) < len(data):
        assert "CUT SHORT" in out
    code, _, err = run(["play", str(path), "--check"])
    assert_clean(code, err, "play", len(cut))


@fuzz(120)
@given(
    changes=st.lists(
        st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8
    )
)
def test_fuzz_logs_with_bytes_changed(tmp_path_factory, changes: list[tuple[float, int]]) -> None:
    data = bytearray(log_bytes())
    for where, value in changes:
        data[int(where * len(data))] = value
    path = _write(tmp_path_factory, bytes(data))
    for argv, command in (
        (["log", str(path)], "log"),
        (["log", str(path), "--json"], "log"),
        (["play", str(path), "--check"], "play"),
    ):
        code, _, err = run(argv)
        assert_clean(code, err, command, changes)


@fuzz(80)
@given(data=st.binary(max_size=400), magic=st.booleans())
def test_fuzz_files_that_are_not_flight_logs(tmp_path_factory, data: bytes, magic: bool) -> None:
    path = _write(tmp_path_factory, (MAGIC if magic else b"") + data)
    code, _, err = run(["log", str(path)])
    assert_refused(code, err, "log", data[:80])
    code, _, err = run(["play", str(path), "--check"])
    assert_refused(code, err, "play", data[:80])


@fuzz(60)
@given(topic=st.text(max_size=40))
def test_fuzz_csv_topics(tmp_path_factory, topic: str) -> None:
    path = _write(tmp_path_factory, log_bytes())
    code, out, err = run(["log", str(path), "--csv", topic])
    assert_clean(code, err, "log", topic)
    if code == 0:
        assert out.startswith("log_t_s,")


def test_special_and_missing_logs(tmp_path) -> None:
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.mcap"
    folder.mkdir()
    for path in (fifo, folder, "/dev/zero", tmp_path / "missing.mcap", "x" * 300 + ".mcap"):
        for argv, command in ((["log", str(path)], "log"), (["play", str(path), "--check"], "play")):
            code, _, err = run(argv)
            assert_refused(code, err, command, path)
    assert fifo.exists()


def test_log_refused_where_nothing_runs(tmp_path) -> None:
    for argv, command in (
        (["play", "line-z", "--check"], "play"),
        (["hexapod", "check", "--gait", "tripod"], "hexapod check"),
        (["hexapod", "describe"], "hexapod describe"),
    ):
        code, _, err = run([*argv, "--log", str(tmp_path / "x.mcap")])
        assert_refused(code, err, command, argv)
    assert not (tmp_path / "x.mcap").exists()


# ------------------------------------------------------------------------------ odd logs
RUN_META = {"kind": "leg", "robot": "paper leg", "legs": "1", "leg_names": "leg", "command": "play"}


def _ros2_log(
    path: Path, schema_text: str, ticks: list[dict], *, meta: dict | None = None, rosout=()
) -> Path:
    """A log written by hand: antleg's metadata, a Tick schema of `schema_text`, the ticks given."""
    from mcap_ros2.writer import Writer

    from app.flightlog.schemas import SCHEMAS

    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.add_metadata("antleg.run", meta or RUN_META)
        tick = writer.register_msgdef("antleg_msgs/msg/Tick", schema_text)
        for i, message in enumerate(ticks):
            writer.write_message("/antleg/tick", tick, message, log_time=(i + 1) * 20_000_000)
        log = writer.register_msgdef("rcl_interfaces/msg/Log", SCHEMAS["rcl_interfaces/msg/Log"])
        for text in rosout:
            message = {"level": 40, "name": text, "msg": text, "file": "", "function": "", "line": 0}
            writer.write_message("/rosout", log, message, log_time=10**9)
        writer.finish()
    return path


def _tick(i: int, inputs: list, pulses: list) -> dict:
    return {
        "index": i,
        "t_s": i * 0.02,
        "inputs_deg": inputs,
        "pulse_us": pulses,
        "foot_mm": [0.0] * 3,
        "body_position_mm": [0.0] * 3,
        "body_rpy_deg": [0.0] * 3,
    }


def test_a_tick_schema_of_strings_or_minimal_is_one_line(tmp_path) -> None:
    """Named as antleg's tick, but not antleg's: exit 2 with one line (was exit 70, TypeError)."""
    from app.flightlog.schemas import SCHEMAS

    ours = SCHEMAS["antleg_msgs/msg/Tick"]
    strings = ours.replace("float64[] inputs_deg", "string[] inputs_deg").replace(
        "float64[] pulse_us", "string[] pulse_us"
    )
    as_strings = _ros2_log(
        tmp_path / "strings.mcap", strings, [_tick(i, ["a"] * 4, ["1500"] * 4) for i in range(3)]
    )
    minimal = _ros2_log(tmp_path / "minimal.mcap", "uint32 index\n", [{"index": i} for i in range(3)])
    for path in (as_strings, minimal):
        code, _, err = run(["play", str(path), "--check"])
        assert_refused(code, err, "play", path)
        assert "not the one antleg writes" in err
        code, out, err = run(["log", str(path)])
        assert code == 0 and err == "" and "FOREIGN" in out and "antleg_msgs/msg/Tick" in out
        code, _, err = run(["log", str(path), "--json"])
        assert code == 0 and err == ""


def test_nan_and_infinite_pulses_and_inputs_are_refused(tmp_path) -> None:
    """A NaN pulse used to pass the calibration check (NaN compares false)."""
    from app.flightlog.schemas import SCHEMAS
    from app.kinematics import Leg

    ours = SCHEMAS["antleg_msgs/msg/Tick"]
    good_q = [0.0] * 4
    good_p = [float(v) for v in Leg().pulses_us(np.zeros((1, 4)))[0]]
    nan, inf = float("nan"), float("inf")
    assert (
        run(
            [
                "play",
                str(_ros2_log(tmp_path / "ok.mcap", ours, [_tick(i, good_q, good_p) for i in range(3)])),
                "--check",
            ]
        )[0]
        == 0
    )
    for k, (q, p) in enumerate(
        [
            (good_q, [nan] * 4),
            (good_q, [good_p[0], inf, *good_p[2:]]),
            ([nan, 0.0, 0.0, 0.0], good_p),
            ([0.0, -inf, 0.0, 0.0], good_p),
        ]
    ):
        path = _ros2_log(tmp_path / f"bad{k}.mcap", ours, [_tick(0, good_q, good_p), _tick(1, q, p)])
        code, _, err = run(["play", str(path), "--check"])
        assert_refused(code, err, "play", (q, p))
        assert "finite" in err


def test_a_logs_text_is_printed_with_control_characters_escaped(tmp_path) -> None:
    """A screen clear, a window title and a bell in a log's names and messages reach no terminal raw."""
    from app.flightlog.schemas import SCHEMAS
    from app.kinematics import Leg

    nasty = "\x1b[2J\x1b]0;owned\x07\rX\n"
    p = [float(v) for v in Leg().pulses_us(np.zeros((1, 4)))[0]]
    path = _ros2_log(
        tmp_path / "nasty.mcap",
        SCHEMAS["antleg_msgs/msg/Tick"],
        [_tick(0, [0.0] * 4, p)],
        meta={**RUN_META, "robot": nasty, "command": nasty},
        rosout=[nasty],
    )
    for argv in (
        ["log", str(path)],
        ["log", str(path), "--topics"],
        ["log", str(path), "--csv", "/rosout"],
        ["log", str(path), "--json"],
    ):
        code, out, err = run(argv)
        assert code == 0 and err == "", (argv, err)
        assert not any(c in out for c in "\x1b\x07\r"), (argv, out)
    assert "\\x1b[2J" in run(["log", str(path)])[1]


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + struct.pack("<Q", len(body)) + body


def _string(text: str) -> bytes:
    return struct.pack("<I", len(text)) + text.encode()


def _bomb(path: Path, *, inflated: int, declared: int) -> Path:
    """A small MCAP file with one zstd chunk of `inflated` zero bytes that says it holds `declared`."""
    import zstandard

    out = io.BytesIO()
    with zstandard.ZstdCompressor(level=3).stream_writer(out, closefd=False) as writer:
        block = bytes(1 << 20)
        for _ in range(inflated >> 20):
            writer.write(block)
    data = out.getvalue()
    header = _record(0x01, _string("ros2") + _string("bomb"))
    chunk = _record(
        0x06, struct.pack("<QQQI", 0, 0, declared, 0) + _string("zstd") + struct.pack("<Q", len(data)) + data
    )
    footer = _record(0x0F, struct.pack("<I", 0)) + _record(0x02, struct.pack("<QQI", 0, 0, 0))
    path.write_bytes(MAGIC + header + chunk + footer + MAGIC)
    return path


def _peak_rss_kib(argv: list[str]) -> tuple[int, int, str]:
    """Exit status, peak resident memory (KiB) and stderr of `antleg argv` in a process of its own."""
    proc = subprocess.Popen([ANTLEG, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, usage.ru_maxrss, err


def test_a_chunk_that_inflates_past_the_cap_is_refused_before_it_is_inflated(tmp_path) -> None:
    """96 MiB of zeros in one chunk (a few KiB of file): refused from its declared size, or, if it lies
    about its size, by inflating no more than it declares; either way the memory stays at the baseline."""
    inflated = 96 << 20  # more than the reader's MAX_CHUNK_BYTES (64 MiB)
    honest = _bomb(tmp_path / "honest.mcap", inflated=inflated, declared=inflated)
    liar = _bomb(tmp_path / "liar.mcap", inflated=inflated, declared=1000)
    assert honest.stat().st_size < 64 * 1024
    normal = tmp_path / "normal.mcap"
    normal.write_bytes(log_bytes())
    code, baseline, err = _peak_rss_kib(["log", str(normal)])
    assert code == 0, err
    for path, why in ((honest, "declares"), (liar, "")):
        code, peak, err = _peak_rss_kib(["log", str(path)])
        assert_refused(code, err, "log", path)
        assert why in err
        assert peak < baseline + 40 * 1024, (
            f"{path.name}: {peak} KiB at peak, {baseline} KiB for a normal log"
        )
