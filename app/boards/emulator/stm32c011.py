"""The STM32C011's memory and peripherals around the Cortex-M0 core, failing where silicon fails.

Addresses, reset values and bit positions follow RM0490 (the STM32C0 reference manual). Every
peripheral window lists the registers it has: an access to any other offset is a HardFault that
names the address, and a window nobody maps (I2C, SPI, ...) faults as unmapped memory. What the
chip does, the model does, including the ways it goes wrong:

- **Clock gates** (RCC_IOPENR, RCC_APBENR1/2): a peripheral whose enable bit is off ignores
  writes and reads its reset values, so an unclocked GPIO port leaves its pins analog (reset).
- **Flash**: a core clock above 24 MHz with LATENCY = 0 cannot fetch instructions: the core locks
  up at the very store that sets it so, with a fault naming the setting. Flash reads 0xFF past
  the image and ignores plain stores (`CortexM0.ignored_stores`).
- **SRAM** powers up holding seeded random bytes (`seed`), kept through resets.
- **Pins** (GPIOA PA0..PA3): a pin carries TIM1_CHx only in alternate-function mode with AF5;
  what the timer puts there comes from OCxM (PWM mode 1 or 2, forced levels), CCxP (polarity),
  CCxE and MOE, with compare values that reach the pin at update events when preloaded; an
  open-drain output (OTYPER) drives no high level unless pulled up. The pins are sampled as the
  high time per 20 ms frame (`PinSample`), the truth the tests read.
- **TIM1/TIM3**: PSC always, ARR with ARPE, and preloaded CCRx take effect at update events (UG
  or the counter's overflow), which are events in emulated time; UDIS suppresses them; CMS
  (centre-aligned) and DIR (down) change the period and the active time; a channel whose CCxS
  makes it an input drives nothing.
- **USART1**: the baud rate comes from the kernel clock, PRESC, BRR and OVER8; a rate or frame
  format the host's line (115200 8N1) does not match turns every byte into garbage both ways.
  PB6/PB7 carry USART1 only in AF0 on a clocked port. TDR and the shift register are modelled:
  TXE is low for a byte time once both are full, and a byte written over a full TDR replaces the
  one there (it is lost). BRR, PRESC, CR2, CR3 and CR1's frame bits ignore writes while UE = 1.
  Unplugged (`Usart.set_connected`), RX is what PB7's pull makes of it: idle, a break, or noise;
  `Usart.burst` lets bytes go at once, so that the receiver overruns.
- **IWDG**: PR, RLR and WINR take writes only after the 0x5555 key (any other key locks them
  again) and not while their update is busy (PVU, RVU, WVU); the timeout is worked out from what
  the LSI domain holds at each reload (the reset values give 512 ms), and a refresh above the
  window (WINR) resets the chip.

Clocks: SYSCLK = HSISYS = 48 MHz / 2^HSIDIV (RCC_CR[13:11], /4 after reset), HCLK = SYSCLK /
HPRE, PCLK = HCLK / PPRE, timer clock = PCLK (×2 when PPRE divides), USART1 from PCLK, SYSCLK or
HSIKER (RCC_CCIPR). A wrong clock setup therefore shows as a wrong baud rate, tick or pulse.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import random
from collections.abc import Callable

from app.boards.emulator.cortexm import CPI, MAX_SLICE_S, CortexM0, Registers
from app.boards.emulator.elf import Segment
from app.hardware import HardwareError

__all__ = [
    "FLASH_BASE",
    "FLASH_KB",
    "LINE_BAUD",
    "SRAM_BASE",
    "SRAM_SIZE",
    "PinSample",
    "Stm32c011",
    "Timer",
    "Usart",
]

FLASH_BASE = 0x08000000
FLASH_KB = {"f4": 16, "f6": 32}
"""Flash per variant: the STM32C011F4 has 16 KB, the F6 32 KB (same die otherwise)."""
SRAM_BASE, SRAM_SIZE = 0x20000000, 6 * 1024
HSI48_HZ = 48_000_000
LSI_HZ = 32_000
LINE_BAUD = 115200
"""The host's side of the wire (PROTOCOL.md: 115200 8N1)."""
BAUD_TOLERANCE = 0.025
"""How far the chip's rate may sit from the host's before bytes are garbage (16× oversampling
tolerates some 3.75 % between both ends in all)."""
FRAME_S = 0.020
NOISE_MEAN_S = 1e-3
"""Mean time between the spurious bytes a floating RX line picks up."""
"""The servo frame the pins are measured over."""

TIM3_BASE = 0x40000400
IWDG_BASE = 0x40003000
TIM1_BASE = 0x40012C00
USART1_BASE = 0x40013800
RCC_BASE = 0x40021000
FLASH_R_BASE = 0x40022000
GPIOA_BASE, GPIOB_BASE = 0x50000000, 0x50000400
USART1_IRQ = 27

# RCC
_RCC_CR, _RCC_CFGR, _RCC_IOPENR, _RCC_APBENR1, _RCC_APBENR2 = 0x00, 0x08, 0x34, 0x3C, 0x40
_RCC_CCIPR, _RCC_CSR2 = 0x54, 0x60
_RCC_WORDS = (0x00, 0x04, 0x08, 0x18, 0x1C, 0x20, 0x24, 0x28, 0x2C, 0x30, 0x34, 0x38, 0x3C, 0x40)
_RCC_WORDS += (0x44, 0x48, 0x4C, 0x50, 0x54, 0x5C, 0x60)
_CR_HSION, _CR_HSIRDY, _CR_HSEON, _CR_HSERDY = 1 << 8, 1 << 10, 1 << 16, 1 << 17
_CSR2_LSION, _CSR2_LSIRDY, _CSR2_RMVF = 1 << 0, 1 << 1, 1 << 23
_IOPEN = {GPIOA_BASE: 1 << 0, GPIOB_BASE: 1 << 1}
_TIM1EN, _USART1EN, _TIM3EN = 1 << 11, 1 << 14, 1 << 1
RESET_FLAGS = {"pin": 1 << 26, "power-on": 1 << 27, "software": 1 << 28, "watchdog": 1 << 29}
"""RCC_CSR2 reset flags by cause."""
_HPRE = {8: 2, 9: 4, 10: 8, 11: 16, 12: 64, 13: 128, 14: 256, 15: 512}
_PPRE = {4: 2, 5: 4, 6: 8, 7: 16}
_PRESC = (1, 2, 4, 6, 8, 10, 12, 16, 32, 64, 128, 256)
ZERO_WAIT_MAX_HZ = 24e6
"""The fastest HCLK flash serves with LATENCY = 0 (RM0490)."""

# GPIO
_MODER, _OTYPER, _PUPDR, _ODR, _BSRR, _AFRL, _AFRH, _GPIO_BRR = 0x00, 0x04, 0x0C, 0x14, 0x18, 0x20, 0x24, 0x28
_GPIO_WORDS = tuple(range(0x00, 0x2C, 4))
_MODE_OUTPUT, _MODE_AF = 1, 2
PWM_PINS = (0, 1, 2, 3)
"""PA0..PA3: TIM1_CH1..CH4 on AF5."""
_TIM1_AF = 5
_USART1_AF = 0
_TX_PIN, _RX_PIN = 6, 7

# USART
_CR1, _CR2, _BRR, _ISR, _ICR, _RDR, _TDR, _PRESC_R = 0x00, 0x04, 0x0C, 0x1C, 0x20, 0x24, 0x28, 0x2C
_USART_WORDS = tuple(range(0x00, 0x30, 4))
_UE, _RE, _TE, _RXNEIE, _TCIE, _TXEIE = 1 << 0, 1 << 2, 1 << 3, 1 << 5, 1 << 6, 1 << 7
_PCE, _M0, _OVER8, _M1 = 1 << 10, 1 << 12, 1 << 15, 1 << 28
_CR3 = 0x08
_CR1_LOCKED = 1 << 29 | _M1 | 0x3FF << 16 | _OVER8 | _M0 | 1 << 11 | _PCE | 1 << 9
"""CR1's bits written only while UE = 0: FIFOEN, M1, DEAT, DEDT, OVER8, M0, WAKE, PCE, PS."""
_FE, _ORE, _RXNE, _TC, _TXE, _TEACK, _REACK = 1 << 1, 1 << 3, 1 << 5, 1 << 6, 1 << 7, 1 << 21, 1 << 22

# Timers
_TCR1, _EGR, _CCMR1, _CCMR2, _CCER, _CNT, _PSC, _ARR, _CCR1, _BDTR = (
    0x00,
    0x14,
    0x18,
    0x1C,
    0x20,
    0x24,
    0x28,
    0x2C,
    0x34,
    0x44,
)
_TIM1_WORDS = tuple(range(0x00, 0x48, 4))
_TIM3_WORDS = tuple(w for w in range(0x00, 0x44, 4) if w != 0x30)  # no RCR, no BDTR
_CEN, _UDIS, _DIR, _CMS, _ARPE, _UG, _MOE = 1 << 0, 1 << 1, 1 << 4, 3 << 5, 1 << 7, 1 << 0, 1 << 15
_PWM1, _PWM2, _FORCE_LOW, _FORCE_HIGH = 6, 7, 4, 5

# IWDG
_IWDG_KR, _IWDG_PR, _IWDG_RLR, _IWDG_SR, _IWDG_WINR = 0x00, 0x04, 0x08, 0x0C, 0x10
_IWDG_WORDS = (0x00, 0x04, 0x08, 0x0C, 0x10)
_IWDG_UPDATE_S = 5 / LSI_HZ
_IWDG_BUSY = {_IWDG_PR: 1 << 0, _IWDG_RLR: 1 << 1, _IWDG_WINR: 1 << 2}
"""SR's PVU, RVU and WVU: the update of PR, RLR or WINR is on its way to the LSI domain."""
"""PR/RLR/WINR reach the LSI domain some five LSI periods after a write (SR shows it)."""


def _words(base: int, offsets: tuple[int, ...]) -> frozenset[int]:
    return frozenset(base + o for o in offsets)


def garble(byte: int) -> int:
    """What the other end reads of a byte sent at the wrong rate or format: another byte.

    >>> garble(0x00) != 0x00 and garble(0x41) != 0x41
    True
    """
    return (byte * 37 + 0x5B) & 0xFF


class Usart:
    """USART1 (FIFO disabled): TDR and shift register out, RDR in, flags, the interrupt.

    Bytes in arrive at the host's line rate (`feed`); bytes out leave at the chip's own rate
    (`take_tx` hands over those whose last bit has gone by). When the two rates or frame formats
    differ, each byte is garbage at the other end, and received ones also raise FE.
    """

    def __init__(self, chip: Stm32c011, base: int, *, line_baud: int = LINE_BAUD) -> None:
        self.chip, self.base, self.line_baud = chip, base, line_baud
        self.regs = chip.core.map_registers(
            base,
            0x400,
            {base + _ISR: _TC | _TXE},
            words=_words(base, _USART_WORDS),
        )
        self.regs.gate = (chip.rcc._w, _RCC_APBENR2 >> 2, _USART1EN)  # the clock enable bit
        # ISR is kept as it reads (`_sync_isr` after each change), so a read of it runs no
        # Python (registers.c answers it); a write to it (read-only) is put right again.
        self.regs.on_write(base + _ISR, base + _ISR + 4, self._isr_written)
        self.regs.on_write(base + _TDR, base + _TDR + 4, self._tdr_write)
        self.regs.on_read(base + _RDR, base + _RDR + 4, self._rdr_read)
        self.regs.on_write(base + _ICR, base + _ICR + 4, self._icr_write)
        for offset in (_CR1, _CR2, _CR3, _BRR, _PRESC_R):
            self.regs.on_write(base + offset, base + offset + 4, self._config_write)
        chip.core.irq_lines[USART1_IRQ] = self.irq
        # The same level, as exception.c reads it from CR1 and ISR (kept as it reads).
        pairs = ((_RXNEIE, _RXNE | _ORE), (_TXEIE, _TXE), (_TCIE, _TC))
        chip.core.describe_line(USART1_IRQ, control=base + _CR1, status=base + _ISR, pairs=pairs)
        self._w = self.regs._w  # the registers as words, for the paths run at every slice
        self._rcc_w = chip.rcc._w
        self.tx: collections.deque[tuple[float, int]] = collections.deque()
        """(emulated time its last bit has gone, byte as the host reads it), not yet collected."""
        self.tx_dropped = 0
        """Bytes written to TDR while the transmitter was off (they never reach the wire)."""
        self.tx_overwritten = 0
        """Bytes lost because TDR was written again before it was free (TXE low)."""
        self.ignored_writes = 0
        """Configuration writes lost because the USART was enabled (UE = 1)."""
        self.rx_dropped = 0
        """Bytes that arrived while the receiver was off or the RX pin was not USART1_RX."""
        self.overruns = 0
        self.rx_made_up = 0
        """Bytes an undriven RX line made up (noise, or a break while pulled down)."""
        """Bytes lost because the previous one was still in RDR (ORE)."""
        self.rx_queue = bytearray()
        self._burst = bytearray()
        self.connected = True
        """The cable is plugged in: the host's TX drives RX (idle high)."""
        self._noise_next_s: float | None = None
        """Bytes on their way in (`feed`), delivered one line byte time apart."""
        self.last_rx_s: float | None = None
        """Emulated time the last byte came in."""
        self.reset()

    def reset(self) -> None:
        self._config = {o: self.reg(o) for o in (_CR1, _CR2, _CR3, _BRR, _PRESC_R)}
        self._line_cache: tuple[float, bool, bool, bool] | None = None
        self._rx_next_s: float | None = None
        self._tdr: int | None = None
        self._shift_end_s: float | None = None
        self.tx.clear()
        self._sync_isr()

    def reg(self, offset: int) -> int:
        return self.regs.word(self.base + offset)

    def _set(self, offset: int, value: int) -> None:
        self.regs.set_word(self.base + offset, value)

    def baud(self) -> float:
        """The rate the kernel clock, PRESC, BRR and OVER8 give (0 while BRR is below 16)."""
        brr = self.reg(_BRR) & 0xFFFF
        presc = self.reg(_PRESC_R) & 0xF
        clock = self.chip.usart_clock_hz() / (_PRESC[presc] if presc < len(_PRESC) else 256)
        if brr < 16:
            return 0.0
        if self.reg(_CR1) & _OVER8:
            div = (brr & 0xFFF0) | (brr & 7) << 1
            return 2 * clock / div
        return clock / brr

    def byte_s(self) -> float:
        """One frame on the wire at the chip's rate (1 s while the rate is not set)."""
        return self._line()[0]

    def _line(self) -> tuple[float, bool, bool, bool]:
        """(byte time, frames match the host's line, TX pin is USART1_TX, RX pin is USART1_RX),
        worked out again only after a write to the USART's, the RCC's or a GPIO port's
        configuration (`changed`)."""
        line = self._line_cache
        if line is None:
            baud = self.baud()
            chip = self.chip
            line = self._line_cache = (
                10.0 / baud if baud else 1.0,
                self.matches_line(),
                chip.pin_is("B", _TX_PIN, _USART1_AF),
                chip.pin_is("B", _RX_PIN, _USART1_AF),
            )
        return line

    def _config_write(self, address: int, size: int, value: int) -> None:
        """BRR, PRESC, CR2, CR3 and CR1's frame and oversampling bits take writes only while UE
        is 0 (RM0490: "can only be written when the USART is disabled"). The strict reading of
        a write while UE is 1: it is ignored, the register keeps what it held."""
        offset = address - self.base
        held = self._config[offset]
        if self._config[_CR1] & _UE and self.chip.clocked(_RCC_APBENR2, _USART1EN):
            if offset == _CR1:
                value = self.reg(_CR1) & ~_CR1_LOCKED | held & _CR1_LOCKED
                if value & _CR1_LOCKED != self.reg(_CR1) & _CR1_LOCKED:
                    self.ignored_writes += 1
                self._set(_CR1, value)
            else:
                if self.reg(offset) != held:
                    self.ignored_writes += 1
                self._set(offset, held)
        self._config[offset] = self.reg(offset)
        self._sync_isr()
        self.changed()

    def changed(self) -> None:
        """The configuration the line depends on was written."""
        self._line_cache = None
        if not self.connected:
            self._noise_next_s = None  # PB7's pull may have changed: the line is looked at again

    def matches_line(self) -> bool:
        """Rate within tolerance and 8N1: the host reads what the chip sends, and vice versa."""
        cr1 = self.reg(_CR1)
        if cr1 & (_M0 | _M1 | _PCE):
            return False
        baud = self.baud()
        return baud > 0 and abs(baud / self.line_baud - 1) <= BAUD_TOLERANCE

    def enabled(self, bits: int) -> bool:
        return bool(self._rcc_w[_RCC_APBENR2 >> 2] & _USART1EN) and self._w[_CR1 >> 2] & (_UE | bits) == (
            _UE | bits
        )

    def _isr(self) -> int:
        cr1, isr = self.reg(_CR1), self.reg(_ISR) & ~(_TEACK | _REACK | _TXE | _TC)
        if cr1 & _UE:
            isr |= (_TEACK if cr1 & _TE else 0) | (_REACK if cr1 & _RE else 0)
        isr |= _TXE if self._tdr is None else 0
        isr |= _TC if self._tdr is None and self._shift_end_s is None else 0
        return isr

    def irq(self) -> bool:
        w = self._w
        cr1 = w[_CR1 >> 2]
        if not cr1 & (_RXNEIE | _TXEIE | _TCIE) or not self._rcc_w[_RCC_APBENR2 >> 2] & _USART1EN:
            return False
        if cr1 & _RXNEIE and w[_ISR >> 2] & (_RXNE | _ORE):
            return True
        if self._tdr is not None:
            return False
        return bool(cr1 & _TXEIE or (cr1 & _TCIE and self._shift_end_s is None))

    def _sync_isr(self) -> None:
        """ISR's TEACK, REACK, TXE and TC as CR1, TDR and the shift register now make them."""
        self._w[_ISR >> 2] = self._isr()

    def _isr_written(self, address: int, size: int, value: int) -> None:
        self._sync_isr()

    def _tdr_write(self, address: int, size: int, value: int) -> None:
        if not self.enabled(_TE):
            self.tx_dropped += 1
            return
        if self._tdr is not None:
            self.tx_overwritten += 1  # TXE was low: the byte waiting in TDR is replaced
        self._tdr = value & 0xFF
        self._load_shift(self.chip.core.time_s)
        self._sync_isr()

    def _load_shift(self, now: float) -> None:
        """TDR into the shift register if that is free: the byte goes on the wire."""
        if self._tdr is None or self._shift_end_s is not None:
            return
        byte, self._tdr = self._tdr, None
        byte_s, matches, tx_pin, _ = self._line()
        self._shift_end_s = now + byte_s
        if not tx_pin:
            return  # the TX pin is not USART1_TX: nothing reaches the wire
        self.tx.append((self._shift_end_s, byte if matches else garble(byte)))

    def _rdr_read(self, address: int, size: int) -> None:
        self._set(_ISR, self.reg(_ISR) & ~_RXNE)

    def _icr_write(self, address: int, size: int, value: int) -> None:
        self._set(_ISR, self.reg(_ISR) & ~(value & 0x1F))

    # ------------------------------------------------------------------ bytes in and out
    def feed(self, data: bytes) -> None:
        """Bytes arriving on RX, in order, one line byte time apart from now on."""
        if data and not self.rx_queue:
            self._rx_next_s = self.chip.core.time_s + 10.0 / self.line_baud
        self.rx_queue += data

    def burst(self, data: bytes) -> None:
        """Bytes held back by the link and let go at once, faster than any wire (all at the end
        of the next slice): the receiver overruns unless the firmware reads RDR in between."""
        self._burst += data

    def set_connected(self, connected: bool) -> None:
        """Plug or unplug the cable: unplugged, nothing drives RX, and the line is what PB7's
        pull makes of it (`_floating`)."""
        self.connected = connected
        self._noise_next_s = None

    def _floating(self) -> str | None:
        """What an undriven RX line does: None (pulled up: idle, as a line should be), "low"
        (pulled down: a break, a 0x00 with a framing error every byte time), "noise" (no pull:
        it floats and picks up noise, seeded bytes at random times)."""
        if self.connected:
            return None
        pull = self.chip.pull("B", _RX_PIN)
        return None if pull == "up" else "low" if pull == "down" else "noise"

    def _next_noise(self, now: float) -> None:
        kind = self._floating()
        if kind is None:
            self._noise_next_s = float("inf")
        elif kind == "low":
            self._noise_next_s = now + 10.0 / self.line_baud
        else:
            self._noise_next_s = now + self.chip._noise.expovariate(1 / NOISE_MEAN_S)

    def deliver(self, byte: int, *, error: bool = False) -> None:
        """One byte has come in on RX (now); `error`: it came with a framing error."""
        self.last_rx_s = self.chip.core.time_s
        _, matches, _, rx_pin = self._line()
        if not self.enabled(_RE) or not rx_pin:
            self.rx_dropped += 1
            return
        isr = self.reg(_ISR)
        if isr & _RXNE:
            self.overruns += 1
            self._set(_ISR, isr | _ORE)
            return
        if not matches:
            byte, isr = garble(byte), isr | _FE
        elif error:
            isr |= _FE
        self._set(_RDR, byte)
        self._set(_ISR, isr | _RXNE)

    def take_tx(self, until_s: float | None = None) -> bytes:
        """The bytes sent whose last bit has left by emulated time `until_s` (default: all)."""
        out = bytearray()
        while self.tx and (until_s is None or self.tx[0][0] <= until_s):
            out.append(self.tx.popleft()[1])
        return bytes(out)

    def next_event_s(self) -> float:
        t = self._rx_next_s if self.rx_queue and self._rx_next_s is not None else float("inf")
        if self._burst:
            return self.chip.core.time_s
        if not self.connected:
            if self._noise_next_s is None:
                self._next_noise(self.chip.core.time_s)
            t = min(t, self._noise_next_s)  # type: ignore[type-var]
        return min(t, self._shift_end_s) if self._shift_end_s is not None else t

    def after_slice(self) -> None:
        if self._shift_end_s is None and not self.rx_queue and self.connected and not self._burst:
            return
        now = self.chip.core.time_s
        if self._burst:
            data, self._burst = self._burst, bytearray()
            for byte in data:
                self.deliver(byte)
        while not self.connected and (self._noise_next_s or 0.0) <= now:
            if self._noise_next_s is not None:
                noise = self.chip._noise
                self.rx_made_up += 1
                if self._floating() == "low":
                    self.deliver(0, error=True)
                else:  # a spurious start bit: some byte, its stop bit as likely wrong as right
                    self.deliver(noise.randrange(256), error=noise.random() < 0.5)
            self._next_noise(self._noise_next_s or now)
        if self._shift_end_s is not None and now >= self._shift_end_s:
            while self._shift_end_s is not None and now >= self._shift_end_s:
                end, self._shift_end_s = self._shift_end_s, None
                self._load_shift(end)  # back to back: the next byte starts as the last one ends
            self._sync_isr()
        while self.rx_queue and self._rx_next_s is not None and now >= self._rx_next_s:
            self.deliver(self.rx_queue.pop(0))
            self._rx_next_s += 10.0 / self.line_baud
        if not self.rx_queue:
            self._rx_next_s = None


class Timer:
    """TIM1 or TIM3: prescaler, auto-reload and compare preload, update events, four outputs.

    The counter is not stepped: a period starts at each update event (UG, or the overflow one
    period after the last), which the chip takes as an event in emulated time. At an update the
    buffered PSC, ARR (with ARPE) and CCRx (with OCxPE) take effect, as on the chip.
    """

    def __init__(self, chip: Stm32c011, base: int, *, advanced: bool, enable: tuple[int, int]) -> None:
        self.chip, self.base, self.advanced = chip, base, advanced
        self._enable = enable
        self.regs = chip.core.map_registers(
            base,
            0x400,
            {base + _ARR: 0xFFFF},
            words=_words(base, _TIM1_WORDS if advanced else _TIM3_WORDS),
        )
        self.regs.gate = (chip.rcc._w, enable[0] >> 2, enable[1])  # the clock enable bit
        self.regs.on_write(base, base + 0x48, self._write)
        self.regs.on_read(base + _CNT, base + _CNT + 4, self._cnt_read)
        self.updates = 0
        """Update events taken since reset."""
        self.reset()

    def reset(self) -> None:
        self._psc, self._arr, self._ccr = 0, 0xFFFF, [0, 0, 0, 0]
        self._period_start_s = 0.0
        self.next_update_s: float | None = None

    def clocked(self) -> bool:
        return self.chip.clocked(*self._enable)

    def reg(self, offset: int) -> int:
        return self.regs.word(self.base + offset)

    def running(self) -> bool:
        return self.clocked() and bool(self.reg(_TCR1) & _CEN)

    def _preload(self, ch: int) -> bool:
        return bool(self.regs._w[(_CCMR1 if ch < 2 else _CCMR2) >> 2] >> (3 + 8 * (ch % 2)) & 1)

    def _write(self, address: int, size: int, value: int) -> None:
        offset = address - self.base
        if _CCR1 <= offset < _CCR1 + 16 and self._preload((offset - _CCR1) >> 2):
            return  # a preloaded compare value reaches the pins only at the update
        self.chip.pins_changed()
        if offset == _TCR1:
            if value & _CEN and self.next_update_s is None:
                self._start(self.chip.core.time_s)
            elif not value & _CEN:
                self.next_update_s = None
        elif offset == _EGR and value & _UG:
            self.update(self.chip.core.time_s)
            self.regs.set_word(address, 0)  # EGR reads 0
        elif offset == _ARR and not self.reg(_TCR1) & _ARPE:
            self._arr = value & 0xFFFF
        elif _CCR1 <= offset < _CCR1 + 16 and not self._preload((offset - _CCR1) // 4):
            self._ccr[(offset - _CCR1) // 4] = value & 0xFFFF

    def _cnt_read(self, address: int, size: int) -> None:
        ticks = 0
        if self.running():
            ticks = int((self.chip.core.time_s - self._period_start_s) / self.tick_s()) % (self._arr + 1)
        self.regs.set_word(address, ticks)

    def tick_s(self) -> float:
        """One count of the prescaled timer clock, as in effect."""
        return (self._psc + 1) / self.chip.timer_clock_hz()

    def _centre_aligned(self) -> bool:
        return bool(self.reg(_TCR1) & _CMS)

    def period_ticks(self) -> int:
        """Ticks from one update to the next: ARR + 1 counting up or down, 2 × ARR up and down
        (centre-aligned: the counter goes 0..ARR..0)."""
        return 2 * self._arr if self._centre_aligned() else self._arr + 1

    def period_s(self) -> float:
        return max(1, self.period_ticks()) * self.tick_s()

    def _start(self, now: float) -> None:
        self._period_start_s = now
        self.next_update_s = now + self.period_s()

    def update(self, now: float) -> None:
        """An update event: the buffered values take effect and a period begins.

        With UDIS set no update event is generated: the counter restarts (at UG, or as it
        wraps) but the shadow registers keep what they hold (RM0490, TIMx_CR1.UDIS)."""
        if self.reg(_TCR1) & _UDIS:
            self._period_start_s = now
            self.next_update_s = now + self.period_s() if self.running() else None
            return
        self.updates += 1
        self._psc = self.reg(_PSC) & 0xFFFF
        self._arr = self.reg(_ARR) & 0xFFFF
        for ch in range(4):
            if self._preload(ch):
                self._ccr[ch] = self.reg(_CCR1 + 4 * ch) & 0xFFFF
        self._period_start_s = now
        self.next_update_s = now + self.period_s() if self.running() else None
        self.chip.pins_changed()

    def after_slice(self) -> None:
        """Take the update event that has fallen due (slices end at it)."""
        if self.next_update_s is None or self.chip.core.time_s < self.next_update_s:
            return  # (a counter stopped since is found out at the update it would have taken)
        if not self.running():
            self.next_update_s = None
            return
        if self.next_update_s is not None and self.chip.core.time_s >= self.next_update_s:
            self.update(self.next_update_s)

    def output_ticks(self, ch: int) -> int | None:
        """Ticks per period the channel's output is high; None where the timer does not drive it.

        The reference OCxREF follows OCxM (PWM mode 1: high while CNT < CCRx; mode 2: the
        opposite; forced low/high; frozen, and the match modes, stay low); CCxP inverts it;
        the output is driven only with CCxE set and, on TIM1, MOE.
        """
        if not self.clocked():
            return None
        ccer = self.reg(_CCER)
        if not ccer >> (4 * ch) & 1 or (self.advanced and not self.reg(_BDTR) & _MOE):
            return None
        ccmr = self.reg(_CCMR1 if ch < 2 else _CCMR2) >> (8 * (ch % 2))
        if ccmr & 3:
            return None  # CCxS != 00: the channel is an input capture, its pin is not driven
        mode = (ccmr >> 4 & 7) | (ccmr >> 16 & 1) << 3
        period = self.period_ticks()
        high = 0
        if mode == _FORCE_HIGH:
            high = period
        elif self.running() and mode in (_PWM1, _PWM2):
            high = self._active_ticks(self._ccr[ch], period)
            high = high if mode == _PWM1 else period - high
        return period - high if ccer >> (4 * ch + 1) & 1 else high

    def _active_ticks(self, ccr: int, period: int) -> int:
        """Ticks per period OCxREF is active in PWM mode 1 (RM0490, PWM mode): counting up,
        while CNT < CCRx; counting down (DIR), while CNT <= CCRx, so CCRx = 0 still gives one
        tick (0 % is not possible down); centre-aligned, while CNT < CCRx on the way up and on
        the way down, twice CCRx per period."""
        if self._centre_aligned():
            return min(2 * ccr, period)
        if self.reg(_TCR1) & _DIR:
            return min(ccr + 1, period)
        return min(ccr, period)

    def outputs_us(self) -> tuple[float | None, ...]:
        """Each channel's high time per period in µs (None: not driven)."""
        out = []
        for ch in range(4):
            ticks = self.output_ticks(ch)
            out.append(None if ticks is None else round(ticks * self.tick_s() * 1e6, 6))
        return tuple(out)


class Iwdg:
    """The independent watchdog on the 32 kHz LSI: keys, write protection, the update busy flags,
    the reload timeout and the window.

    PR, RLR and WINR live in the LSI domain: a write reaches it some five LSI periods later, and
    SR shows PVU, RVU or WVU until then. A write to one of them while its flag is set is ignored
    (RM0490 asks to wait for the flag; the strict reading of a write that does not is that it is
    lost). A refresh (0xAAAA) reloads the counter from RLR as the LSI domain holds it; with the
    window on (WINR below RLR), a refresh while the counter is still above WINR resets the chip.
    """

    def __init__(self, chip: Stm32c011, base: int) -> None:
        self.chip, self.base = chip, base
        self.regs = chip.core.map_registers(
            base, 0x400, {base + _IWDG_RLR: 0xFFF, base + _IWDG_WINR: 0xFFF}, words=_words(base, _IWDG_WORDS)
        )
        self.regs.on_write(base + _IWDG_KR, base + _IWDG_KR + 4, self._kr_write)
        for offset in (_IWDG_PR, _IWDG_RLR, _IWDG_WINR):
            self.regs.on_write(base + offset, base + offset + 4, self._protected_write)
        self.regs.on_read(base + _IWDG_SR, base + _IWDG_SR + 4, self._sr_read)
        self.refreshes = 0
        """Reloads by the 0xAAAA key since reset."""
        self.ignored_writes = 0
        """Writes to PR, RLR or WINR lost: locked, or while that register's update was busy."""
        self.window_violation: str | None = None
        """Why the watchdog reset the chip early (a refresh above the window), if it did."""
        self.reset()

    def reset(self) -> None:
        """Stopped (a system reset stops a watchdog started by software), registers locked."""
        self.deadline_s: float | None = None
        self._unlocked = False
        self._reload_s = 0.0
        self._held = {o: self.regs.word(self.base + o) for o in _IWDG_BUSY}
        """What each register reads (the last write taken)."""
        self._lsi = dict(self._held)
        """What the LSI domain holds (the counter works from these)."""
        self._busy_until = dict.fromkeys(_IWDG_BUSY, 0.0)
        self._settled_s = 0.0
        """From then on no update is on its way to the LSI domain."""
        self._reload: float | None = None
        """The timeout a refresh gives, once settled and with no window (None: work it out)."""

    def _domain(self, offset: int) -> int:
        """A register's value in the LSI domain now (an update that has gone through counts)."""
        if self.chip.core.time_s >= self._busy_until[offset]:
            self._lsi[offset] = self._held[offset]
        return self._lsi[offset]

    def _tick_s(self) -> float:
        return (4 << min(self._domain(_IWDG_PR) & 7, 6)) / LSI_HZ

    def timeout_s(self) -> float:
        """The time a reload gives, from PR and RLR as the LSI domain holds them."""
        return self._tick_s() * ((self._domain(_IWDG_RLR) & 0xFFF) + 1)

    def counter(self) -> int:
        """The down-counter now (RLR just after a reload)."""
        if self.deadline_s is None:
            return self._domain(_IWDG_RLR) & 0xFFF
        left = (self.deadline_s - self.chip.core.time_s) / self._tick_s()  # RLR + 1 ticks at a reload
        return max(0, min(0xFFF, math.ceil(left) - 1))

    def _kr_write(self, address: int, size: int, value: int) -> None:
        key, core = value & 0xFFFF, self.chip.core
        self.regs.set_word(address, 0)  # KR is write-only
        self._unlocked = key == 0x5555
        if key == 0xCCCC:
            csr2 = RCC_BASE + _RCC_CSR2
            core.write32(csr2, core.read32(csr2) | _CSR2_LSION)
            if self.deadline_s is None:
                self.deadline_s = core.time_s + self.timeout_s()
        elif key == 0xAAAA and self.deadline_s is not None:
            now = core.time_s
            if now >= self._settled_s and self._reload is not None:
                # Nothing on its way to the LSI domain, no window: the refresh the main loop
                # makes every pass, without working the registers out again.
                self.deadline_s = now + self._reload
                self.refreshes += 1
                return
            window = self._domain(_IWDG_WINR) & 0xFFF
            count = self.counter()
            if now >= self._settled_s:
                no_window = window >= (self._domain(_IWDG_RLR) & 0xFFF)
                self._reload = self.timeout_s() if no_window else None
            if window < (self._domain(_IWDG_RLR) & 0xFFF) and count > window:
                # RM0490: a reload while the counter is above the window value resets the chip.
                self.window_violation = f"IWDG refreshed at counter {count}, above the window {window}"
                self.deadline_s = core.time_s
                core.uc.emu_stop()
                return
            self.deadline_s = core.time_s + self.timeout_s()
            self.refreshes += 1

    def _protected_write(self, address: int, size: int, value: int) -> None:
        offset = address - self.base
        now = self.chip.core.time_s
        if not self._unlocked or now < self._busy_until[offset]:
            self.regs.set_word(address, self._held[offset])  # locked or busy: ignored
            self.ignored_writes += 1
            return
        self._domain(offset)  # the update before this one has gone through
        self._held[offset] = self.regs.word(address)
        self._busy_until[offset] = now + _IWDG_UPDATE_S
        self._settled_s = max(self._busy_until.values())
        self._reload = None
        if offset == _IWDG_WINR and self.deadline_s is not None:
            self.deadline_s = now + self.timeout_s()  # writing WINR reloads the counter too

    def _sr_read(self, address: int, size: int) -> None:
        now = self.chip.core.time_s
        self.regs.set_word(address, sum(bit for o, bit in _IWDG_BUSY.items() if now < self._busy_until[o]))


@dataclasses.dataclass(frozen=True)
class PinSample:
    """PA0..PA3 from emulated time `t_s` on: high time per 20 ms frame (µs) and whether driven.

    A pin the timer does not drive (analog, input, another function, output disabled) shows 0 µs
    and `driven` False; a pin held high shows 20000 µs.
    """

    t_s: float
    pulses_us: tuple[float, float, float, float]
    driven: tuple[bool, bool, bool, bool]
    period_us: float
    """TIM1's period as in effect (20000 when set up as the firmware means to)."""


class Stm32c011:
    """The chip: core, memory map, peripherals, reset; runs the firmware in emulated time.

    Args:
        segments: the firmware image (every byte must fall in flash).
        variant: "f4" (16 KB of flash) or "f6" (32 KB).
        cpi: cycles per instruction (see `cortexm.CPI`).
        line_baud: the host's rate on the other end of USART1.
        seed: what power-on SRAM holds and the noise a floating RX line picks up (the same
            seed gives the same run).
        check_alignment: fault unaligned memory accesses (see `cortexm.CortexM0`).
    """

    def __init__(
        self,
        segments: list[Segment],
        *,
        variant: str = "f6",
        cpi: float = CPI,
        line_baud: int = LINE_BAUD,
        seed: int = 0,
        check_alignment: bool = True,
    ) -> None:
        if variant not in FLASH_KB:
            raise HardwareError(f"variant is one of {', '.join(FLASH_KB)}, got {variant!r}")
        self.variant = variant
        self.flash_size = FLASH_KB[variant] * 1024
        self._clock_cache: tuple[float, float, float] | None = None
        self.core = CortexM0(
            hclk_hz=self.hclk_hz,
            cpi=cpi,
            on_reset_request=self._software_reset,
            check_alignment=check_alignment,
        )
        core = self.core
        self.seed = seed
        rng = random.Random(seed)
        core.map(FLASH_BASE, self.flash_size, fill=0xFF, read_only=True)  # erased: 0xFF
        core.map(SRAM_BASE, SRAM_SIZE, rng.randbytes(SRAM_SIZE))  # power-on SRAM: whatever it held
        self._noise = random.Random(rng.getrandbits(64))
        self._pins_dirty = True
        self.rcc = core.map_registers(
            RCC_BASE,
            0x400,
            {RCC_BASE + _RCC_CR: 0x00001540, RCC_BASE + 0x38: 0x00000100},
            words=_words(RCC_BASE, _RCC_WORDS),
        )
        self.rcc.on_read(RCC_BASE, RCC_BASE + 0x400, self._rcc_read)
        self.rcc.on_write(RCC_BASE, RCC_BASE + 0x400, self._rcc_write)
        self.flash = core.map_registers(
            FLASH_R_BASE, 0x400, {FLASH_R_BASE: 0x00000600}, words=frozenset([FLASH_R_BASE])
        )
        self.flash.on_write(FLASH_R_BASE, FLASH_R_BASE + 4, self._clock_written)
        self.gpio: dict[int, Registers] = {}
        for base, moder in ((GPIOA_BASE, 0xEBFFFFFF), (GPIOB_BASE, 0xFFFFFFFF)):
            reset = {base + _MODER: moder} | ({base + _PUPDR: 0x24000000} if base == GPIOA_BASE else {})
            regs = core.map_registers(
                base,
                0x400,
                reset,
                words=_words(base, _GPIO_WORDS),
            )
            regs.gate = (self.rcc._w, _RCC_IOPENR >> 2, _IOPEN[base])  # the clock enable bit
            regs.on_write(base + _BSRR, base + _BSRR + 4, self._gpio_bsrr(base))
            regs.on_write(base + _GPIO_BRR, base + _GPIO_BRR + 4, self._gpio_brr(base))
            regs.on_write(base, base + 0x18, lambda a, s, v: self.pins_changed())
            regs.on_write(base + _AFRL, base + _AFRH + 4, lambda a, s, v: self.pins_changed())
            self.gpio[base] = regs
        self.usart1 = Usart(self, USART1_BASE, line_baud=line_baud)
        self.tim1 = Timer(self, TIM1_BASE, advanced=True, enable=(_RCC_APBENR2, _TIM1EN))
        self.tim3 = Timer(self, TIM3_BASE, advanced=False, enable=(_RCC_APBENR1, _TIM3EN))
        self.iwdg = Iwdg(self, IWDG_BASE)
        for seg in segments:
            if seg.address < FLASH_BASE or seg.address + len(seg.data) > FLASH_BASE + self.flash_size:
                where = f"{seg.address:#010x} ({len(seg.data)} bytes)"
                kb = FLASH_KB[variant]
                raise HardwareError(
                    f"firmware segment at {where} is outside the {kb} KB flash of the {variant}"
                )
            core.load(seg.address, seg.data)
        self.resets: collections.Counter[str] = collections.Counter()
        """Resets after power-on, by cause (watchdog, software)."""
        self.reset_log: list[tuple[float, str]] = []
        """(emulated time, cause) of each of those resets."""
        self.pin_log: list[PinSample] = []
        """PA0..PA3 each time they changed."""
        self._reset_request = False
        self._reset("power-on", keep_sram=False)

    # ------------------------------------------------------------------ clocks
    def _clocks(self) -> tuple[float, float, float]:
        """(SYSCLK, HCLK, PCLK), worked out once a slice (RCC writes count from the next)."""
        if self._clock_cache is None:
            sysclk = self._sysclk_now()
            cfgr = self._rcc(_RCC_CFGR)
            hclk = sysclk / _HPRE.get(cfgr >> 8 & 0xF, 1)
            self._clock_cache = (sysclk, hclk, hclk / _PPRE.get(cfgr >> 12 & 7, 1))
        return self._clock_cache

    def sysclk_hz(self) -> float:
        return self._clocks()[0]

    def _sysclk_now(self) -> float:
        cr, cfgr = self._rcc(_RCC_CR), self._rcc(_RCC_CFGR)
        if cfgr & 7 == 3:
            return float(LSI_HZ)
        return HSI48_HZ / (1 << (cr >> 11 & 7))

    def hclk_hz(self) -> float:
        return self._clocks()[1]

    def pclk_hz(self) -> float:
        return self._clocks()[2]

    def timer_clock_hz(self) -> float:
        return self.pclk_hz() * (1 if self._rcc(_RCC_CFGR) >> 12 & 7 < 4 else 2)

    def usart_clock_hz(self) -> float:
        select = self._rcc(_RCC_CCIPR) & 3
        if select == 1:
            return self.sysclk_hz()
        if select == 2:
            return HSI48_HZ / ((self._rcc(_RCC_CR) >> 5 & 7) + 1)  # HSIKER
        return self.pclk_hz() if select == 0 else 0.0  # 3: LSE, not fitted

    def flash_latency(self) -> int:
        return self.flash.word(FLASH_R_BASE) & 7

    def clocked(self, enable_register: int, bit: int) -> bool:
        """The RCC enable bit of a peripheral is set."""
        return bool(self.rcc._w[enable_register >> 2] & bit)

    def _rcc(self, offset: int) -> int:
        return self.rcc.word(RCC_BASE + offset)

    def _rcc_read(self, address: int, size: int) -> None:
        rcc = self.rcc
        cr = self._rcc(_RCC_CR)
        cr = cr | _CR_HSIRDY if cr & _CR_HSION else cr & ~_CR_HSIRDY
        cr = cr | _CR_HSERDY if cr & _CR_HSEON else cr & ~_CR_HSERDY
        rcc.set_word(RCC_BASE + _RCC_CR, cr)
        cfgr = self._rcc(_RCC_CFGR)
        rcc.set_word(RCC_BASE + _RCC_CFGR, cfgr & ~(7 << 3) | (cfgr & 7) << 3)  # SWS follows SW
        csr2 = self._rcc(_RCC_CSR2)
        csr2 = csr2 | _CSR2_LSIRDY if csr2 & _CSR2_LSION else csr2 & ~_CSR2_LSIRDY
        rcc.set_word(RCC_BASE + _RCC_CSR2, csr2)

    def _rcc_write(self, address: int, size: int, value: int) -> None:
        offset = address - RCC_BASE
        if offset == _RCC_CSR2 and value & _CSR2_RMVF:
            self._clear_reset_flags = True
        self._clock_written(address, size, value)
        self.pins_changed()

    def _clock_written(self, address: int, size: int, value: int) -> None:
        """RCC or the flash latency changed: the wait states are checked at this very store, so
        a core clock raised above 24 MHz before LATENCY is, even by one instruction, fails."""
        self._clock_cache = None
        self.core.clock_changed()
        if not self.core.locked_up and self.hclk_hz() > ZERO_WAIT_MAX_HZ and self.flash_latency() == 0:
            mhz = self.hclk_hz() / 1e6
            self.core.lock_up(
                f"flash read at {mhz:g} MHz with LATENCY = 0 (good to 24 MHz): instruction fetch fails"
            )
            self.core.uc.emu_stop()

    # ------------------------------------------------------------------ GPIO
    def _gpio_bsrr(self, base: int) -> Callable[[int, int, int], None]:
        def write(address: int, size: int, value: int) -> None:
            regs = self.gpio[base]
            odr = regs.word(base + _ODR)
            regs.set_word(base + _ODR, (odr | value & 0xFFFF) & ~(value >> 16))
            regs.set_word(address, 0)
            self.pins_changed()

        return write

    def _gpio_brr(self, base: int) -> Callable[[int, int, int], None]:
        def write(address: int, size: int, value: int) -> None:
            regs = self.gpio[base]
            regs.set_word(base + _ODR, regs.word(base + _ODR) & ~(value & 0xFFFF))
            regs.set_word(address, 0)
            self.pins_changed()

        return write

    def _port(self, port: str) -> int:
        return GPIOA_BASE if port in "Aa" else GPIOB_BASE

    def pin_mode(self, port: str, pin: int) -> int:
        """MODER of a pin as the port holds it (3, analog, on an unclocked port)."""
        base = self._port(port)
        if not self.clocked(_RCC_IOPENR, _IOPEN[base]):
            return 3
        return self.gpio[base].word(base + _MODER) >> (2 * pin) & 3

    def pin_function(self, port: str, pin: int) -> int | None:
        """The alternate function number on a pin in alternate-function mode, else None."""
        if self.pin_mode(port, pin) != _MODE_AF:
            return None
        base = self._port(port)
        return self.gpio[base].word(base + (_AFRL if pin < 8 else _AFRH)) >> (4 * (pin % 8)) & 0xF

    def pull(self, port: str, pin: int) -> str:
        """The pin's PUPDR setting: "up", "down" or "none" (reserved 11 reads as none)."""
        base = self._port(port)
        if not self.clocked(_RCC_IOPENR, _IOPEN[base]):
            return "none"
        bits = self.gpio[base].word(base + _PUPDR) >> (2 * pin) & 3
        return {1: "up", 2: "down"}.get(bits, "none")

    def _drives_high(self, port: str, pin: int) -> bool:
        """An output's high level reaches the line: push-pull, or open drain with the pull-up
        (OTYPER = 1 only sinks; with no pull the line floats, with the pull-down it stays low)."""
        base = self._port(port)
        if not self.gpio[base].word(base + _OTYPER) >> pin & 1:
            return True
        return self.pull(port, pin) == "up"

    def pin_is(self, port: str, pin: int, function: int) -> bool:
        return self.pin_function(port, pin) == function

    # ------------------------------------------------------------------ the pins
    def pins_changed(self) -> None:
        """Something that shapes the pins was written: sample PA0..PA3 at the end of the slice,
        and work the USART's line out again."""
        self._pins_dirty = True
        self.usart1.changed()

    def pins(self) -> PinSample:
        """PA0..PA3 now: high time per 20 ms frame, and whether anything drives them."""
        tim = self.tim1
        period_s = tim.period_s()
        frames = FRAME_S / period_s  # pulses per 20 ms frame, so a wrong period shows
        pulses, driven = [], []
        for ch, pin in enumerate(PWM_PINS):
            mode = self.pin_mode("A", pin)
            high_us, on = 0.0, False
            if mode == _MODE_OUTPUT:
                level = self.gpio[GPIOA_BASE].word(GPIOA_BASE + _ODR) >> pin & 1
                high_us, on = (FRAME_S * 1e6 if level else 0.0), True
            elif mode == _MODE_AF and self.pin_function("A", pin) == _TIM1_AF:
                ticks = tim.output_ticks(ch)
                if ticks is not None:
                    high_us, on = round(ticks * tim.tick_s() * 1e6 * frames, 6), True
            if on and high_us and not self._drives_high("A", pin):
                high_us, on = 0.0, False  # open drain: the high phase floats (or is pulled low)
            pulses.append(high_us)
            driven.append(on)
        return PinSample(
            self.core.time_s,
            (pulses[0], pulses[1], pulses[2], pulses[3]),
            (driven[0], driven[1], driven[2], driven[3]),
            round(period_s * 1e6, 6),
        )

    def _sample_pins(self) -> None:
        self._pins_dirty = False
        now = self.pins()
        last = self.pin_log[-1] if self.pin_log else None
        if last is None or (last.pulses_us, last.driven, last.period_us) != (
            now.pulses_us,
            now.driven,
            now.period_us,
        ):
            self.pin_log.append(now)

    # ------------------------------------------------------------------ reset and run
    def _reset(self, cause: str, *, keep_sram: bool = True) -> None:
        self.core.reset(keep=(SRAM_BASE, FLASH_BASE) if keep_sram else (FLASH_BASE,))
        self.iwdg.reset()
        self.usart1.reset()
        self.tim1.reset()
        self.tim3.reset()
        self._clear_reset_flags = False
        self._clock_written(0, 0, 0)
        self.rcc.set_word(RCC_BASE + _RCC_CSR2, RESET_FLAGS["pin"] | RESET_FLAGS[cause])
        self.pins_changed()

    def _software_reset(self) -> None:
        self._reset_request = True

    def next_event_s(self) -> float:
        """The next moment the chip needs the core stopped: a byte in or out, a timer update,
        the watchdog's expiry. A sleeping core jumps straight there."""
        t = self.usart1.next_event_s()
        for u in (self.tim1.next_update_s, self.tim3.next_update_s, self.iwdg.deadline_s):
            if u is not None and u < t:
                t = u
        return t

    def step(self, limit_s: float) -> None:
        """Run the core for one slice ending no later than `limit_s`, then the chip's events."""
        core, usart = self.core, self.usart1
        for _ in range(3):
            # A byte the code starts sending in this slice is an event not known before it: a
            # slice of at most a byte time keeps TXE from staying low longer than the chip's.
            run_s = usart.byte_s() if usart.enabled(_TE) else MAX_SLICE_S
            end = self.next_event_s()
            core.step(limit_s if limit_s < end else end, run_s=run_s)
            self._events()
            # Asleep, the slice was a jump to the next event, which may wake the core: that
            # slice, and the one it wakes the core for, are taken here rather than in calls of
            # their own (most wake-ups go this way).
            if not core.sleeping or core.time_s >= limit_s or core.locked_up:
                break

    def _events(self) -> None:
        """What falls due at the end of a slice: bytes, timer updates, resets, the pins."""
        core = self.core
        now = core.time_s
        self.usart1.after_slice()
        for timer in (self.tim1, self.tim3):
            if timer.next_update_s is not None and now >= timer.next_update_s:
                timer.after_slice()
        if self._clear_reset_flags:
            self.rcc.set_word(RCC_BASE + _RCC_CSR2, self._rcc(_RCC_CSR2) & 0x00FFFFFF & ~_CSR2_RMVF)
            self._clear_reset_flags = False
        if self._reset_request:
            self._reset_request = False
            self.resets["software"] += 1
            self.reset_log.append((core.time_s, "software"))
            self._reset("software")
        if self.iwdg.deadline_s is not None and core.time_s >= self.iwdg.deadline_s:
            self.resets["watchdog"] += 1
            self.reset_log.append((core.time_s, "watchdog"))
            self._reset("watchdog")
        if self._pins_dirty:
            self._sample_pins()

    def run(self, seconds: float) -> None:
        """Run for `seconds` of emulated time (bytes in through `usart1.feed`, out by `take_tx`)."""
        end = self.core.time_s + seconds
        while end - self.core.time_s >= self.core.cpi / self.hclk_hz():  # not a slice for float dust
            self.step(end)
