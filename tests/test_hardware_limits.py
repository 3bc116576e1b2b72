"""No pulse outside the limits, for any input, on any protocol; and nothing before ARM.

Hypothesis throws arbitrary floats (NaN, ±inf, huge, negative, tiny) and wrong shapes at every
public command path of the bridge (`command`, `command_pulses_us`, `arm`, `disarm`, `estop`),
for every protocol, with a simulated board on a real pty. Every pulse the board receives must be
0 (off) or inside its channel's calibrated [min, max], and before the first ARM nothing but off.
Also: each protocol's wire range refuses a leg file whose limits exceed it, and the Maestro
model decides between Set Target and Set Multiple Targets.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.boards.simboard import SimBoard
from app.hardware import HardwareError
from app.hardware.bridge import Bridge
from app.kinematics import Leg
from app.legfile import Hardware, LegFileError, default_leg_path, load_leg

PROTOCOLS = ("native", "maestro", "ssc32")
CONTROLLER = (3, 0, 2, 1)  # not the identity: the mapping is checked too
LIMITS = [
    (1000.0, 2000.0, 0.0, 1),
    (1250.0, 1700.0, 20.0, -1),
    (900.0, 2100.0, -35.5, 1),
    (1400.0, 1600.0, 0.0, -1),
]

wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
    st.floats(500.0, 2500.0),
    st.sampled_from([1e308, -1e308, 0.0, -0.0, 5e-324, 65536.0, 16384.0, 1e6]),
)
four = st.lists(wild, min_size=4, max_size=4)
op = st.one_of(
    st.tuples(st.just("command"), four),
    st.tuples(st.just("pulses"), four),
    st.tuples(st.sampled_from(["command", "pulses"]), st.lists(wild, min_size=0, max_size=6)),
    st.tuples(st.sampled_from(["arm", "disarm", "estop"]), st.just([])),
)


def odd_leg(folder: Path, **hardware: str) -> Leg:
    text = default_leg_path().read_text()
    for i, (lo, hi, trim, direction) in enumerate(LIMITS, start=1):
        head = f"[channel.{i}]"
        start = text.index(head)
        end = text.find("[channel.", start + 1)
        end = len(text) if end < 0 else end
        block = (
            f"{head}\ncontroller_channel = {CONTROLLER[i - 1]}\ndirection = {direction}\n"
            f"min_pulse_us = {lo}\nmax_pulse_us = {hi}\ntrim_us = {trim}\n\n"
        )
        text = text[:start] + block + text[end:]
    path = folder / "odd.toml"
    path.write_text(text)
    spec = load_leg(path)
    return Leg(msgspec.structs.replace(spec, hardware=Hardware(**hardware)))


def received(board: SimBoard) -> np.ndarray:
    return np.array(board.received_q, dtype=float).reshape(-1, 4)


def sync(board: SimBoard) -> None:
    """Wait until the board has taken a few more frames (everything sent before is in)."""
    n = sum(board.snapshot().frames.values())
    board.wait_for(lambda s: sum(s.frames.values()) >= n + 3, 10.0)


def apply(bridge: Bridge, ops: list[tuple[str, list[float]]], *, allow_arm: bool) -> None:
    for name, values in ops:
        if name in ("command", "pulses"):
            call = bridge.command if name == "command" else bridge.command_pulses_us
            if len(values) != 4:
                with pytest.raises(ValueError):
                    call(values)
            else:
                call(values)
        elif name == "arm" and allow_arm:
            bridge.arm()
        elif name == "disarm":
            bridge.disarm()
        elif name == "estop":
            bridge.estop()


@pytest.fixture(scope="module", params=PROTOCOLS)
def rig(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple]:
    leg = odd_leg(tmp_path_factory.mktemp("leg"), maestro_model="mini24")
    with SimBoard(request.param, channels=CONTROLLER, maestro_model="mini24") as board:
        bridge = Bridge(leg, rate_hz=200.0, slew_us_per_s=0.0)
        bridge.connect(board.path, protocol=request.param)
        yield request.param, leg, board, bridge
        bridge.close()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(before=st.lists(op, max_size=12), after=st.lists(op, min_size=1, max_size=20))
def test_no_pulse_outside_limits_and_nothing_before_arm(rig: tuple, before: list, after: list) -> None:
    protocol, leg, board, bridge = rig
    lo = np.ceil(leg.pulse_min_us * 4)
    hi = np.floor(leg.pulse_max_us * 4)
    bridge.estop()  # each example starts from a latched stop: nothing may go out until ARM
    # The stop itself must have landed (every output off) before counting: frames of the last
    # example still on their way would otherwise satisfy sync() ahead of it.
    board.wait_for(lambda s: not any(s.applied_us), 10.0)
    sync(board)
    start = len(board.received_q)
    apply(bridge, before, allow_arm=False)
    sync(board)
    early = received(board)[start:]
    assert np.all(early == 0), f"{protocol}: a pulse reached the board before ARM"
    bridge.arm()
    apply(bridge, after, allow_arm=True)
    sync(board)
    got = received(board)
    inside = (got >= lo) & (got <= hi)
    assert np.all(inside | (got == 0)), f"{protocol}: a pulse outside the calibrated limits was sent"
    applied = np.array(board.snapshot().applied_us)
    assert np.all(((applied >= leg.pulse_min_us) & (applied <= leg.pulse_max_us)) | (applied == 0))
    commanded = bridge.status().commanded_pulses_us
    assert commanded is None or all(np.isfinite(commanded))
    assert bridge.status().state not in ("FAULT", "RECONNECTING"), bridge.status().line


@pytest.mark.parametrize(
    ("protocol", "limits", "ok"),
    [
        ("ssc32", (500.0, 2500.0), True),
        ("ssc32", (499.0, 2000.0), False),
        ("ssc32", (1000.0, 2600.0), False),
        ("maestro", (64.0, 4095.75), True),
        ("maestro", (1000.0, 4096.0), False),
        ("native", (1000.0, 16383.75), True),
    ],
)
def test_each_protocol_refuses_limits_its_wire_cannot_carry(
    protocol: str, limits: tuple[float, float], ok: bool, tmp_path: Path
) -> None:
    text = default_leg_path().read_text().replace("min_pulse_us = 1100.0", f"min_pulse_us = {limits[0]}", 1)
    text = text.replace("max_pulse_us = 1900.0", f"max_pulse_us = {limits[1]}", 1)
    path = tmp_path / "leg.toml"
    path.write_text(text)
    if limits[0] >= 500.0 and limits[1] <= 2500.0:
        leg = Leg(load_leg(path))
    else:
        # The leg file is the first line: it keeps every pulse within 500..2500 µs ...
        with pytest.raises(LegFileError, match=r"pulse_us` must be a finite number within 500\.\.2500"):
            load_leg(path)
        # ... and the bridge's own per-wire check is the second, behind it.
        leg = _forced_limits(1, *limits)
    with SimBoard(protocol) as board, Bridge(leg) as bridge:
        if ok and protocol == "native" and limits[1] > 2500.0:
            # The wire carries it, the board does not: it refuses the CONFIG, so connect does.
            with pytest.raises(HardwareError, match=r"did not take its CONFIG \(refused \(status 2\)\)"):
                bridge.connect(board.path, protocol=protocol)
            assert board.snapshot().frames.get("ARM", 0) == 0
            return
        if ok:
            bridge.connect(board.path, protocol=protocol)
            return
        with pytest.raises(HardwareError) as info:
            bridge.connect(board.path, protocol=protocol)
        message = str(info.value)
        assert "\n" not in message and "channel 1" in message and protocol in message
        assert board.snapshot().frames == {}, "a refused leg file still talked to the board"


def _forced_limits(channel: int, min_us: float, max_us: float) -> Leg:
    """A leg whose channel has limits the leg file itself refuses (set past its checks)."""
    spec = load_leg()
    c = spec.channel.all()[channel - 1]
    msgspec.structs.force_setattr(c, "min_pulse_us", min_us)
    msgspec.structs.force_setattr(c, "max_pulse_us", max_us)
    return Leg(spec)


def test_non_finite_limits_refuse_at_connect_not_at_start(tmp_path: Path) -> None:
    leg = Leg()
    with pytest.raises(ValueError, match="max_pulse_us"):  # the leg file's own check comes first
        msgspec.structs.replace(leg.spec.channel.c2, max_pulse_us=float("inf"))
    broken = _forced_limits(2, 1100.0, float("inf"))
    with SimBoard("native") as board, Bridge(broken) as bridge:
        assert bridge.status().state == "DISCONNECTED"
        with pytest.raises(HardwareError, match="channel 2: pulse limits must be finite"):
            bridge.connect(board.path)
        assert not bridge.command([0.0, 0.0, 0.0, 0.0])
        assert board.snapshot().frames == {}


@pytest.mark.parametrize(("model", "multi"), [(None, False), ("micro6", False), ("mini12", True)])
def test_maestro_model_picks_the_target_command(model: str | None, multi: bool, tmp_path: Path) -> None:
    hardware = {} if model is None else {"maestro_model": model}
    leg = Leg(msgspec.structs.replace(Leg().spec, hardware=Hardware(**hardware)))
    board_model = model or "micro6"  # the command every Maestro knows must work on the smallest
    with SimBoard("maestro", maestro_model=board_model) as board, Bridge(leg, rate_hz=100.0) as bridge:
        bridge.connect(board.path, protocol="maestro")
        bridge.command(np.radians([5.0, 0.0, 0.0, 0.0]))
        bridge.arm()
        want = leg.pulses_us(np.radians([5.0, 0.0, 0.0, 0.0]))
        s = board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.5))
        assert ("0x9f" in s.frames) is multi and ("0x84" in s.frames) is not multi
        time.sleep(0.05)
        assert not bridge.status().board_errors, "the Maestro flagged a command it does not know"


def test_maestro_channels_beyond_the_model_refuse(tmp_path: Path) -> None:
    leg = odd_leg(tmp_path, maestro_model="micro6")  # fine: channels 0..3
    with SimBoard("maestro", channels=CONTROLLER, maestro_model="micro6") as board, Bridge(leg) as bridge:
        bridge.connect(board.path, protocol="maestro")
    text = default_leg_path().read_text().replace("controller_channel = 3", "controller_channel = 9")
    path = tmp_path / "far.toml"
    path.write_text(text + '\n[hardware]\nmaestro_model = "micro6"\n')
    with (
        Bridge(Leg(load_leg(path))) as bridge,
        pytest.raises(HardwareError, match=r"micro6 has channels 0\.\.5"),
    ):
        bridge.connect("loop://", protocol="maestro")
