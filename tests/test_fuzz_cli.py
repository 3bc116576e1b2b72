"""Fuzzing the command line: bad leg files, robot files, arguments and CSV files.

Every case must end with exit status 2 and exactly one line on stderr that names its command
(`antleg <command>: error: ...`), never a traceback, within a generous time guard (a hang
fails the case; the guard is not a speed target). Most cases run `main()` in-process, which
is what the console script runs; a few run the installed script in a real process, for what
only a process shows (locale, FIFOs, argv bytes). `CASES` counts every case that ran.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import stat
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.demos import DEMOS, from_inputs, to_csv
from app.demos.sampling import MAX_SAMPLES
from app.hexapod.gait import GAITS
from app.hexapod.robotfile import default_robot_path
from app.hexapod.settings import SETTINGS
from app.hexapod.theta3 import POLICIES
from app.kinematics import Leg
from app.legfile import RANGES, default_leg_path

ANTLEG = str(Path(sys.executable).parent / "antleg")
CASE_GUARD_S = 30.0
"""A case still running after this long counts as a hang (far beyond any case's real cost)."""
CASES: Counter[str] = Counter()


def fuzz(cases: int) -> settings:
    """Hypothesis settings of a fuzz test: `cases` examples, no per-example deadline."""
    return settings(
        max_examples=cases,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )


class Hang(BaseException):
    """Raised by the guard's alarm; a BaseException so that no `except Exception` swallows it."""


@contextlib.contextmanager
def _guard(seconds: float) -> Iterator[None]:
    def ring(signum: int, frame: object) -> None:
        raise Hang(f"no answer within {seconds:g} s")

    # pytest-timeout may be using the same timer: hand its remaining time back afterwards.
    previous = signal.signal(signal.SIGALRM, ring)
    outer, _ = signal.setitimer(signal.ITIMER_REAL, seconds)
    began = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        if outer > 0.0:
            signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - began), 1e-3))


def run(argv: list[str]) -> tuple[int, str, str]:
    """`main(argv)` in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), _guard(CASE_GUARD_S):
            code = main(argv)
    except Hang as exc:
        raise AssertionError(f"{argv!r} hung: {exc}") from None
    return code, out.getvalue(), err.getvalue()


def assert_refused(code: int, err: str, command: str | None, argv: object) -> None:
    """Exit status 2 and one line naming the command, no traceback."""
    prefix = f"antleg {command}: error: " if command else "antleg"
    assert code == 2, f"{argv!r}: exit {code}, stderr {err!r}"
    assert err.endswith("\n") and err.count("\n") == 1, f"{argv!r}: not one line: {err!r}"
    assert "Traceback" not in err and "internal error" not in err, f"{argv!r}: {err!r}"
    assert err.startswith(prefix), f"{argv!r}: {err!r} does not start with {prefix!r}"


def assert_clean(code: int, err: str, command: str, argv: object) -> None:
    """Either success with a silent stderr, or a refusal as `assert_refused` wants."""
    if code == 0:
        assert err == "", f"{argv!r}: exit 0 but stderr {err!r}"
    else:
        assert_refused(code, err, command, argv)


# --------------------------------------------------------------------------------- leg files
LEG_TEXT = default_leg_path().read_text()
SERVO_KEYS = ("stiffness_nm_per_deg", "top_speed_deg_s", "deadband_us")
"""The leg file's optional `[servo]` table (the physics' servo model)."""
TABLE_OF = {
    **dict.fromkeys(
        ("femur_mm", "tibia_mm", "crank_mm", "femur_neutral_deg", "knee_neutral_deg"), "geometry"
    ),
    **dict.fromkeys(("stroke_deg", "torque_nm", "slew_us_per_s"), "limits"),
}


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


def _set(table: str, key: str, value: str) -> str:
    """The default leg file with `key = value` in `[table]` (replacing it if present)."""
    lines = LEG_TEXT.splitlines()
    start = lines.index(f"[{table}]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start + 1 : end] if ln.split("=")[0].strip() != key]
    return "\n".join([*lines[: start + 1], f"{key} = {value}", *body, *lines[end:]]) + "\n"


def _out_of_range(key: str) -> st.SearchStrategy[object]:
    lo, hi, _ = RANGES[key]
    below = st.floats(max_value=lo, exclude_max=True, allow_nan=False, allow_infinity=True)
    above = st.floats(min_value=hi, exclude_min=True, allow_nan=False, allow_infinity=True)
    if key == "controller_channel":
        return st.integers(max_value=-1) | st.integers(min_value=int(hi) + 1, max_value=2**70)
    wrong_type = st.sampled_from(["'long'", "true", "{ a = 1 }", "2020-01-01", "[[1]]"])
    return st.one_of(below, above, st.just(math.nan), wrong_type.map(lambda s: _Raw(s)))


class _Raw(str):
    """A TOML literal written as it is."""


def _render(value: object) -> str:
    return str(value) if isinstance(value, _Raw) else _toml(value)


@st.composite
def bad_numbers(draw: st.DrawFn) -> tuple[str, str]:
    """A leg file with one number outside its physical envelope (or of the wrong type)."""
    key = draw(st.sampled_from(sorted(RANGES)))
    value = _render(draw(_out_of_range(key)))
    if key in SERVO_KEYS:  # the default leg file has no [servo] table: add one
        return f"{LEG_TEXT}\n[servo]\n{key} = {value}\n", key
    if key in TABLE_OF:
        table = TABLE_OF[key]
        if key in ("stroke_deg", "torque_nm") and draw(st.booleans()):
            good = "30.0" if key == "stroke_deg" else "0.01"
            slot = draw(st.integers(0, 3))
            value = "[" + ", ".join(value if i == slot else good for i in range(4)) + "]"
    else:
        table = f"channel.{draw(st.integers(1, 4))}"
    return _set(table, key, value), key


BROKEN = st.sampled_from(
    [
        "[geometry\n",  # syntax
        "femur_mm = \n",
        "a = " + "[" * 3000 + "]" * 3000 + "\n",  # deep nesting
        "x = { " * 600 + "}" * 600 + "\n",
        "[geometry]\nfemur_mm = 1\nfemur_mm = 2\n",  # duplicate key
        "[channel.2]\ncontroller_channel = 0\n",  # channel 0 used twice
        "[channel.1]\ncontroller_channel = 0\nmin_pulse_us = 1800\nmax_pulse_us = 1200\n",
        "[channel.1]\ncontroller_channel = 0\ntrim_us = 450\n",  # home beyond max
        "[channel.1]\ncontroller_channel = 0\ndirection = 2\n",
        "[channel.5]\ncontroller_channel = 4\n",
        "[limits]\nstroke_deg = [30, 30]\n",
        "[limits]\nstroke_deg = []\n",
        "[geometry]\nwingspan_mm = 3\n",
        "colour = 'red'\n",
        "source = 'x'\n",
        "digest = 'x'\n",
        'name = ""\n',
        'name = "tab\\there"\n',
        "name = " + json.dumps("n" * 300) + "\n",
        "[urdf]\n",
        '[urdf]\npath = ""\n',
        '[urdf]\npath = "nowhere.urdf"\nfoot_link = ""\n',
        "\ufeff\x00\x01",
    ]
)


@st.composite
def junk_leg(draw: st.DrawFn) -> bytes:
    """Bytes that are no leg file: binary junk, non-UTF-8, or valid text cut or spliced at random."""
    kind = draw(st.sampled_from(["binary", "latin1", "cut", "splice"]))
    if kind == "binary":
        return b"\xff\xfe" + draw(st.binary(min_size=1, max_size=200))
    if kind == "latin1":
        return LEG_TEXT.replace("paper leg", "b\xe9in").encode("latin-1")
    if kind == "cut":
        # Cut inside a value or a table name: the rest of the file no longer parses.
        cut = draw(
            st.sampled_from([LEG_TEXT.index(s) + 4 for s in ("[geometry]", 'name = "', "[channel.3]")])
        )
        return LEG_TEXT[:cut].encode()
    garbage = draw(st.sampled_from(["= = =", "[[", "]]", "'''", '"', "x = [1, 'a'", "\\u0000"]))
    at = draw(st.sampled_from([LEG_TEXT.index("[limits]"), LEG_TEXT.index("[channel.1]")]))
    return (LEG_TEXT[:at] + garbage + "\n" + LEG_TEXT[at:]).encode()


LEG_COMMANDS = [
    ["fk", "0", "0", "0", "0"],
    ["ik", "10", "5", "-40", "--json"],
    ["play", "phase3-pitch", "--check"],
    ["workspace", "--step", "20"],
    ["simboard", "--baud", "0"],
    ["serve", "--port", "0"],
    ["bench", "--only", "kinematics", "--quick"],
]
"""Commands that read the leg file before anything else (each is safe only with a bad one)."""


@fuzz(250)
@given(
    case=st.one_of(bad_numbers(), BROKEN.map(lambda t: (t, "file"))), command=st.sampled_from(LEG_COMMANDS)
)
def test_fuzz_bad_leg_files(tmp_path_factory, case, command):
    text, what = case
    path = tmp_path_factory.mktemp("leg") / "leg.toml"
    path.write_text(text, encoding="utf-8")
    argv = [*command, "--leg", str(path)]
    code, _, err = run(argv)
    CASES["leg file"] += 1
    assert_refused(code, err, command[0], (what, text[-200:], argv))
    assert str(path) in err


@fuzz(100)
@given(data=junk_leg(), command=st.sampled_from(LEG_COMMANDS[:4]))
def test_fuzz_leg_files_that_are_not_text_or_not_toml(tmp_path_factory, data, command):
    path = tmp_path_factory.mktemp("leg") / "leg.toml"
    path.write_bytes(data)
    code, _, err = run([*command, "--leg", str(path)])
    CASES["leg file"] += 1
    assert_refused(code, err, command[0], data[:200])


@st.composite
def valid_extreme_leg(draw: st.DrawFn) -> str:
    """A leg file inside the envelope, its numbers often at the ends of their ranges."""

    def number(key: str) -> float:
        lo, hi, _ = RANGES[key]
        return draw(st.one_of(st.sampled_from([float(lo), float(hi)]), st.floats(float(lo), float(hi))))

    lines = ["[geometry]"]
    lines += [f"{k} = {number(k)!r}" for k in ("femur_mm", "tibia_mm", "crank_mm", "femur_neutral_deg")]
    lines += [f"knee_neutral_deg = {number('knee_neutral_deg')!r}", "[limits]"]
    lines += [f"{k} = {number(k)!r}" for k in ("stroke_deg", "torque_nm", "slew_us_per_s")]
    for n in range(1, 5):
        low = draw(st.floats(500.0, 2400.0))
        high = draw(st.floats(low + 1.0, 2500.0))
        centre = draw(st.floats(low, high))
        lines += [
            f"[channel.{n}]",
            f"controller_channel = {n - 1}",
            f"direction = {draw(st.sampled_from([1, -1]))}",
            f"gear_ratio = {number('gear_ratio')!r}",
            f"us_per_servo_deg = {number('us_per_servo_deg')!r}",
            f"min_pulse_us = {low!r}",
            f"max_pulse_us = {high!r}",
            f"centre_pulse_us = {centre!r}",
        ]
    return "\n".join(lines) + "\n"


@fuzz(60)
@given(
    text=valid_extreme_leg(),
    # Not the workspace: on a metre-long leg it is minutes of legitimate work (within its cap).
    command=st.sampled_from(
        [["fk", "1", "-1", "1", "-1"], ["ik", "10", "5", "-40"], ["play", "circle-xz", "--check"]]
    ),
)
def test_fuzz_legs_at_the_ends_of_the_envelope(tmp_path_factory, text, command):
    """A leg file the envelope admits never crashes a command: it answers or refuses in one line."""
    path = tmp_path_factory.mktemp("leg") / "leg.toml"
    path.write_text(text)
    code, _, err = run([*command, "--leg", str(path)])
    CASES["leg file"] += 1
    assert_clean(code, err, command[0], text)


def test_outputs_never_open_special_files(tmp_path):
    """Every file a command writes refuses a FIFO (opening it would block), a device or a folder."""
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    fifo_ply = tmp_path / "out.ply"
    os.mkfifo(fifo_ply)
    outputs = [
        (["play", "line-z", "--check", "--export"], "play", (fifo, "/dev/null", tmp_path)),
        (["play", "line-z", "--check", "--record"], "play", (fifo, "/dev/null", tmp_path)),
        (["hexapod", "play", "--duration", "0.5", "--export"], "hexapod play", (fifo, "/dev/null", tmp_path)),
        (["workspace", "--step", "4", "--export"], "workspace", (fifo_ply,)),
    ]
    for argv, command, paths in outputs:
        for path in paths:
            code, _, err = run([*argv, str(path)])
            CASES["output file"] += 1
            assert_refused(code, err, command, path)
            assert "not a" in err or "folder" in err, err
    assert fifo.exists() and os.path.exists("/dev/null") and stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_special_and_missing_leg_files(tmp_path):
    fifo = tmp_path / "leg.fifo"
    os.mkfifo(fifo)
    unreadable = tmp_path / "secret.toml"
    unreadable.write_text("")
    unreadable.chmod(0)
    big = tmp_path / "big.toml"
    big.write_text("#" * (2 << 20))
    paths = [
        fifo,
        "/dev/zero",
        "/dev/null",
        tmp_path,
        tmp_path / "nope.toml",
        "x" * 5000,
        f"{tmp_path}/a/b/c.toml",
    ]
    paths += [big, "a\0b.toml", tmp_path / "line\nbreak.toml"]
    if os.geteuid() != 0:  # root reads anything
        paths.append(unreadable)
    for path in paths:
        for command in LEG_COMMANDS:
            code, _, err = run([*command, "--leg", str(path)])
            CASES["leg file"] += 1
            assert_refused(code, err, command[0], path)


# --------------------------------------------------------------------------------- arguments
NOT_A_NUMBER = st.sampled_from(["x", "", "1,5", "0x10", "--", "1e", "½", "nan(1)", "+-1", "1_0_", "1 2"])
NON_FINITE = st.sampled_from(["nan", "inf", "-inf", "NaN", "Infinity", "1e999", "-1e400"])
FINITE = st.floats(allow_nan=False, allow_infinity=False).map(repr)
ANY_NUMBER = st.one_of(FINITE, NON_FINITE, st.integers(-(10**30), 10**30).map(str))


def _unknown_option() -> st.SearchStrategy[list[str]]:
    return st.sampled_from([["--bogus"], ["--leg"], ["-x"], ["--json=3"], ["extra", "args"]])


@st.composite
def bad_argv(draw: st.DrawFn) -> tuple[list[str], str | None]:
    """An argument vector that must be refused, and the command its error must name."""
    kind = draw(
        st.sampled_from(
            ["fk", "ik", "workspace", "urdf", "play", "serve", "simboard", "ports", "bench", "top", "unknown"]
        )
    )
    if kind == "fk":
        values = draw(st.lists(st.one_of(FINITE, NON_FINITE, NOT_A_NUMBER), min_size=4, max_size=4))
        bad = draw(st.integers(0, 3))
        # One of them is beyond reach, not finite, or not a number (or one is missing).
        values[bad] = draw(st.one_of(NON_FINITE, NOT_A_NUMBER, st.floats(181, 1e300).map(repr)))
        argv = ["fk", *values]
        if draw(st.booleans()):
            argv = argv[: draw(st.integers(1, 4))]
        return argv + draw(st.sampled_from([[], ["--json"]])), "fk"
    if kind == "ik":
        xyz = draw(st.lists(FINITE, min_size=3, max_size=3))
        bad = draw(st.integers(0, 3))
        # A coordinate 200 mm or more from the hip is out of reach; θ3 is bad only when no number.
        far = st.floats(200, 1e300).flatmap(lambda x: st.sampled_from([repr(x), repr(-x)]))
        token = draw(
            st.one_of(NON_FINITE, NOT_A_NUMBER, far) if bad < 3 else st.one_of(NON_FINITE, NOT_A_NUMBER)
        )
        argv = ["ik", *xyz, "--theta3", "0"]
        argv[1 + bad if bad < 3 else 5] = token
        return argv + draw(st.sampled_from([[], ["--json"]])), "ik"
    if kind == "workspace":
        option = draw(st.sampled_from(["--step", "--theta3-step", "--reading", "--export"]))
        if option == "--step":
            value = draw(
                st.one_of(
                    st.floats(max_value=0.0).map(repr),
                    st.floats(min_value=100.0).map(repr),  # coarser than the whole reach
                    st.floats(min_value=1e-12, max_value=0.15).map(
                        repr
                    ),  # too many grid points (finest 0.156)
                    NON_FINITE,
                    NOT_A_NUMBER,
                )
            )
        elif option == "--theta3-step":
            value = draw(
                st.one_of(
                    st.floats(max_value=0.0999).map(repr), st.floats(min_value=180.001).map(repr), NON_FINITE
                )
            )
        elif option == "--reading":
            value = draw(
                st.text(min_size=1, max_size=8).filter(lambda s: s not in ("theta3", "channel3", "both"))
            )
        else:
            value = draw(
                st.sampled_from(
                    [
                        "cloud.txt",
                        "/nonexistent/cloud.ply",
                        "/proc/cloud.ply",
                        "x" * 300 + ".ply",
                        "/",
                        ".ply/",
                    ]
                )
            )
        return ["workspace", "--step", "30", option, value], "workspace"
    if kind == "urdf":
        out = draw(st.sampled_from(["/dev/null", "x" * 300, "/proc/1/nope", str(default_leg_path()), "a\0b"]))
        return ["urdf", "--out", out], "urdf"
    if kind == "play":
        return draw(bad_play()), "play"
    if kind == "serve":
        if draw(st.booleans()):
            port = draw(
                st.one_of(st.integers(max_value=-1), st.integers(min_value=65536)).map(str) | NOT_A_NUMBER
            )
            extra = draw(st.sampled_from([[], ["--policy", "greedy"], ["--protocol", "can"]]))
            return ["serve", "--port", port, *extra], "serve"
        # A free port, and an access rule the app refuses before it binds anything.
        bad = draw(
            st.one_of(
                st.tuples(st.just("--token"), st.text(max_size=15).filter(lambda t: t[:1] != "-")),
                st.tuples(st.just("--token"), st.just("x" * 20 + "!")),
                st.tuples(
                    st.just("--allow-origin"),
                    st.sampled_from(
                        ["notaurl", "ftp://x", "http://", "http://h:99999", "null", "http://h/path"]
                    ),
                ),
            )
        )
        return ["serve", "--port", "0", *bad], "serve"
    if kind == "simboard":
        return [
            "simboard",
            *draw(st.sampled_from([["--protocol", "can"], ["--baud", "x"], ["--baud", "1.5"]])),
        ], ("simboard")
    if kind == "ports":
        return ["ports", *draw(_unknown_option())], "ports"
    if kind == "bench":
        return [
            "bench",
            *draw(st.sampled_from([["--only", "gpu"], ["--only"], ["--bogus"], ["--leg"]])),
        ], "bench"
    if kind == "top":
        return [
            draw(st.text(min_size=1, max_size=12).filter(lambda s: s not in _COMMAND_NAMES and s[:1] != "-"))
        ], None
    command = draw(st.sampled_from(sorted(_COMMAND_NAMES - {"serve", "simboard", "bench", "ports"})))
    return [command, *draw(_unknown_option())], command


_COMMAND_NAMES = {"serve", "fk", "ik", "workspace", "urdf", "play", "simboard", "ports", "bench"}
SET_NAMES = sorted({p.name for spec in DEMOS.values() for p in spec.params})


@st.composite
def bad_play(draw: st.DrawFn) -> list[str]:
    """`antleg play ... --check` with one argument that must be refused."""
    demo = draw(st.sampled_from(sorted(DEMOS)))
    kind = draw(
        st.sampled_from(["duration", "rate", "set", "set-size", "demo", "keyframes", "export", "hardware"])
    )
    argv = ["play", demo, "--check"]
    if kind == "hardware":
        return [*argv, *draw(st.sampled_from([["--arm"], ["--failsafe", "limp"], ["--protocol", "can"]]))]
    if kind == "duration":
        value = draw(
            st.one_of(st.floats(max_value=-1e-9).map(repr), NON_FINITE, st.floats(2001.0, 1e308).map(repr))
        )
        return [*argv, "--duration", value]
    if kind == "rate":
        value = draw(
            st.one_of(st.floats(max_value=0.999).map(repr), st.floats(1000.001).map(repr), NON_FINITE)
        )
        return [*argv, "--rate", value]
    if kind == "set":
        item = draw(
            st.one_of(
                st.text(max_size=12).filter(lambda s: "=" not in s),  # no '='
                st.sampled_from(SET_NAMES).map(lambda n: f"{n}=x"),
                st.sampled_from(SET_NAMES).map(lambda n: f"{n}=nan"),
                st.sampled_from(SET_NAMES).map(lambda n: f"{n}=inf"),
                st.just("no_such_parameter=1"),
            )
        )
        return [*argv, "--set", item]
    if kind == "set-size":
        # A period or frequency that makes one period longer than any trajectory may be.
        name, value = draw(
            st.one_of(
                st.tuples(st.just("period_s"), st.floats(2001.0, 1e308)),
                st.tuples(st.just("frequency_hz"), st.floats(1e-300, 4.9e-4)),
                st.tuples(st.just("radius_mm"), st.floats(31.0, 1e308)),
                st.tuples(st.just("amplitude_deg"), st.floats(35.0, 1e300)),
                st.tuples(st.just("half_length_mm"), st.floats(40.0, 1e308)),
            )
        )
        if name not in {p.name for p in DEMOS[demo].params}:
            name = "no_such_parameter"
        return [*argv, "--set", f"{name}={value!r}"]
    if kind == "demo":
        name = draw(st.text(min_size=1, max_size=40).filter(lambda s: s not in DEMOS and s[:1] != "-"))
        return ["play", name, "--check"]
    if kind == "keyframes":
        return [*argv, "--keyframes"]
    target = draw(st.sampled_from(["/nonexistent/x.csv", "/proc/x.csv", "/", "x" * 300 + ".csv"]))
    return [*argv, "--export", target]


@fuzz(500)
@given(case=bad_argv())
def test_fuzz_bad_arguments(case):
    argv, command = case
    code, _, err = run(argv)
    CASES["arguments"] += 1
    assert_refused(code, err, command, argv)


@fuzz(150)
@given(
    values=st.lists(st.floats(-60, 60).map(lambda x: f"{x:.3f}"), min_size=4, max_size=4),
    as_json=st.booleans(),
)
def test_fuzz_fk_and_ik_in_range(values, as_json):
    """Plausible numbers: reachable or not, the answer is clean, and fk → ik agree."""
    argv = ["fk", *values] + (["--json"] if as_json else [])
    code, out, err = run(argv)
    CASES["arguments"] += 1
    assert_clean(code, err, "fk", argv)
    if as_json:
        record = json.loads(out)
        assert record["reachable"] is (code == 0)
        if code == 0:
            x, y, z = record["foot_mm"]
            argv = ["ik", repr(x), repr(y), repr(z), "--theta3", repr(record["theta3_deg"]), "--json"]
            code2, _, err2 = run(argv)
            CASES["arguments"] += 1
            assert_clean(code2, err2, "ik", argv)


# --------------------------------------------------------------------------------- CSV files
LEG = Leg()
CSV_TEXT = to_csv(DEMOS["phase3-pitch"].trajectory(LEG, rate_hz=10.0), LEG)
CSV_LINES = CSV_TEXT.splitlines()


@st.composite
def bad_csv(draw: st.DrawFn) -> tuple[str, bytes]:
    """A valid export with one change that makes it wrong."""
    lines = list(CSV_LINES)
    row = draw(st.integers(1, len(lines) - 1))
    fields = lines[row].split(",")
    kind = draw(
        st.sampled_from(
            [
                "not-a-number",
                "non-finite",
                "fields",
                "header",
                "order",
                "derived",
                "stroke",
                "bytes",
                "quote",
                "empty",
                "header-only",
                "blank",
                "huge-field",
            ]
        )
    )
    if kind == "not-a-number":
        col = draw(st.integers(0, len(fields) - 1))
        fields[col] = draw(
            st.text(max_size=10).filter(
                lambda s: (
                    not _is_float(s) and "," not in s and "\n" not in s and "\r" not in s and '"' not in s
                )
            )
        )
        lines[row] = ",".join(fields)
    elif kind == "non-finite":
        fields[draw(st.integers(0, len(fields) - 1))] = draw(NON_FINITE)
        lines[row] = ",".join(fields)
    elif kind == "fields":
        lines[row] = (
            ",".join(fields[: draw(st.integers(1, len(fields) - 1))])
            if draw(st.booleans())
            else lines[row] + ",1"
        )
    elif kind == "header":
        names = lines[0].split(",")
        names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(["", "time", "x", "t_ms"]))
        lines[0] = ",".join(names)
    elif kind == "order":
        other = draw(st.integers(1, len(lines) - 1).filter(lambda r: r != row))
        lines[row], lines[other] = lines[other], lines[row]
    elif kind == "derived":
        col = draw(st.integers(5, len(fields) - 1))
        fields[col] = f"{float(fields[col]) + draw(st.floats(0.5, 1e6)):.6f}"
        lines[row] = ",".join(fields)
    elif kind == "stroke":
        # An input past the stroke, its derived columns made consistent: the check refuses it.
        q = [float(f) for f in fields[1:5]]
        q[draw(st.integers(0, 3))] = draw(st.floats(34.5, 170.0))
        lines = [lines[0], *_consistent_rows([q])]
    elif kind == "bytes":
        return kind, CSV_TEXT.encode()[: draw(st.integers(0, 100))] + b"\xff\xfe\x00" + CSV_TEXT.encode()[
            100:
        ]
    elif kind == "quote":
        lines[row] = '"' + lines[row]
    elif kind == "empty":
        return kind, b""
    elif kind == "header-only":
        lines = lines[:1]
    elif kind == "blank":
        lines.insert(row, "")
    else:  # a field beyond the csv module's limit
        fields[0] = "1" * 200_000
        lines[row] = ",".join(fields)
    return kind, ("\n".join(lines) + "\n").encode()


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _consistent_rows(inputs_deg: list[list[float]]) -> list[str]:
    q = np.radians(np.array(inputs_deg))
    traj = from_inputs(LEG, np.arange(len(q)) * 0.1, q)
    # to_csv refuses nothing that is finite: it writes what the trajectory holds.
    return to_csv(traj, LEG).splitlines()[1:]


@fuzz(300)
@given(case=bad_csv(), keyframes=st.booleans())
def test_fuzz_bad_csv_files(tmp_path_factory, case, keyframes):
    kind, data = case
    # Keyframes are replayed through the IK, which may reach a taught pose on its other branch;
    # a pose past the stroke is refused as such only when the rows themselves are played.
    keyframes = keyframes and kind != "stroke"
    path = tmp_path_factory.mktemp("csv") / "take.csv"
    path.write_bytes(data)
    argv = ["play", str(path), "--check"] + (["--keyframes"] if keyframes else [])
    code, _, err = run(argv)
    CASES["csv"] += 1
    assert_refused(code, err, "play", data[:300])


def test_the_unchanged_csv_plays(tmp_path):
    """The fuzzer's starting point is valid: each refusal above comes from its one change."""
    path = tmp_path / "take.csv"
    path.write_text(CSV_TEXT)
    code, out, err = run(["play", str(path), "--check"])
    CASES["csv"] += 1
    assert code == 0 and err == "" and "21 samples" in out


def test_a_csv_longer_than_any_trajectory(tmp_path):
    row = ",".join(CSV_LINES[1].split(",")[1:])
    body = "".join(f"{i * 0.001:.6f},{row}\n" for i in range(MAX_SAMPLES + 1))
    path = tmp_path / "long.csv"
    path.write_text(CSV_LINES[0] + "\n" + body)
    code, _, err = run(["play", str(path), "--check"])
    CASES["csv"] += 1
    assert_refused(code, err, "play", "long.csv")
    assert f"more than the {MAX_SAMPLES} samples" in err


def test_special_csv_files(tmp_path):
    fifo = tmp_path / "take.csv"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    for path in (fifo, folder, tmp_path / "missing.csv", "x" * 300 + ".csv"):
        code, _, err = run(["play", str(path), "--check"])
        CASES["csv"] += 1
        assert_refused(code, err, "play", path)


# --------------------------------------------------------------------------------- hexapod
ROBOT_TEXT = default_robot_path().read_text()
ROBOT_NUMBERS: dict[tuple[str, str], tuple[float, float, bool, int]] = {
    ("body", "mass_g"): (0.0, 1e5, False, 0),
    ("body", "com_mm"): (-1000.0, 1000.0, False, 3),
    ("body", "length_mm"): (0.0, 1000.0, True, 0),
    ("stance", "height_mm"): (0.0, 1000.0, True, 0),
    ("stance", "foot_mm"): (-1000.0, 1000.0, False, 2),
    ("leg", "position_mm"): (-1000.0, 1000.0, False, 3),
    ("leg", "yaw_deg"): (-180.0, 180.0, False, 0),
    ("leg", "mass_g"): (0.0, 1e4, True, 0),
    ("leg", "stance_foot_mm"): (-1000.0, 1000.0, False, 2),
}
"""(table, key): (low, high, low excluded, vector length or 0) of the robot file's numbers."""


def _robot_set(table: str, key: str, value: str, *, leg: int = 0) -> str:
    """The default robot file with `key = value` in `[table]` (or in the `leg`-th `[[leg]]`)."""
    lines = ROBOT_TEXT.splitlines()
    header = "[[leg]]" if table == "leg" else f"[{table}]"
    start = [i for i, ln in enumerate(lines) if ln == header][leg if table == "leg" else 0]
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start + 1 : end] if ln.split("=")[0].strip() != key]
    return "\n".join([*lines[: start + 1], f"{key} = {value}", *body, *lines[end:]]) + "\n"


@st.composite
def bad_robot_numbers(draw: st.DrawFn) -> str:
    """A robot file with one number not finite, outside its range or of the wrong type."""
    table, key = draw(st.sampled_from(sorted(ROBOT_NUMBERS)))
    lo, hi, open_lo, size = ROBOT_NUMBERS[(table, key)]
    below = st.floats(max_value=lo, exclude_max=not open_lo, allow_nan=False)
    above = st.floats(min_value=hi, exclude_min=True, allow_nan=False)
    wrong = st.sampled_from(["'long'", "true", "{ a = 1 }", "2020-01-01", "[[1]]"]).map(_Raw)
    value = _render(draw(st.one_of(below, above, st.just(math.nan), wrong)))
    if size:
        good = ["0.0"] * size
        good[draw(st.integers(0, size - 1))] = value
        value = draw(st.sampled_from(["[" + ", ".join(good) + "]", "[" + ", ".join(good[:-1]) + "]"]))
    return _robot_set(table, key, value, leg=draw(st.integers(0, 5)))


BROKEN_ROBOTS = st.sampled_from(
    [
        _robot_set("boards", "protocol", '"can"'),
        _robot_set("boards", "protocol", "7"),
        _robot_set("boards", "port", '"/dev/ttyUSB0"'),  # native boards have a port per leg
        _robot_set("boards", "wires", "3"),
        _robot_set("leg", "channel_offset", "4"),  # native: one board per leg
        _robot_set("leg", "channel_offset", "-1"),
        _robot_set("leg", "channel_offset", "32"),
        _robot_set("leg", "channel_offset", "1.5"),
        _robot_set("boards", "protocol", '"maestro"'),  # every leg on channels 0..3
        _robot_set("leg", "mirrored", '"yes"'),
        _robot_set("leg", "name", "3"),
        _robot_set("leg", "leg_file", '"no_such_leg.toml"'),
        _robot_set("leg", "leg_file", '"."'),  # a folder
        _robot_set("leg", "leg_file", '"/dev/zero"'),
        _robot_set("leg", "leg_file", '"a\\u0000b.toml"'),
        _robot_set("leg", "leg_file", "1"),
        _robot_set("leg", "knee", "1"),
        ROBOT_TEXT.replace('name = "paper hexapod"', 'leg_file = "/nonexistent/leg.toml"'),
        ROBOT_TEXT[: ROBOT_TEXT.rindex("[[leg]]")],  # five legs
        ROBOT_TEXT + '[[leg]]\nname = "seventh"\n',
        ROBOT_TEXT.replace("[body]", "[body]\nmass_g = 1\n"),  # duplicate key
        ROBOT_TEXT.replace("[stance]", "[stance\n"),
        "source = 'x'\n" + ROBOT_TEXT,
        "legs = []\n" + ROBOT_TEXT,
        "leg = 3\n",
        "a = " + "[" * 3000 + "]" * 3000 + "\n",  # deep nesting
        "x = { " * 600 + "}" * 600 + "\n",
        "",
        "\ufeff\x00\x01",
    ]
)
ROBOT_COMMANDS = [
    ["hexapod", "describe"],
    ["hexapod", "describe", "--json"],
    ["hexapod", "check", "--gait", "tripod"],
    ["hexapod", "play", "--duration", "0.1"],
    ["hexapod", "--port", "0"],
]
"""Commands that read the robot file before anything else (each is safe only with a bad one)."""


def _command(argv: list[str]) -> str:
    """The command an error names: `hexapod`, or `hexapod check` for its actions."""
    action = next((a for a in argv[1:] if a in ("check", "play", "describe")), None)
    return f"hexapod {action}" if action else "hexapod"


@fuzz(150)
@given(
    text=st.one_of(bad_robot_numbers(), BROKEN_ROBOTS),
    command=st.sampled_from(ROBOT_COMMANDS),
    spelled=st.booleans(),
)
def test_fuzz_bad_robot_files(tmp_path_factory, text, command, spelled):
    path = tmp_path_factory.mktemp("robot") / "robot.toml"
    path.write_text(text, encoding="utf-8")
    # `--robot` after the action, or before it on `antleg hexapod` itself.
    argv = [*command, "--robot", str(path)] if spelled else [*command[:1], "--robot", str(path), *command[1:]]
    code, _, err = run(argv)
    CASES["robot file"] += 1
    assert_refused(code, err, _command(command), (text[-300:], argv))
    assert str(path) in err


def test_special_and_missing_robot_files(tmp_path):
    fifo = tmp_path / "robot.fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    big.write_text("#" * (2 << 20))
    paths = [fifo, "/dev/zero", "/dev/null", tmp_path, tmp_path / "nope.toml", "x" * 5000, big, "a\0b"]
    for path in paths:
        for command in (["hexapod", "describe"], ["hexapod", "check"], ["hexapod", "--port", "0"]):
            for option in ("--robot", "--leg"):
                code, _, err = run([*command, option, str(path)])
                CASES["robot file"] += 1
                assert_refused(code, err, _command(command), (option, path))


SETTING_NAMES = sorted(SETTINGS)


@st.composite
def bad_hexapod(draw: st.DrawFn) -> list[str]:
    """`antleg hexapod check|play|describe|` with one argument that must be refused early."""
    action = draw(st.sampled_from(["check", "play"]))
    kind = draw(st.sampled_from(["set", "set-range", "gait", "policy", "duration", "rate", "other"]))
    argv = ["hexapod", action, "--gait", "tripod"]
    if kind == "set":
        item = draw(
            st.one_of(
                st.text(max_size=12).filter(lambda s: "=" not in s),
                st.sampled_from(SETTING_NAMES).map(lambda n: f"{n}=x"),
                st.sampled_from(SETTING_NAMES).flatmap(lambda n: NON_FINITE.map(lambda v: f"{n}={v}")),
                st.text(max_size=20).filter(lambda s: s.strip() not in SETTINGS).map(lambda s: f"{s}=1"),
            )
        )
        return [*argv, "--set", item]
    if kind == "set-range":
        name = draw(st.sampled_from(SETTING_NAMES))
        lo, hi, _ = SETTINGS[name]
        value = draw(st.one_of(st.floats(max_value=lo, exclude_max=True), st.floats(hi, exclude_min=True)))
        return [*argv, "--set", f"{name}={value!r}"]
    if kind == "gait":
        name = draw(st.text(min_size=1, max_size=20).filter(lambda s: s not in GAITS and s[:1] != "-"))
        return ["hexapod", action, "--gait", name]
    if kind == "policy":
        return [*argv, "--policy", draw(st.text(max_size=10).filter(lambda s: s not in POLICIES))]
    if kind == "other":
        return draw(
            st.sampled_from(
                [
                    ["hexapod", "describe", "--gait", "tripod"],
                    ["hexapod", "describe", "--bogus"],
                    ["hexapod", "fly"],
                    ["hexapod", "--port", "65536"],
                    ["hexapod", "--port", "-1"],
                    ["hexapod", "--port", "x"],
                    ["hexapod", "check", "--duration", "1"],
                    ["hexapod", "play", "--json"],
                    ["hexapod", "check", "--set"],
                    ["hexapod", "play", "--arm", "--serial"],
                ]
            )
        )
    argv = ["hexapod", "play", "--gait", "tripod"]
    if kind == "duration":
        value = draw(
            st.one_of(
                st.floats(max_value=0.0).map(repr), NON_FINITE, NOT_A_NUMBER, st.floats(3600.001).map(repr)
            )
        )
        if draw(st.booleans()):  # in range, but too many ticks at 1 kHz
            return [*argv, "--duration", repr(draw(st.floats(200.001, 3600.0))), "--rate", "1000"]
        return [*argv, "--duration", value]
    value = draw(
        st.one_of(
            st.floats(max_value=0.999).map(repr), st.floats(1000.001).map(repr), NON_FINITE, NOT_A_NUMBER
        )
    )
    return [*argv, "--rate", value]


@fuzz(200)
@given(argv=bad_hexapod())
def test_fuzz_bad_hexapod_arguments(argv):
    code, _, err = run(argv)
    CASES["hexapod arguments"] += 1
    assert_refused(code, err, _command(argv), argv)


# ------------------------------------------------------------------------- real processes
def _process(argv: list[str | bytes], **env: str) -> subprocess.CompletedProcess[bytes]:
    full_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONIOENCODING", "LANG", "LC_ALL")}
    full_env.update(env)
    return subprocess.run(
        [ANTLEG, *argv], capture_output=True, timeout=CASE_GUARD_S, env=full_env, check=False
    )


def process_cases(tmp: Path) -> list[tuple[list[str | bytes], dict[str, str], str | None]]:
    fifo = tmp / "leg.fifo"
    os.mkfifo(fifo)
    deep = tmp / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")
    ascii_env = {"LC_ALL": "C", "PYTHONIOENCODING": "ascii"}
    return [
        (["fk", "0", "0", "0", "0", "--leg", str(fifo)], {}, "fk"),  # would block forever
        (["play", "circle-xz", "--check", "--leg", "/dev/zero"], {}, "play"),  # would read 5 GB
        (["fk", "0", "0", "0", "0", "--leg", str(deep)], {}, "fk"),  # RecursionError
        (["workspace", "--theta3-step", "1e-9"], {}, "workspace"),  # 14 PiB
        (["workspace", "--step", "1e308"], {}, "workspace"),
        (["play", "circle-xz", "--duration", "1e6", "--check"], {}, "play"),  # 3.4 GB
        (["play", "phase1-abduction", "--set", "frequency_hz=1e-6", "--check"], {}, "play"),
        (["play", "circle-xz", "--set", "period_s=1e308", "--check"], {}, "play"),
        (["urdf", "--out", "x" * 300], {}, "urdf"),  # ENAMETOOLONG
        (["hexapod", "describe", "--robot", str(fifo)], {}, "hexapod describe"),  # would block forever
        (["hexapod", "check", "--robot", str(deep)], {}, "hexapod check"),  # RecursionError
        (["hexapod", "play", "--duration", "3600", "--rate", "1000"], {}, "hexapod play"),  # an hour
        (["ports", "--leg", "x.toml"], {}, "ports"),
        (["fk", "0", "0", "0", "0", "--leg", "/tmp/\u00e9t\u00e9/\u03b8.toml"], ascii_env, "fk"),
        (["play", b"\xff\xfe-demo", "--check"], ascii_env, "play"),  # argv bytes that are no UTF-8
        (["ik", "100", "0", "0"], ascii_env, "ik"),
    ]


def test_real_processes(tmp_path):
    for argv, env, command in process_cases(tmp_path):
        proc = _process(argv, **env)
        err = proc.stderr.decode("ascii") if env else proc.stderr.decode()  # ASCII out under ASCII
        CASES["process"] += 1
        assert_refused(proc.returncode, err, command, argv)


def test_output_encodes_under_an_ascii_locale():
    proc = _process(["play", "circle-xz", "--check"], LC_ALL="C", PYTHONIOENCODING="ascii")
    CASES["process"] += 1
    assert proc.returncode == 0 and proc.stderr == b""
    assert b"\\x" not in proc.stdout and b"\\u" not in proc.stdout  # plain ASCII: nothing escaped
    proc = _process(
        ["workspace", "--step", "10", "--reading", "theta3"], LC_ALL="C", PYTHONIOENCODING="ascii"
    )
    CASES["process"] += 1
    assert proc.returncode == 0 and proc.stderr == b"" and b"\\x" not in proc.stdout


# --------------------------------------------------------------------------------- hexapod sim


@st.composite
def bad_sim(draw: st.DrawFn) -> tuple[list[str], str | None]:
    """`antleg hexapod sim` with one argument (or `[servo]` key) refused before it simulates."""
    kind = draw(st.sampled_from(["servo", "body-mass", "dt", "cycles", "torque", "other"]))
    argv = ["hexapod", "sim", "--gait", "tripod"]
    if kind == "servo":
        key = draw(st.sampled_from(SERVO_KEYS))
        lo, hi, _ = RANGES[key]
        value = draw(
            st.one_of(
                NON_FINITE.filter(lambda v: v not in ("1e999", "-1e400")),
                st.floats(max_value=lo, exclude_max=True, allow_infinity=False).map(repr),
                st.floats(min_value=hi, exclude_min=True, allow_infinity=False).map(repr),
                st.sampled_from(['"fast"', "true", "[1.0]"]),
            )
        )
        return argv, f"{LEG_TEXT}\n[servo]\n{key} = {value.lower()}\n"
    option, lo, hi = {
        "body-mass": ("--body-mass", 0.0, 1e5),
        "dt": ("--dt", 1e-5, 0.002),
        "cycles": ("--cycles", 0.0, 50.0),
        "torque": ("--torque-scale", 0.01, 100.0),
        "other": ("", 0.0, 0.0),
    }[kind]
    if kind == "other":
        extra = draw(
            st.sampled_from(
                [
                    ["--sweep", "speed"],
                    ["--dt", "1e-5", "--cycles", "10"],  # 800 000 steps: past the cap
                    ["--seed", "-1"],
                    ["--seed", "x"],
                    ["--seeds", "0"],
                    ["--seeds", "65"],
                    ["--seed", str(2**63 - 1), "--seeds", "2"],  # a seed past 2**63-1
                    ["--export"],
                ]
            )
        )
        if extra == ["--export"]:  # one gait only
            return ["hexapod", "sim", "--export", "/tmp/never-written.csv"], None
        return [*argv, *extra], None
    value = draw(
        st.one_of(
            NON_FINITE,
            NOT_A_NUMBER,
            # 0 g is a body the robot file allows, and the physics simulates it (legs only).
            st.floats(max_value=lo, exclude_max=True, allow_nan=False).map(repr),
            st.floats(min_value=hi, exclude_min=True, allow_nan=False).map(repr),
        )
    )
    if kind == "cycles" and value in ("0.0", "-0.0"):
        value = "-1"
    return [*argv, option, value], None


@fuzz(60)
@given(case=bad_sim())
def test_fuzz_bad_sim_input(tmp_path_factory, case):
    argv, leg_text = case
    if leg_text is not None:
        path = tmp_path_factory.mktemp("leg") / "leg.toml"
        path.write_text(leg_text, encoding="utf-8")
        argv = [*argv, "--leg", str(path)]
    code, _, err = run(argv)
    CASES["hexapod sim"] += 1
    assert_refused(code, err, "hexapod sim", argv)


def test_sim_whose_state_turns_non_finite_is_one_line(tmp_path):
    leg = tmp_path / "stiff.toml"
    # A servo a million times too stiff at the coarsest step: the integration blows up.
    leg.write_text(
        LEG_TEXT.replace("slew_us_per_s = 4000.0", "slew_us_per_s = 4000.0\ntorque_nm = 100.0")
        + "\n[servo]\nstiffness_nm_per_deg = 1000.0\ntop_speed_deg_s = 100000.0\n"
    )
    argv = ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--dt", "0.002", "--leg", str(leg)]
    code, _, err = run(argv)
    CASES["hexapod sim"] += 1
    assert_refused(code, err, "hexapod sim", argv)
    assert "non-finite" in err


def test_at_least_a_thousand_cases_ran(request):
    """The suite's size is part of its promise: count what ran above (in file order)."""
    if request.config.option.keyword or request.session.testscollected < 10:
        pytest.skip("only part of the fuzz suite was selected")
    total = sum(CASES.values())
    print(f"\nfuzzed CLI cases: {total} ({dict(CASES)})")
    assert total >= 1000, dict(CASES)
