"""Register mistakes in the firmware, each built and run on the emulated chip: each must be caught.

Each mutant is one small edit of a copy of firmware/ (a clock enable left out, a wrong alternate
function, an inverted polarity, ...). All of them are cross-built in parallel (and kept under
firmware/build/mutants/ by the hash of their sources, so a second run builds nothing), then each
runs one short conversation with the emulated STM32C011 (`_conversation`): boot, the TELEM
stream, GET_INFO, ARM and SET_TARGETS read back on the pins, and the IWDG reset of a stuck main
loop. The unmutated firmware must pass the same conversation, so the test can fail both ways.
The list and the way each is caught are in firmware/README.md ("Mutation test").
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from app.boards.emulator.board import build_elf
from app.boards.emulator.elf import load_segments
from app.boards.emulator.stm32c011 import Stm32c011
from app.boards.firmware import FIRMWARE_DIR
from app.hardware import native
from app.hardware.native import AckStatus, MsgType, Telemetry

CACHE = FIRMWARE_DIR / "build" / "mutants"
SOURCES = ("core", "stm32c011", "Makefile")
TARGETS_Q = (6000, 5000, 7000, 8000)
"""Quarter-µs: 1500, 1250, 1750 and 2000 µs, all whole timer ticks."""


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One edit: in `path` (under firmware/), `old` becomes `new` (exactly once)."""

    name: str
    path: str
    old: str
    new: str


MUTANTS = (
    Mutant("no TIM1 clock", "stm32c011/tim1_pwm.c", "    RCC_APBENR2 |= RCC_APBENR2_TIM1EN;\n", ""),
    Mutant("no USART1 clock", "stm32c011/usart1.c", "    RCC_APBENR2 |= RCC_APBENR2_USART1EN;\n", ""),
    Mutant("no GPIOA clock", "stm32c011/tim1_pwm.c", "    RCC_IOPENR |= RCC_IOPENR_GPIOAEN;\n", ""),
    Mutant("no GPIOB clock", "stm32c011/usart1.c", "    RCC_IOPENR |= RCC_IOPENR_GPIOBEN;\n", ""),
    Mutant(
        "polarity inverted (CCxP)",
        "stm32c011/tim1_pwm.c",
        "TIM_CCER_CC4E;",
        "TIM_CCER_CC4E | (1u << 1) | (1u << 5) | (1u << 9) | (1u << 13);",
    ),
    Mutant("IWDG without the 0x5555 unlock", "stm32c011/iwdg.c", "    IWDG_KR = IWDG_KEY_UNLOCK;\n", ""),
    Mutant(
        "TDR written without waiting for TXE",
        "stm32c011/usart1.c",
        "        if (tx_tail != tx_head) {\n            USART1_TDR",
        "        if (tx_tail != tx_head) {\n"
        "            while (tx_tail != tx_head) USART1_TDR = tx_ring[tx_tail++];\n"
        "            USART1_TDR",
    ),
    Mutant("OVER8 set", "stm32c011/usart1.c", "USART_CR1_UE;", "USART_CR1_UE | (1u << 15);"),
    Mutant("AF2 for AF5", "stm32c011/tim1_pwm.c", "#define PWM_PINS_AF 5u", "#define PWM_PINS_AF 2u"),
    Mutant(
        "zero flash wait states",
        "stm32c011/regs.h",
        "#define FLASH_ACR_LATENCY_1WS 1u",
        "#define FLASH_ACR_LATENCY_1WS 0u",
    ),
    Mutant(
        "BRR for a 12 MHz clock",
        "stm32c011/usart1.c",
        "USART1_BRR = (CLOCK_HZ + BAUD / 2u) / BAUD;",
        "USART1_BRR = (12000000u + BAUD / 2u) / BAUD;",
    ),
    Mutant(
        "AFRH for AFRL",
        "stm32c011/tim1_pwm.c",
        "    GPIO_AFRL(GPIOA_BASE) = afrl;",
        "    REG32(GPIOA_BASE + 0x24u) = afrl;",
    ),
    Mutant(
        "CCR2 at CCR3's offset",
        "stm32c011/regs.h",
        "#define TIM1_CCR2 REG32(TIM1_BASE + 0x38u)",
        "#define TIM1_CCR2 REG32(TIM1_BASE + 0x3Cu)",
    ),
    Mutant(
        "CCR4 at an offset TIM1 lacks",
        "stm32c011/regs.h",
        "#define TIM1_CCR4 REG32(TIM1_BASE + 0x40u)",
        "#define TIM1_CCR4 REG32(TIM1_BASE + 0x4Cu)",
    ),
    Mutant("PWM mode 2 for mode 1", "stm32c011/regs.h", "#define TIM_OCM_PWM1 6u", "#define TIM_OCM_PWM1 7u"),
    Mutant("MOE not set", "stm32c011/tim1_pwm.c", "    TIM1_BDTR = TIM_BDTR_MOE;\n", ""),
    Mutant("CH4 output not enabled", "stm32c011/tim1_pwm.c", " | TIM_CCER_CC4E;", ";"),
    Mutant(
        "prescaler register holds 15",
        "stm32c011/tim1_pwm.c",
        "TIM1_PSC = PWM_PRESCALER - 1u;",
        "TIM1_PSC = PWM_PRESCALER;",
    ),
    Mutant("counter not enabled", "stm32c011/tim1_pwm.c", "TIM_CR1_ARPE | TIM_CR1_CEN;", "TIM_CR1_ARPE;"),
    Mutant("SysTick for 12 MHz", "stm32c011/systick.c", "CLOCK_HZ / 1000u - 1u;", "12000000u / 1000u - 1u;"),
    Mutant(
        "HSI48 left divided by 4",
        "stm32c011/clock.c",
        "    RCC_CR = (RCC_CR & ~RCC_CR_HSIDIV_MASK) | (HSIDIV << 11);\n",
        "",
    ),
    Mutant("USART1 interrupt not enabled", "stm32c011/usart1.c", "    NVIC_ISER = 1u << USART1_IRQN;\n", ""),
    Mutant(
        "PB6 on AF1",
        "stm32c011/usart1.c",
        "(0xFu << 24) | (0xFu << 28));",
        "(0xFu << 24) | (0xFu << 28));\n    GPIO_AFRL(GPIOB_BASE) |= 1u << 24;",
    ),
    Mutant("IWDG reload for 1 s", "stm32c011/iwdg.c", "IWDG_RLR = 99u;", "IWDG_RLR = 999u;"),
    Mutant("TXEIE never cleared", "stm32c011/usart1.c", "            USART1_CR1 &= ~USART_CR1_TXEIE;\n", ""),
    Mutant(
        "PA0..PA3 as GPIO outputs",
        "stm32c011/tim1_pwm.c",
        "moder |= GPIO_MODE_AF << (2u * pin);",
        "moder |= 1u << (2u * pin);",
    ),
    Mutant(
        "CC1NE for CC1E",
        "stm32c011/regs.h",
        "#define TIM_CCER_CC1E (1u << 0)",
        "#define TIM_CCER_CC1E (1u << 2)",
    ),
)
"""The mistakes the emulator has caught since it modelled the chip's outputs and keys."""

STRICT_MUTANTS = (
    # TIM1: the channel's direction, update events, the counting mode.
    Mutant(
        "CH1 configured as an input (CC1S = 01)",
        "stm32c011/tim1_pwm.c",
        "TIM1_CCMR1 = TIM_CCMR_PWM1_PRELOAD(0u) | TIM_CCMR_PWM1_PRELOAD(8u);",
        "TIM1_CCMR1 = TIM_CCMR_PWM1_PRELOAD(0u) | TIM_CCMR_PWM1_PRELOAD(8u) | 1u;",
    ),
    Mutant(
        "update events disabled (UDIS)",
        "stm32c011/tim1_pwm.c",
        "TIM_CR1_ARPE | TIM_CR1_CEN;",
        "TIM_CR1_ARPE | TIM_CR1_CEN | (1u << 1);",
    ),
    Mutant(
        "centre-aligned counting (CMS = 01)",
        "stm32c011/tim1_pwm.c",
        "TIM_CR1_ARPE | TIM_CR1_CEN;",
        "TIM_CR1_ARPE | TIM_CR1_CEN | (1u << 5);",
    ),
    Mutant(
        "down-counting (DIR)",
        "stm32c011/tim1_pwm.c",
        "TIM_CR1_ARPE | TIM_CR1_CEN;",
        "TIM_CR1_ARPE | TIM_CR1_CEN | (1u << 4);",
    ),
    # USART: the configuration order.
    Mutant(
        "BRR written after UE",
        "stm32c011/usart1.c",
        "    USART1_BRR = (CLOCK_HZ + BAUD / 2u) / BAUD;",
        "    USART1_CR1 = USART_CR1_UE;\n    USART1_BRR = (CLOCK_HZ + BAUD / 2u) / BAUD;",
    ),
    # Flash: the wait state set a few instructions after the clock went up.
    Mutant(
        "HCLK raised before the flash wait state",
        "stm32c011/clock.c",
        "    FLASH_ACR = (FLASH_ACR & ~FLASH_ACR_LATENCY_MASK) | LATENCY;\n",
        "    RCC_CR = (RCC_CR & ~RCC_CR_HSIDIV_MASK) | (HSIDIV << 11);\n"
        "    FLASH_ACR = (FLASH_ACR & ~FLASH_ACR_LATENCY_MASK) | LATENCY;\n",
    ),
    # GPIO line levels: an open-drain output, an RX line left floating.
    Mutant(
        "PA0..PA3 open drain (OTYPER)",
        "stm32c011/tim1_pwm.c",
        "    GPIO_AFRL(GPIOA_BASE) = afrl;\n",
        "    GPIO_AFRL(GPIOA_BASE) = afrl;\n    REG32(GPIOA_BASE + 0x04u) |= 0xFu;\n",
    ),
    Mutant(
        "RX without its pull-up",
        "stm32c011/usart1.c",
        "    GPIO_PUPDR(GPIOB_BASE) = (GPIO_PUPDR(GPIOB_BASE) & ~(3u << 14)) | (GPIO_PULL_UP << 14);\n",
        "",
    ),
    # Power-on memory: SRAM holds garbage, flash takes no plain store.
    Mutant(
        ".bss not zeroed",
        "stm32c011/startup.c",
        "    for (uint32_t *dst = &_sbss; dst < &_ebss;) {\n        *dst++ = 0;\n    }\n",
        "",
    ),
    Mutant(
        ".bss placed in flash",
        "stm32c011/sections.ld",
        "        _ebss = .;\n    } > RAM",
        "        _ebss = .;\n    } > FLASH",
    ),
    # USART overrun: the flag must be cleared and the loss counted.
    Mutant(
        "overrun flag not cleared (ORECF)",
        "stm32c011/usart1.c",
        "        USART1_ICR = USART_ICR_ERRORS;\n",
        "        USART1_ICR = USART_ICR_ERRORS & ~USART_ISR_ORE;\n",
    ),
    Mutant("overrun not counted", "stm32c011/usart1.c", "        line_errors++;\n", ""),
    # ARMv6-M: no unaligned access.
    Mutant(
        "a field read by an unaligned halfword load",
        "core/le.h",
        "    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));",
        "    return *(const uint16_t *)(const void *)p;",
    ),
    # IWDG: the window, the update busy flags.
    Mutant(
        "IWDG window below the refresh point",
        "stm32c011/iwdg.c",
        "    IWDG_RLR = 99u; /* 100 counts: a main loop stuck for ~100 ms resets the board */\n",
        "    IWDG_RLR = 99u;\n    REG32(IWDG_BASE + 0x10u) = 50u;\n",
    ),
    Mutant(
        "IWDG prescaler rewritten while PVU is set",
        "stm32c011/iwdg.c",
        "    IWDG_PR = 3u;   /* LSI / 32: 1 kHz */\n",
        "    IWDG_PR = 0u;\n    IWDG_PR = 3u;\n",
    ),
)
"""Mistakes only the register, line and memory rules of RM0490 and ARMv6-M catch (each passed the
conversation on the emulator before it modelled them)."""
ALL_MUTANTS = MUTANTS + STRICT_MUTANTS


# ---------------------------------------------------------------------------------- building
def _tree(mutant: Mutant | None) -> dict[str, bytes]:
    """The firmware sources (relative path → bytes), with the mutant's edit applied."""
    files: dict[str, bytes] = {}
    for top in SOURCES:
        root = FIRMWARE_DIR / top
        paths = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for path in paths:
            files[str(path.relative_to(FIRMWARE_DIR))] = path.read_bytes()
    if mutant is not None:
        text = files[mutant.path].decode()
        assert text.count(mutant.old) == 1, f"{mutant.name}: the edit no longer matches {mutant.path}"
        files[mutant.path] = text.replace(mutant.old, mutant.new).encode()
    return files


def _build(mutant: Mutant) -> Path:
    """The mutant's ELF, cross-built in its own copy unless a build of the same sources is kept."""
    files = _tree(mutant)
    digest = hashlib.sha256(b"".join(k.encode() + b"\0" + v for k, v in sorted(files.items()))).hexdigest()[
        :16
    ]
    work = CACHE / digest
    elf = work / "build" / "f4" / "antleg-stm32c011.elf"
    if elf.is_file():
        return elf
    shutil.rmtree(work, ignore_errors=True)
    for rel, data in files.items():
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        (work / rel).write_bytes(data)
    result = subprocess.run(
        ["make", "-s", "-C", str(work), "CHIP=f4", "build/f4/antleg-stm32c011.elf"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, f"{mutant.name}: the mutant does not build:\n{result.stderr[-2000:]}"
    return elf


@pytest.fixture(scope="module")
def mutant_elves() -> dict[str, Path]:
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.fail("arm-none-eabi-gcc missing: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi")
    CACHE.mkdir(parents=True, exist_ok=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        return dict(zip((m.name for m in ALL_MUTANTS), pool.map(_build, ALL_MUTANTS), strict=True))


# ---------------------------------------------------------------------------------- the conversation
class _Host:
    """A host on the chip's USART1, in emulated time (no pty: the test runs as fast as it can)."""

    def __init__(self, chip: Stm32c011) -> None:
        self.chip, self.seq = chip, 1
        self.decoder = native.FrameDecoder()

    def run(self, seconds: float, *frames: bytes) -> list[native.Frame]:
        self.chip.usart1.feed(b"".join(frames))
        self.chip.run(seconds)
        return self.decoder.feed(self.chip.usart1.take_tx())

    def frame(self, type_: int, body: bytes = b"") -> bytes:
        self.seq += 1
        return native.encode_frame(type_, self.seq, body)


def _conversation(elf: Path) -> str | None:
    """What went wrong, in a few words, or None for a board that does what README says."""
    chip = Stm32c011(load_segments(elf), variant="f4")
    host = _Host(chip)
    chip.run(0.03)
    if chip.core.faults:
        return f"fault at boot: {chip.core.faults[0]}"
    # Before ARM: the pins are driven low (no pulse, not floating), the TELEM stream is 50 Hz.
    first = [f for f in host.run(0.05) if f.type == MsgType.TELEM]
    if not first:  # a board that says nothing is told apart at once (an interrupt storm is slow)
        return f"no TELEM in 50 ms, {host.decoder.errors} bad frames"
    telems = first + [f for f in host.run(0.15) if f.type == MsgType.TELEM]
    if chip.core.faults or chip.resets:
        return f"before ARM: faults {chip.core.faults[:1]}, resets {dict(chip.resets)}"
    pins = [s for s in chip.pin_log if s.t_s >= 0.01]
    if any(s.pulses_us != (0.0,) * 4 or s.driven != (True,) * 4 for s in pins) or not chip.pins().driven[0]:
        return f"pins before ARM: {chip.pins()}"
    if host.decoder.errors or not 9 <= len(telems) <= 11:
        return f"{len(telems)} TELEMs in 200 ms, {host.decoder.errors} bad frames"
    # The cable out for 100 ms: RX is undriven, and only PB7's pull-up keeps noise off the line.
    chip.usart1.set_connected(False)
    chip.run(0.1)
    chip.usart1.set_connected(True)
    host.decoder.feed(chip.usart1.take_tx())  # what it sent meanwhile went nowhere
    host.decoder = native.FrameDecoder()
    after = [Telemetry.decode(f.body) for f in host.run(0.05) if f.type == MsgType.TELEM]
    if not after or after[-1].crc_errors or chip.resets:
        return f"after 100 ms unplugged: {after[-1:]}, resets {dict(chip.resets)}"
    info = [f for f in host.run(0.02, host.frame(MsgType.GET_INFO)) if f.type == MsgType.INFO]
    if not info or not native.Info.decode(info[0].body).firmware.startswith("antleg-firmware "):
        return "no INFO"
    replies = host.run(0.03, host.frame(MsgType.ARM, native.ARM_MAGIC.to_bytes(2, "little")))
    if not any(f.type == MsgType.ACK and native.Ack.decode(f.body).status == AckStatus.OK for f in replies):
        return "ARM not acknowledged"
    targets = host.frame(MsgType.SET_TARGETS, native.targets_body(TARGETS_Q))
    replies = host.run(0.06, targets)
    applied = [Telemetry.decode(f.body).applied_q for f in replies if f.type == MsgType.TELEM]
    if not applied or applied[-1] != TARGETS_Q:
        return f"TELEM after SET_TARGETS: {applied[-1:]}"
    now = chip.pins()
    want = tuple(q / 4 for q in TARGETS_Q)
    if now.pulses_us != want or now.period_us != 20000.0 or now.driven != (True,) * 4:
        return f"pins after SET_TARGETS: {now}"
    if chip.core.faults or chip.resets or chip.usart1.tx_overwritten:
        lost = chip.usart1.tx_overwritten
        return f"faults {chip.core.faults[:1]}, resets {dict(chip.resets)}, {lost} bytes lost"
    # Overrun while armed: 32 bytes let go at once. The firmware clears ORE, counts the loss,
    # keeps its pins and keeps answering (the bytes are frame delimiters, so only ORE counts).
    chip.usart1.burst(bytes(32))
    if not [f for f in host.run(0.025) if f.type == MsgType.TELEM]:  # a storm is told apart at once
        return f"no TELEM in 25 ms after an overrun, {chip.core.exceptions_taken} exceptions"
    later = (6400, 5200, 6800, 7600)
    replies = host.run(0.06, host.frame(MsgType.SET_TARGETS, native.targets_body(later)))
    telems = [Telemetry.decode(f.body) for f in replies if f.type == MsgType.TELEM]
    if chip.resets or chip.core.faults or not chip.usart1.overruns:
        return f"after an overrun: resets {dict(chip.resets)}, faults {chip.core.faults[:1]}"
    if not telems or telems[-1].applied_q != later or not telems[-1].crc_errors:
        return f"after an overrun: TELEM {telems[-1:]} (the loss must count, the targets apply)"
    if chip.pins().pulses_us != tuple(q / 4 for q in later):
        return f"pins after an overrun: {chip.pins()}"
    # A main loop stuck for good: the IWDG resets the chip after about 100 ms, the pins go quiet.
    stuck = chip.core.time_s
    chip.core.freeze()
    chip.run(0.2)
    if not chip.reset_log or not 0.09 <= chip.reset_log[0][0] - stuck <= 0.115:
        return f"watchdog reset after a stuck loop: {chip.reset_log[:1]} (stuck at {stuck:.3f} s)"
    if chip.pins().pulses_us != (0.0,) * 4:
        return f"pins after the watchdog reset: {chip.pins()}"
    return None


def test_the_firmware_passes_the_conversation() -> None:
    """The unmutated firmware passes what every mutant must fail."""
    assert _conversation(build_elf("f4")) is None


@pytest.mark.parametrize("mutant", ALL_MUTANTS, ids=lambda m: m.name)
def test_each_register_mistake_is_caught(mutant: Mutant, mutant_elves: dict[str, Path]) -> None:
    caught = _conversation(mutant_elves[mutant.name])
    assert caught is not None, f"{mutant.name}: the emulated board works with this mistake"
    print(f"{mutant.name}: {caught}")
