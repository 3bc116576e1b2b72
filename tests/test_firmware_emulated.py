"""The ARM binary itself on the emulated STM32C011: the emulator's core, then the firmware's pins.

Two firmware images: a small test program (tests/emulator_fixture/fixture.c, cross-compiled
here) that exercises the emulator's exception model, SysTick, USART1, TIM3 and IWDG directly;
and the product firmware (`make -C firmware`), whose PWM compare registers show that clamp,
slew, E-STOP and the link watchdog reach the pins. The protocol itself is checked on the
emulated board by tests/test_native_conformance.py (kind "emulated").
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import serial

from app.boards.emulator.board import ELF, EmulatedBoard, build_elf
from app.boards.emulator.cortexm import EXC_SYSTICK, IRQ0
from app.boards.emulator.elf import Segment, load_segments
from app.boards.emulator.stm32c011 import GPIOB_BASE, RESET_FLAGS, SRAM_BASE, USART1_IRQ, Stm32c011
from app.cli import main
from app.hardware import HardwareError, native
from app.hardware.bridge import Bridge
from app.hardware.native import Ack, AckStatus, BoardConfig, Failsafe, MsgType, Telemetry
from app.kinematics import Leg

FIXTURE = Path(__file__).parent / "emulator_fixture"
TIMEOUT = 20.0
ARM = native.ARM_MAGIC.to_bytes(2, "little")
# The fixture's commands (see fixture.c).
REPORT, HANG, SET_CCR1, BAD_ACCESS = 0x80, 0x81, 0x82, 0x83


@pytest.fixture(scope="module")
def fixture_elf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test program, built with the real cross compiler."""
    gcc = shutil.which("arm-none-eabi-gcc")
    if gcc is None:
        pytest.fail("arm-none-eabi-gcc is missing (apt-get install gcc-arm-none-eabi)")
    out = tmp_path_factory.mktemp("fixture") / "fixture.elf"
    flags = ["-mcpu=cortex-m0plus", "-mthumb", "-Os", "-std=c11", "-Wall", "-Wextra", "-Werror"]
    flags += ["-ffreestanding", "-nostdlib", "-T", str(FIXTURE / "fixture.ld")]
    subprocess.run([gcc, *flags, str(FIXTURE / "fixture.c"), "-lgcc", "-o", str(out)], check=True)
    return out


def _symbol(elf: Path, name: str) -> int:
    nm = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    return next(int(line.split()[0], 16) for line in nm.splitlines() if line.split()[-1] == name)


def _report(chip: Stm32c011) -> tuple[int, int, int, int]:
    """(SysTick count, invariant failures, main-loop passes, RCC_CSR2) from the fixture."""
    chip.usart1.take_tx()
    chip.usart1.feed(bytes([REPORT]))
    chip.run(0.005)
    out = chip.usart1.take_tx()
    assert len(out) == 16, out
    a, b, c, d = struct.unpack("<4I", out)
    return a, b, c, d


# ---------------------------------------------------------------------------------- loading
def test_loader_places_the_image_and_reset_takes_sp_and_pc_from_the_vectors(fixture_elf: Path) -> None:
    segments = load_segments(fixture_elf)
    assert segments[0].address == 0x08000000
    chip = Stm32c011(segments)
    sp, pc = struct.unpack("<2I", bytes(chip.core.uc.mem_read(0x08000000, 8)))
    assert sp == SRAM_BASE + 6 * 1024  # _estack: the top of the 6 KB SRAM
    assert pc & ~1 == _symbol(fixture_elf, "reset_handler")
    assert chip.core._pc == pc & ~1
    chip.run(0.01)
    # .data was copied from its load address in flash by the program's own startup code.
    assert chip.core.read32(_symbol(fixture_elf, "initialised")) == 0x1234
    assert chip.core.faults == []


def test_loader_refuses_what_is_not_an_arm_image(tmp_path: Path, fixture_elf: Path) -> None:
    text = tmp_path / "x.elf"
    text.write_text("not an ELF")
    with pytest.raises(HardwareError, match="not an ELF"):
        load_segments(text)
    raw = bytearray(fixture_elf.read_bytes())
    elf64 = bytearray(raw)
    elf64[4] = 2  # ELFCLASS64
    (tmp_path / "64.elf").write_bytes(elf64)
    with pytest.raises(HardwareError, match="32-bit"):
        load_segments(tmp_path / "64.elf")
    machine = bytearray(raw)
    machine[18:20] = (62).to_bytes(2, "little")  # EM_X86_64
    (tmp_path / "m.elf").write_bytes(machine)
    with pytest.raises(HardwareError, match="not an ARM"):
        load_segments(tmp_path / "m.elf")
    # Move the first segment's load address past the end of the 32 KB flash.
    phoff = struct.unpack_from("<I", raw, 28)[0]
    struct.pack_into("<I", raw, phoff + 12, 0x08008000)
    (tmp_path / "far.elf").write_bytes(raw)
    with pytest.raises(HardwareError, match="outside the 32 KB flash"):
        Stm32c011(load_segments(tmp_path / "far.elf"))
    with pytest.raises(HardwareError, match="cannot read"):
        load_segments(tmp_path / "missing.elf")
    # Flash per variant: 16 KB on the F4, 32 KB on the F6.
    struct.pack_into("<I", raw, phoff + 12, 0x08004000)
    (tmp_path / "f6only.elf").write_bytes(raw)
    with pytest.raises(HardwareError, match="outside the 16 KB flash of the f4"):
        Stm32c011(load_segments(tmp_path / "f6only.elf"), variant="f4")
    assert Stm32c011(load_segments(tmp_path / "f6only.elf"), variant="f6").flash_size == 32 * 1024


# ---------------------------------------------------------------------------------- the core
def test_thousands_of_interrupts_leave_the_interrupted_state_intact(fixture_elf: Path) -> None:
    """SysTick preempting USART1 preempting the main loop: nothing the loop holds is disturbed."""
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    t0, (ticks0, *_) = chip.core.time_s, _report(chip)
    sent = bytes(i % 0x80 for i in range(3000))  # echoed back one by one
    chip.usart1.feed(sent)
    chip.run(2.0)
    assert chip.usart1.take_tx() == sent
    t1, (ticks, failures, passes, _) = chip.core.time_s, _report(chip)
    assert failures == 0 and passes > 10_000
    assert chip.core.exceptions_taken >= len(sent) + (ticks - ticks0)  # every byte, every tick
    assert chip.core.deepest == 2  # a tick landed inside the USART1 handler and preempted it
    assert chip.core.active == [] and chip.core.faults == [] and chip.usart1.overruns == 0
    assert abs((ticks - ticks0) - (t1 - t0) * 1000) <= 2  # one SysTick per emulated ms


def test_systick_counts_emulated_milliseconds_from_its_reload_value(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    t0, ticks0 = chip.core.time_s, _report(chip)[0]
    chip.run(0.5)
    t1, ticks1 = chip.core.time_s, _report(chip)[0]
    assert abs((ticks1 - ticks0) - (t1 - t0) * 1000) <= 1
    assert chip.hclk_hz() == 48e6  # the program switched HSIDIV to 1
    assert chip.core._systick_period_s() == pytest.approx(1e-3)


def test_the_priority_order_decides_who_preempts(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    core = chip.core
    assert core._priority(EXC_SYSTICK) == 0 and core._priority(IRQ0 + USART1_IRQ) == 0xC0
    assert core.nvic_enabled == 1 << USART1_IRQ


def test_uart_runs_at_the_baud_rate_brr_gives(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    assert chip.usart1.baud() == pytest.approx(115200, rel=0.01)
    chip.usart1.take_tx()
    chip.usart1.feed(b"x" * 100)
    start = chip.core.time_s
    chip.run(0.02)
    # 100 bytes in take 100 byte times (8.7 ms); their echoes leave at the same pace.
    assert chip.usart1.take_tx(start + 50 * chip.usart1.byte_s()) == b"x" * 48
    chip.run(0.01)
    assert chip.usart1.take_tx() == b"x" * 52


def test_pwm_compare_register_is_the_pulse_width(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    assert chip.tim3.tick_s() == pytest.approx(1e-6) and chip.tim3.period_s() == pytest.approx(0.02)
    chip.usart1.feed(bytes([SET_CCR1]) + (1234).to_bytes(2, "little"))
    chip.run(0.025)  # CCR1 is not preloaded here: the output follows it at once
    assert chip.tim3.outputs_us() == (1234.0, None, None, None)


def test_iwdg_resets_a_hung_loop_after_its_timeout(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    assert chip.iwdg.timeout_s() == pytest.approx(0.1)
    chip.usart1.feed(bytes([SET_CCR1, 0xE8, 0x03]))
    chip.run(0.01)
    assert chip.tim3.outputs_us()[0] == 1000.0
    chip.usart1.feed(bytes([HANG]))
    chip.run(0.001)
    hung = chip.core.time_s
    chip.run(0.09)
    assert not chip.resets
    chip.run(0.02)
    assert chip.resets == {"watchdog": 1}
    # The output went with the reset (TIM3 back to its reset values), and the program booted again.
    assert not chip.tim3.outputs_us()[0]  # no pulse: CCR1 back at 0
    assert 0.099 <= chip.reset_log[-1][0] - hung <= 0.102
    chip.run(0.01)
    ticks, failures, _, csr2 = _report(chip)
    assert csr2 & RESET_FLAGS["watchdog"] and failures == 0 and 0 < ticks < 30


def test_a_bad_access_is_a_hardfault_and_the_watchdog_recovers(fixture_elf: Path) -> None:
    chip = Stm32c011(load_segments(fixture_elf))
    chip.run(0.01)
    chip.usart1.feed(bytes([BAD_ACCESS]))
    chip.run(0.01)
    assert any("0x40005400" in f or "UNMAPPED" in f.upper() for f in chip.core.faults), chip.core.faults
    assert chip.core.active == [3]  # in the HardFault handler, which spins
    chip.run(0.15)
    assert chip.resets["watchdog"] == 1 and chip.core.active == []


# ---------------------------------------------------------------------------------- the firmware's pins
class Host:
    """A bare native-protocol host on the emulated board's pty."""

    def __init__(self, path: str) -> None:
        self.port = serial.Serial(path, timeout=0.02)
        self.decoder = native.FrameDecoder()
        self.seq = 100
        self.frames: list[native.Frame] = []

    def send(self, type_: int, body: bytes = b"") -> int:
        seq, self.seq = self.seq, self.seq + 1
        self.port.write(native.encode_frame(type_, seq, body))
        return seq

    def ack(self, seq: int) -> int:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            self.frames += self.decoder.feed(self.port.read(256))
            for f in self.frames:
                if f.type == MsgType.ACK and Ack.decode(f.body).acked_seq == seq:
                    return Ack.decode(f.body).status
        raise TimeoutError(f"no ACK for {seq}")

    def telem(self, seq: int) -> Telemetry:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            self.frames += self.decoder.feed(self.port.read(256))
            for f in self.frames:
                if f.type == MsgType.TELEM and Telemetry.decode(f.body).acked_seq == seq:
                    return Telemetry.decode(f.body)
        raise TimeoutError(f"no TELEM for {seq}")


@pytest.fixture
def board() -> Iterator[EmulatedBoard]:
    with EmulatedBoard(build_elf()) as b:
        yield b


@pytest.fixture
def host(board: EmulatedBoard) -> Iterator[Host]:
    h = Host(board.path)
    yield h
    h.port.close()


def _us(q: int) -> float:
    """Quarter-µs as the firmware's TIM1 shows it: 0.3125 µs ticks (q * 4 / 5, rounded)."""
    return ((q * 4 + 2) // 5) * 0.3125


def test_the_firmware_sets_up_the_chip_as_its_readme_says(board: EmulatedBoard) -> None:
    chip = board.chip
    with board.lock:
        assert chip.hclk_hz() == 48e6 and chip.flash_latency() == 1  # HSI48 undivided, one wait state
        assert chip.core._systick_period_s() == pytest.approx(1e-3)  # the 1 kHz tick
        assert chip.usart1.baud() == pytest.approx(115200, rel=0.001)  # BRR 417: -0.08 %
        assert chip.core.nvic_enabled == 1 << USART1_IRQ
        assert chip.tim1.period_s() == pytest.approx(0.02) and chip.tim1.tick_s() == pytest.approx(0.3125e-6)
        assert chip.iwdg.deadline_s is not None and chip.iwdg.timeout_s() == pytest.approx(0.1)
        assert [chip.pin_function("B", pin) for pin in (6, 7)] == [0, 0]  # USART1 TX, RX
        assert chip.core.faults == [] and not chip.resets


def test_a_host_at_another_rate_reads_garbage() -> None:
    """The wire's two ends must agree: at 57600 baud on the host's side nothing decodes."""
    chip = Stm32c011(load_segments(build_elf()), variant="f4", line_baud=57600)
    chip.run(0.2)
    decoder = native.FrameDecoder()
    assert decoder.feed(chip.usart1.take_tx()) == [] and decoder.errors > 0
    same = Stm32c011(load_segments(build_elf()), variant="f4")
    same.run(0.2)
    assert len(native.FrameDecoder().feed(same.usart1.take_tx())) >= 9  # 50 Hz of TELEM


def test_pins_are_off_until_arm_then_at_home(board: EmulatedBoard, host: Host) -> None:
    assert board.pins().pulses_us == (0.0,) * 4 and board.pins().driven == (True,) * 4  # held low
    assert [board.chip.pin_function("A", pin) for pin in range(4)] == [5, 5, 5, 5]  # TIM1_CH1..4
    assert host.ack(host.send(MsgType.SET_TARGETS, native.targets_body((7000,) * 4))) == AckStatus.NOT_ARMED
    board.wait_pins(lambda s: s.t_s > board.pin_log()[-1].t_s + 0.05)  # a few periods later
    assert all(s.pulses_us == (0.0,) * 4 for s in board.pin_log())
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    board.wait_pins(lambda s: s.pulses_us == (1500.0,) * 4, TIMEOUT)


def test_clamp_reaches_the_pins(board: EmulatedBoard, host: Host) -> None:
    limits = BoardConfig((4400,) * 4, (7600,) * 4, (6000,) * 4)
    assert host.ack(host.send(MsgType.CONFIG, limits.encode())) == AckStatus.OK
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    for targets in [(9000, 1000, 6000, 0), (65535, 1, 7600, 4400)]:
        host.telem(host.send(MsgType.SET_TARGETS, native.targets_body(targets)))
    board.wait_pins(lambda s: s.pulses_us == (1900.0, 1100.0, 1900.0, 1100.0), TIMEOUT)
    on = [p for s in board.pin_log() for p in s.pulses_us if p]
    assert on and min(on) >= 1100.0 and max(on) <= 1900.0  # never outside the CONFIG limits


def test_slew_reaches_the_pins_one_step_per_period(board: EmulatedBoard, host: Host) -> None:
    config = BoardConfig((4000,) * 4, (8000,) * 4, (6000,) * 4, slew_q=100)
    assert host.ack(host.send(MsgType.CONFIG, config.encode())) == AckStatus.OK
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    board.wait_pins(lambda s: s.pulses_us == (1500.0,) * 4, TIMEOUT)
    start = len(board.pin_log())
    host.telem(host.send(MsgType.SET_TARGETS, native.targets_body((7000, 5000, 6000, 6000))))
    board.wait_pins(lambda s: s.pulses_us[:2] == (_us(7000), _us(5000)), TIMEOUT)
    log = board.pin_log()[start - 1 :]
    # 25 µs per 20 ms period at most: 250 µs takes ten periods, so at least 180 ms of pins.
    for a, b in itertools.pairwise(log):
        assert abs(b.pulses_us[0] - a.pulses_us[0]) <= 25.0 + 0.3125
        assert b.pulses_us[0] >= a.pulses_us[0] and b.pulses_us[1] <= a.pulses_us[1]
        assert b.t_s - a.t_s >= 0.019  # the pins change at update events only, once a period
    assert log[-1].t_s - log[0].t_s >= 0.18


def test_estop_turns_the_pins_off_and_latches(board: EmulatedBoard, host: Host) -> None:
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    host.telem(host.send(MsgType.SET_TARGETS, native.targets_body((6400,) * 4)))
    board.wait_pins(lambda s: s.pulses_us == (1600.0,) * 4, TIMEOUT)
    assert host.ack(host.send(MsgType.ESTOP)) == AckStatus.OK
    stopped = board.wait_pins(lambda s: s.pulses_us == (0.0,) * 4, TIMEOUT)
    assert host.ack(host.send(MsgType.SET_TARGETS, native.targets_body((7000,) * 4))) == AckStatus.NOT_ARMED
    board.wait_pins(lambda s: s.t_s > stopped.t_s + 0.1, TIMEOUT)
    assert all(s.pulses_us == (0.0,) * 4 for s in board.pin_log() if s.t_s >= stopped.t_s)
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    board.wait_pins(lambda s: s.pulses_us == (1600.0,) * 4, TIMEOUT)


@pytest.mark.parametrize("failsafe", [Failsafe.OFF, Failsafe.HOME], ids=lambda f: f.name)
def test_link_watchdog_reaches_the_pins(board: EmulatedBoard, host: Host, failsafe: Failsafe) -> None:
    homes = (5000, 5200, 5400, 5600)
    config = BoardConfig((4400,) * 4, (7600,) * 4, homes, 0, 100, 200, failsafe)
    assert host.ack(host.send(MsgType.CONFIG, config.encode())) == AckStatus.OK
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    host.telem(host.send(MsgType.SET_TARGETS, native.targets_body((7000,) * 4)))
    with board.lock:
        quiet_from = board.chip.usart1.last_rx_s  # the last byte the board heard
    held = (_us(7000),) * 4
    board.wait_pins(lambda s: s.pulses_us == held, TIMEOUT)
    expected = (0.0,) * 4 if failsafe == Failsafe.OFF else tuple(_us(q) for q in homes)
    board.wait_pins(lambda s: s.pulses_us == expected, TIMEOUT)
    log = board.pin_log()
    i = next(i for i, s in enumerate(log) if s.pulses_us == held)
    reached, acted = log[i], log[i + 1]  # the pins went straight from the held pulses to the failsafe
    assert quiet_from is not None and acted.pulses_us == expected
    # Applied at the next 20 ms frame, on the pins at the next timer period after that.
    assert reached.t_s - quiet_from <= 0.045
    # HOLD keeps the pulses for hold_ms; the failsafe acts relax_ms later.
    assert 0.3 <= acted.t_s - quiet_from <= 0.3 + 0.045
    assert board.stats().resets == {}  # the link watchdog acted, the IWDG never had to


def test_emulated_board_reports_its_speed(board: EmulatedBoard) -> None:
    board.wait_pins(lambda s: s.t_s > 0.2, TIMEOUT)
    stats = board.stats()
    assert stats.emulated_s > 0.2 and stats.real_s > 0 and stats.speed > 0
    # The firmware sleeps (WFI) between interrupts: far fewer instructions than a busy core's.
    busy = stats.emulated_s * 48e6 / 1.5
    assert 0 < stats.instructions < 0.5 * busy and stats.faults == ()


def test_power_cycle_through_unplug_and_replug(board: EmulatedBoard) -> None:
    old = board.chip
    board.unplug()
    assert board.pty_path is None
    path = board.replug()
    assert board.chip is not old and os.path.exists(path)
    with serial.Serial(path, timeout=0.05) as port:
        decoder = native.FrameDecoder()
        deadline = time.monotonic() + TIMEOUT
        frames: list[native.Frame] = []
        while not frames and time.monotonic() < deadline:
            frames = [f for f in decoder.feed(port.read(256)) if f.type == MsgType.TELEM]
        assert Telemetry.decode(frames[0].body).state == native.BoardState.DISARMED


# ---------------------------------------------------------------------------------- the command
def test_simboard_firmware_emulate_serves_the_bridge() -> None:
    """`antleg simboard --firmware --emulate`: a pty path first, then the pins as they change."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "simboard", "--firmware", "--emulate"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        assert f"emulated STM32C011F4 running {ELF}" in proc.stdout.readline()
        leg = Leg()
        expected = float(leg.pulses_us(np.radians([10.0, 0.0, 0.0, 0.0]))[0])
        with Bridge(leg) as bridge:
            bridge.connect(path, protocol="native")
            deadline = time.monotonic() + TIMEOUT
            while bridge.status().rtt_ms is None:
                assert time.monotonic() < deadline, bridge.status()
                time.sleep(0.01)
            bridge.arm()
            bridge.command(np.radians([10.0, 0.0, 0.0, 0.0]))
            deadline = time.monotonic() + 3 * TIMEOUT
            while True:
                line = proc.stdout.readline()
                assert line and time.monotonic() < deadline, line
                pins = re.match(r"pins µs \[(\S+)", line)
                if pins and pins.group(1) != "off" and abs(float(pins.group(1)) - expected) <= 0.5:
                    break  # the commanded pulse, to the timer's 0.3125 µs
    finally:
        proc.terminate()
        assert proc.wait(timeout=15) == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--emulate"], "go with --firmware"),
        (["--firmware", "--elf", "x.elf"], "go with --emulate"),
        (["--firmware", "--chip", "f6"], "go with --emulate"),
        (["--firmware", "--emulate", "--elf", "/etc/hostname"], "not an ELF file"),
        (["--firmware", "--emulate", "--elf", "/nonexistent.elf"], "cannot read firmware"),
        (["--firmware", "--emulate", "--baud", "9600"], "--baud"),
    ],
)
def test_simboard_emulate_bad_input_is_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simboard", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_stalled_board_answers_only_after_resume(board: EmulatedBoard, host: Host) -> None:
    host.telem(host.send(MsgType.PING))
    board.stall()
    quiet = host.send(MsgType.PING)  # waits in the OS buffer
    time.sleep(0.3)
    host.frames += host.decoder.feed(host.port.read(4096))
    acked = [Telemetry.decode(f.body).acked_seq for f in host.frames if f.type == MsgType.TELEM]
    assert quiet not in acked  # the board keeps sending TELEM but has not read the ping
    board.resume()
    assert host.telem(quiet).acked_seq == quiet  # read at last
    assert host.telem(host.send(MsgType.PING)).acked_seq == quiet + 1


# ---------------------------------------------------------------------------------- what silicon enforces
def _probe(code: bytes, data: bytes = b"") -> Stm32c011:
    """A chip whose flash holds a vector table, `code` (Thumb, from 0x08000100) and, 16 bytes
    after it, `data`: a probe program a few instructions long."""
    vectors = struct.pack("<2I", SRAM_BASE + 0x1800, 0x08000101).ljust(0x100, b"\0")
    return Stm32c011([Segment(0x08000000, vectors + code.ljust(16, b"\0") + data)], variant="f4")


_LDR_R0_DATA = bytes([0x03, 0x48])  # ldr r0, [pc, #12]: the word 16 bytes after the code's start
_SPIN = bytes([0xFE, 0xE7])  # b .


@pytest.mark.parametrize(
    ("what", "op", "pointer", "address"),
    [
        ("4-byte load", bytes([0x01, 0x68]), 0x20000001, 0x20000001),  # ldr r1, [r0]
        ("2-byte store", bytes([0x01, 0x80]), 0x20000103, 0x20000103),  # strh r1, [r0]
        ("2-byte load", bytes([0x41, 0x88]), 0x20000001, 0x20000003),  # ldrh r1, [r0, #2]
        ("4-byte store", bytes([0x41, 0x60]), 0x20000002, 0x20000006),  # str r1, [r0, #4]
        ("4-byte store", bytes([0x01, 0x50]), 0x10000001, 0x20000002),  # str r1, [r0, r0]
        ("4-byte load", bytes([0x01, 0x58]), 0x10000801, 0x20001002),  # ldr r1, [r0, r0]
        ("4-byte load", bytes([0x02, 0xC8]), 0x20000402, 0x20000402),  # ldm r0!, {r1}
        ("4-byte store", bytes([0x06, 0xC0]), 0x20000001, 0x20000001),  # stm r0!, {r1, r2}
    ],
)
def test_an_unaligned_access_is_a_hardfault_naming_the_address(
    what: str, op: bytes, pointer: int, address: int
) -> None:
    """ARMv6-M has no unaligned access: a halfword or word load or store (any addressing form)
    at an address that is not a multiple of its size faults, naming that address and the
    instruction's (the fault is taken before it runs)."""
    chip = _probe(_LDR_R0_DATA + op + _SPIN, struct.pack("<I", pointer))
    chip.run(0.001)
    assert chip.core.faults, f"the unaligned {what} went through"
    assert chip.core.faults[0] == f"unaligned {what} at {address:#010x} at pc 0x08000102"
    aligned = _probe(_LDR_R0_DATA + op + _SPIN, struct.pack("<I", pointer & ~3))
    aligned.run(0.001)
    assert aligned.core.faults == []


def test_an_unaligned_store_does_not_reach_memory() -> None:
    """The faulting store is not performed (the fault is taken before it, as on the chip)."""
    chip = _probe(_LDR_R0_DATA + bytes([0x01, 0x60]) + _SPIN, struct.pack("<I", 0x20000101))  # str r1, [r0]
    before = bytes(chip.core.uc.mem_read(0x20000100, 8))
    chip.run(0.001)
    assert chip.core.faults and bytes(chip.core.uc.mem_read(0x20000100, 8)) == before


def test_flash_ignores_plain_stores_and_reads_erased_past_the_image() -> None:
    """`str r1, [r0]` into flash: the word keeps its 0xFF (erased), the store is counted."""
    target = 0x08000200  # past the probe's image
    chip = _probe(_LDR_R0_DATA + bytes([0x01, 0x60]) + _SPIN, struct.pack("<I", target))
    chip.run(0.001)
    assert chip.core.faults == [] and chip.core.ignored_store_count >= 1
    assert bytes(chip.core.uc.mem_read(target, 4)) == b"\xff" * 4
    assert bytes(chip.core.uc.mem_read(0x08000000 + 16 * 1024 - 4, 4)) == b"\xff" * 4  # the end of flash


def test_power_on_sram_is_random_and_reproducible() -> None:
    """SRAM powers up holding whatever it holds: the seed says what, and a seed gives the same bytes."""
    segments = load_segments(build_elf())

    def sram(seed: int) -> bytes:
        return bytes(Stm32c011(segments, variant="f4", seed=seed).core.uc.mem_read(SRAM_BASE, 6 * 1024))

    first = sram(1)
    assert first == sram(1) and first != sram(2)
    assert first.count(0) < len(first) // 64  # not zeros: about 1 byte in 256 is
    chip = Stm32c011(segments, variant="f4", seed=1)
    chip.run(0.05)  # the firmware's startup zeroes .bss: it boots and speaks
    assert chip.core.faults == [] and native.FrameDecoder().feed(chip.usart1.take_tx())


def _unplugged(*, pull: str, seed: int = 0) -> tuple[Telemetry, int]:
    """The product firmware with the cable out for 200 ms, PB7's pull as given: the next TELEM
    (its crc_errors) and the bytes the line made up."""
    chip = Stm32c011(load_segments(build_elf()), variant="f4", seed=seed)
    chip.run(0.05)
    if pull != "up":
        gpiob = chip.gpio[GPIOB_BASE]
        pupdr = gpiob.word(GPIOB_BASE + 0x0C) & ~(3 << 14)
        gpiob.set_word(GPIOB_BASE + 0x0C, pupdr | {"none": 0, "down": 2}[pull] << 14)
    assert chip.pull("B", 7) == pull
    chip.usart1.set_connected(False)
    chip.run(0.2)
    chip.usart1.set_connected(True)
    chip.usart1.take_tx()  # sent to nobody
    chip.run(0.05)
    telems = [Telemetry.decode(f.body) for f in native.FrameDecoder().feed(chip.usart1.take_tx())]
    return telems[-1], chip.usart1.rx_made_up


def test_an_unplugged_cable_floats_rx_into_noise_unless_it_is_pulled_up() -> None:
    """The firmware pulls PB7 up: with the cable out the line idles. Without the pull it floats
    and picks up noise (seeded: the same seed, the same noise); pulled down it is a break."""
    quiet, made_up = _unplugged(pull="up")
    assert quiet.crc_errors == 0 and made_up == 0
    noisy, made_up = _unplugged(pull="none")
    assert noisy.crc_errors > 0 and made_up > 50  # about one spurious byte a millisecond
    assert _unplugged(pull="none") == (noisy, made_up)
    assert _unplugged(pull="none", seed=5) != (noisy, made_up)
    low, made_up = _unplugged(pull="down")
    assert low.crc_errors > 0 and made_up > 1000  # a break: 0x00 and a framing error, every byte time


def test_an_overrun_while_armed_is_cleared_counted_and_survived(board: EmulatedBoard, host: Host) -> None:
    """The link holds the host's frames back and lets them go at once: USART1 overruns. The
    firmware clears ORE (else its interrupt never stops), counts the loss in TELEM's crc_errors,
    keeps its pins where they were and answers the next SET_TARGETS."""
    assert host.ack(host.send(MsgType.ARM, ARM)) == AckStatus.OK
    first = host.send(MsgType.SET_TARGETS, native.targets_body((6000, 5000, 7000, 8000)))
    assert host.telem(first).crc_errors == 0
    board.wait_pins(lambda s: s.pulses_us == (1500.0, 1250.0, 1750.0, 2000.0), TIMEOUT)
    board.hold()
    burst = 4 * len(native.encode_frame(MsgType.SET_TARGETS, 0, native.targets_body((7200,) * 4)))
    for _ in range(4):
        host.send(MsgType.SET_TARGETS, native.targets_body((7200,) * 4))
    deadline = time.monotonic() + TIMEOUT
    while board.held() < burst and time.monotonic() < deadline:
        time.sleep(0.01)
    t0 = board.time_s()
    assert board.release() == burst
    while board.time_s() < t0 + 0.03:  # emulated: the burst is in, the interrupt has run
        time.sleep(0.005)
    assert board.stats().rx_overruns > 0
    assert board.pins().pulses_us == (1500.0, 1250.0, 1750.0, 2000.0)  # the burst applied nothing
    after = host.telem(host.send(MsgType.SET_TARGETS, native.targets_body((6400, 5200, 6800, 7600))))
    assert after.crc_errors > 0  # the bytes lost count (the TELEM of receipt: applied next frame)
    board.wait_pins(lambda s: s.pulses_us == (1600.0, 1300.0, 1700.0, 1900.0), TIMEOUT)
    stats = board.stats()
    assert stats.faults == () and stats.resets == {}
