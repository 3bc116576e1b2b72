"""A Cortex-M0 on the unicorn engine: memory, exceptions, NVIC, SysTick and the SCB.

Unicorn emulates the Thumb instruction set of the M profile but delivers no exceptions: it has
no NVIC, and on an `EXC_RETURN` it only reports QEMU's internal exit exception to an interrupt
hook and leaves the frame on the stack (its own tests say so: "unicorn is designed not to handle
any CPU exception"). So this module does what the core does, in software:

- **Entry** (between two slices of instructions): push the 8-word frame r0-r3, r12, lr, the
  return address and xPSR on the main stack, 8-byte aligned (ARMv6-M always aligns, and records
  the padding in bit 9 of the stacked xPSR), set LR to `EXC_RETURN` (0xFFFFFFF9 back to Thread
  mode, 0xFFFFFFF1 back to a preempted handler) and jump to the vector.
- **Return**: the handler's `bx lr` / `pop {pc}` branches to the `EXC_RETURN` address; unicorn
  stays in Thread mode as far as it knows (IPSR is never written, so QEMU takes it for an
  ordinary branch), the page there is mapped, and the interrupt hook QEMU reports it to pops the
  frame, restores the flags and jumps back, or tail-chains into the next pending exception. The
  usual return (to Thread mode, nothing to chain) is done in C (exception.c) when it can be.
- **Priorities**: each exception's priority comes from the SHPR2/SHPR3 and NVIC IPR bytes the
  firmware wrote (two bits on the M0); a pending exception preempts only a lower-priority active
  one, never while PRIMASK is set (HardFault excepted).

Time: instructions run in slices; each instruction counts `cpi` core clock cycles (see `CPI`),
so a slice of `n` instructions takes `n · cpi / hclk` emulated seconds. WFI ends a slice (unicorn
stops after it) and the core sleeps: no instruction runs, and time jumps to the next event the
caller names (a byte, a timer update, the watchdog) or the next SysTick, until a pending exception
that could preempt wakes it (PRIMASK does not keep it asleep, as on the chip). A slice cut short by
WFI is still counted whole; slices after a wake-up are short (`AWAKE_SLICE`, doubling while the
code keeps running), so the time counted beyond the WFI stays below a UART byte time. SysTick counts the core
clock (or HCLK/8) and fires exception 15 when its reload value runs out. Exceptions are taken at
slice boundaries and at exception returns; a slice never crosses the next SysTick, and while
something is pending but masked by PRIMASK the core steps one instruction at a time
(`MASKED_SLICE`), so the exception is taken right after the `cpsie i`, as on the chip, and not
after a WFI further on that would stop the slice with PRIMASK set again.

IPSR reads 0 inside handlers (unicorn is kept in Thread mode); the firmware must not rely on it.
"""

from __future__ import annotations

import ctypes
import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from unicorn import (
    UC_ARCH_ARM,
    UC_HOOK_INTR,
    UC_HOOK_MEM_WRITE,
    UC_HOOK_MEM_WRITE_PROT,
    UC_MODE_MCLASS,
    UC_MODE_THUMB,
    UC_PROT_ALL,
    UC_PROT_EXEC,
    UC_PROT_READ,
    Uc,
    UcError,
)
from unicorn import arm_const as arm
from unicorn.unicorn_py3.unicorn import HOOK_INTR_CFUNC as _HOOK_INTR
from unicorn.unicorn_py3.unicorn import MMIO_READ_CFUNC as _MMIO_READ
from unicorn.unicorn_py3.unicorn import MMIO_WRITE_CFUNC as _MMIO_WRITE
from unicorn.unicorn_py3.unicorn import uc_hook_h as _uc_hook_h
from unicorn.unicorn_py3.unicorn import uclib as _uclib

from app.boards.emulator.memcheck import Unaligned, native_library

__all__ = [
    "CPI",
    "EXC_HARDFAULT",
    "EXC_PENDSV",
    "EXC_SYSTICK",
    "IRQ0",
    "CortexM0",
    "Registers",
]

CPI = 1.5
"""Core clock cycles per instruction. The Cortex-M0+ takes 1 cycle for most ALU instructions, 2
for loads, stores and taken branches; at 48 MHz with one flash wait state a typical mix of
protocol code comes to about 1.5."""
MAX_SLICE_S = 1e-3
"""Longest slice: what the firmware configures mid-slice (SysTick, clocks) takes effect by then."""
AWAKE_SLICE = 2000
"""Instructions in the first slice after a wake-up (62 µs at 48 MHz): the most a WFI in it is
counted late."""
MASKED_SLICE = 1
"""Instructions per slice while an exception is pending but masked by PRIMASK (critical sections
are a few instructions long)."""
ENTRY_CYCLES = 16
"""Cycles the core spends stacking on entry, and again unstacking on return (M0+: 15-16)."""

EXC_HARDFAULT = 3
EXC_SVCALL = 11
EXC_PENDSV = 14
EXC_SYSTICK = 15
IRQ0 = 16
"""Exception number of external interrupt 0."""

EXC_RETURN_HANDLER = 0xFFFFFFF1
EXC_RETURN_THREAD = 0xFFFFFFF9
_EXCP_EXCEPTION_EXIT = 8
"""QEMU's internal exception for a branch to an EXC_RETURN value, reported to interrupt hooks."""
_EXCP_NAMES = {1: "undefined instruction", 2: "SVC", 3: "prefetch abort", 4: "data abort", 7: "BKPT"}
_THREAD_PRIORITY = 256
_WFI = 0xBF30
_CPSIE_I = 0xB662

SCS = 0xE000E000
SYST_CSR, SYST_RVR, SYST_CVR, SYST_CALIB = 0xE000E010, 0xE000E014, 0xE000E018, 0xE000E01C
NVIC_ISER, NVIC_ICER, NVIC_ISPR, NVIC_ICPR = 0xE000E100, 0xE000E180, 0xE000E200, 0xE000E280
NVIC_IPR = 0xE000E400
SCB_CPUID, SCB_ICSR, SCB_VTOR, SCB_AIRCR = 0xE000ED00, 0xE000ED04, 0xE000ED08, 0xE000ED0C
SCB_SCR, SCB_CCR, SCB_SHPR2, SCB_SHPR3 = 0xE000ED10, 0xE000ED14, 0xE000ED1C, 0xE000ED20
SCS_REGISTERS = frozenset(
    [SYST_CSR, SYST_RVR, SYST_CVR, SYST_CALIB, NVIC_ISER, NVIC_ICER, NVIC_ISPR, NVIC_ICPR]
    + [NVIC_IPR + 4 * i for i in range(8)]
    + [SCB_CPUID, SCB_ICSR, SCB_VTOR, SCB_AIRCR, SCB_SCR, SCB_CCR, SCB_SHPR2, SCB_SHPR3]
)
"""The words of the system control space an M0+ has; any other offset is a fault."""
_CPUID_M0PLUS = 0x410CC601
_AIRCR_VECTKEY = 0x05FA
_FRAME_REGS = (
    arm.UC_ARM_REG_R0,
    arm.UC_ARM_REG_R1,
    arm.UC_ARM_REG_R2,
    arm.UC_ARM_REG_R3,
    arm.UC_ARM_REG_R12,
    arm.UC_ARM_REG_LR,
)
_FRAME = struct.Struct("<8I")
_REGISTERS_C = Path(__file__).with_name("registers.c")
_EXCEPTION_C = Path(__file__).with_name("exception.c")
_LINES, _PAIRS = 4, 4

_HELD = ctypes.PyDLL(_uclib._name)


def _holding_the_gil(name: str) -> Any:
    """The engine's function `name`, called without letting go of the GIL.

    The binding's calls let go of it and take it back, and so does every callback into Python
    from inside `uc_emu_start`: tens of thousands of handovers per emulated second. Beside a
    second thread (the board's host, in the bridge's process) on a loaded machine each one may
    wait for that thread to be scheduled again. Held, the interpreter still hands the GIL over
    at its switch interval, from inside the callbacks.
    """
    fn = getattr(_HELD, name)
    binding = getattr(_uclib, name)
    fn.argtypes, fn.restype = binding.argtypes, binding.restype
    return fn


_EMU_START = _holding_the_gil("uc_emu_start")
_REG_READ_BATCH = _holding_the_gil("uc_reg_read_batch")
_REG_WRITE_BATCH = _holding_the_gil("uc_reg_write_batch")
_MEM_READ = _holding_the_gil("uc_mem_read")
_MEM_WRITE = _holding_the_gil("uc_mem_write")

ReadHook = Callable[[int, int], None]
"""(address, size) before a read: write memory to set what the firmware will read."""
WriteHook = Callable[[int, int, int], None]
"""(address, size, value) before a write lands in memory."""


class RegisterBatch:
    """A fixed list of core registers read or written in one engine call.

    The binding's `reg_read_batch` builds its ctypes arguments anew on every call, which costs
    more than the call itself; exception entry and return use these prebuilt ones instead.
    """

    def __init__(self, uc: Uc, ids: Sequence[int]) -> None:
        n = len(ids)
        self._uch = uc._uch
        self._ids = (ctypes.c_int * n)(*ids)
        self._values = (ctypes.c_uint64 * n)()
        base = ctypes.addressof(self._values)
        self._ptrs = (ctypes.c_void_p * n)(*(base + 8 * i for i in range(n)))
        self._n = ctypes.c_int(n)
        # The values as bytes, packed and unpacked in one call: a ctypes array's items one by
        # one cost several times more.
        self._bytes = memoryview(self._values).cast("B")
        self._layout = struct.Struct(f"<{n}Q")

    def read(self) -> list[int]:
        status = _REG_READ_BATCH(self._uch, self._ids, self._ptrs, self._n)
        if status:
            raise UcError(status)
        return list(self._layout.unpack_from(self._bytes))

    def write(self, values: Sequence[int]) -> None:
        self._layout.pack_into(self._bytes, 0, *[v & 0xFFFFFFFF for v in values])
        status = _REG_WRITE_BATCH(self._uch, self._ids, self._ptrs, self._n)
        if status:
            raise UcError(status)


class _Window(ctypes.Structure):
    """registers.c's `struct window`."""

    _fields_ = [
        ("words", ctypes.c_void_p),
        ("plain", ctypes.c_void_p),
        ("gate", ctypes.c_void_p),
        ("gate_bit", ctypes.c_uint32),
        ("words_n", ctypes.c_uint32),
        ("read", ctypes.c_void_p),
    ]


class _Line(ctypes.Structure):
    """exception.c's `struct line`."""

    _fields_ = [
        ("control", ctypes.c_void_p),
        ("status", ctypes.c_void_p),
        ("gate", ctypes.c_void_p),
        ("gate_bit", ctypes.c_uint32),
        ("irq", ctypes.c_int32),
        ("pairs", ctypes.c_int32),
        ("enable", ctypes.c_uint32 * _PAIRS),
        ("flags", ctypes.c_uint32 * _PAIRS),
    ]


class _Returns(ctypes.Structure):
    """exception.c's `struct returns`."""

    _fields_ = [
        ("fast", ctypes.c_int32),
        ("done", ctypes.c_int32),
        ("enabled", ctypes.c_uint32),
        ("lines", ctypes.c_int32),
        ("reg_read_batch", ctypes.c_void_p),
        ("reg_write_batch", ctypes.c_void_p),
        ("mem_read", ctypes.c_void_p),
        ("python", ctypes.c_void_p),
        ("read_ids", ctypes.c_int32 * 2),
        ("write_ids", ctypes.c_int32 * 9),
        ("line", _Line * _LINES),
    ]


def _gate_address(gate: tuple[memoryview, int, int] | None) -> int | None:
    """The address of the clock enable word a gate names (its bytes stay put: a bytearray with a
    view on it is never resized)."""
    if gate is None:
        return None
    words, index, _bit = gate
    return ctypes.addressof(ctypes.c_uint32.from_buffer(words, 4 * index))


BadAccess = Callable[[int, str], None]
"""(address, "read" or "write") of an access to a register the model does not have."""


class Registers:
    """A window of device registers: word storage in Python, served to unicorn as MMIO.

    A read hook runs before the value is read (it may set the word); a write hook runs after the
    written bytes are stored (it may correct them, e.g. for write-1-to-clear bits). Only the words
    in `words` exist: an access to any other offset goes to `on_bad` (a HardFault naming the
    address) instead of reading or writing memory, and so does an unaligned access. While the
    peripheral's clock is gated off (`gate`, or `clocked()` false), writes are ignored and reads
    give the reset values, hooks do not run.
    """

    def __init__(
        self,
        base: int,
        size: int,
        reset: dict[int, int],
        *,
        words: frozenset[int] | None = None,
        clocked: Callable[[], bool] | None = None,
    ) -> None:
        self.base, self.size = base, size
        self.words = words
        self.clocked = clocked
        self.on_bad: BadAccess | None = None
        self._gate: tuple[memoryview, int, int] | None = None
        image = bytearray(size)
        for address, value in reset.items():
            image[address - base : address - base + 4] = value.to_bytes(4, "little")
        self._reset_image = bytes(image)
        self.mem = bytearray(image)
        self._w = memoryview(self.mem).cast("I")  # the same bytes as words (hosts are little-endian)
        self._readers: dict[int, ReadHook] = {}
        self._writers: dict[int, WriteHook] = {}
        # Per word, whether a read only returns the held word (it exists, no read hook runs):
        # registers.c answers those without calling back into Python.
        self._plain = (ctypes.c_uint8 * (size // 4))()
        self._window: _Window | None = None
        self._mark_plain()

    @property
    def gate(self) -> tuple[memoryview, int, int] | None:
        """(words, index, bit): the clock enable bit, where `clocked` would look it up (faster)."""
        return self._gate

    @gate.setter
    def gate(self, gate: tuple[memoryview, int, int] | None) -> None:
        self._gate = gate
        if self._window is not None:
            self._window.gate, self._window.gate_bit = _gate_address(gate), gate[2] if gate else 0

    def _mark_plain(self) -> None:
        words, readers, base = self.words, self._readers, self.base
        for i in range(len(self._plain)):
            address = base + 4 * i
            plain = (words is None or address in words) and address not in readers and self.clocked is None
            self._plain[i] = plain

    def native_window(self, read: object) -> _Window:
        """The window as registers.c sees it, `read` (the Python read callback) for what is not
        plain; kept alive here as long as the window."""
        gate = self._gate
        self._window = _Window(
            words=ctypes.addressof((ctypes.c_uint32 * (self.size // 4)).from_buffer(self.mem)),
            plain=ctypes.addressof(self._plain),
            gate=_gate_address(gate),
            gate_bit=gate[2] if gate else 0,
            words_n=self.size // 4,
            read=ctypes.cast(read, ctypes.c_void_p).value,
        )
        self._window_read = read
        return self._window

    def reset(self) -> None:
        self.mem[:] = self._reset_image

    def on_read(self, begin: int, end: int, fn: ReadHook) -> None:
        self._readers.update(dict.fromkeys(range(begin & ~3, end, 4), fn))
        self._mark_plain()

    def on_write(self, begin: int, end: int, fn: WriteHook) -> None:
        self._writers.update(dict.fromkeys(range(begin & ~3, end, 4), fn))

    def word(self, address: int) -> int:
        return self._w[(address - self.base) >> 2]

    def set_word(self, address: int, value: int) -> None:
        self._w[(address - self.base) >> 2] = value & 0xFFFFFFFF

    def _exists(self, address: int, what: str, size: int = 4) -> bool:
        if address & (size - 1):
            if self.on_bad is not None:
                self.on_bad(address, f"unaligned {size}-byte {what}")
            return False
        if self.words is None or address & ~3 in self.words:
            return True
        if self.on_bad is not None:
            self.on_bad(address, what)
        return False

    def mmio_read(self, uc: Uc, offset: int, size: int, data: object) -> int:
        address = self.base + offset
        words = self.words
        if (offset & (size - 1) or (words is not None and address & ~3 not in words)) and not self._exists(
            address, "read", size
        ):
            return 0
        gate = self.gate
        if gate is not None and not gate[0][gate[1]] & gate[2]:
            return int.from_bytes(self._reset_image[offset : offset + size], "little")
        if self.clocked is not None and not self.clocked():
            return int.from_bytes(self._reset_image[offset : offset + size], "little")
        fn = self._readers.get(address & ~3)
        if fn is not None:
            fn(address, size)
        if size == 4:
            return self._w[offset >> 2]
        return int.from_bytes(self.mem[offset : offset + size], "little")

    def mmio_write(self, uc: Uc, offset: int, size: int, value: int, data: object) -> None:
        address = self.base + offset
        words = self.words
        if (offset & (size - 1) or (words is not None and address & ~3 not in words)) and not self._exists(
            address, "write", size
        ):
            return
        gate = self.gate
        if gate is not None and not gate[0][gate[1]] & gate[2]:
            return
        if self.clocked is not None and not self.clocked():
            return
        self.mem[offset : offset + size] = (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")
        fn = self._writers.get(address & ~3)
        if fn is not None:
            fn(address, size, value & 0xFFFFFFFF)


class CortexM0:
    """The core, its private peripherals (SysTick, NVIC, SCB) and its memory.

    Device registers are unicorn MMIO windows served from Python (`Registers`): only accesses
    to them call back, through callbacks of our own (the binding's wrappers cost a third of an
    access), and plain reads (no read hook) are answered in C (registers.c) without calling
    back at all. The alignment check (`memcheck`, in C) is a code hook that looks at each load and
    store instruction before it runs: a memory hook would cost every access some 400 ns (unicorn
    recovers the guest PC for each one it hands a hook).

    Args:
        hclk_hz: the core clock, asked for at every slice (the chip's RCC sets it).
        cpi: cycles per instruction (see `CPI`).
        on_reset_request: called when the firmware writes SYSRESETREQ to AIRCR.
        check_alignment: HardFault an unaligned halfword or word access to memory, as ARMv6-M
            does (`memcheck`: a few per cent of the emulator's speed). Register windows always
            check.
    """

    def __init__(
        self,
        *,
        hclk_hz: Callable[[], float],
        cpi: float = CPI,
        on_reset_request: Callable[[], None] | None = None,
        check_alignment: bool = True,
    ) -> None:
        self.check_alignment = check_alignment
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M0)
        self._hclk_hz = hclk_hz
        self.cpi = cpi
        self._on_reset_request = on_reset_request
        self._regions: list[tuple[int, int, bytes]] = []
        self._registers: dict[int, Registers] = {}
        self._mmio_callbacks: list[tuple[object, object]] = []
        self._alignment = Unaligned(self.uc) if check_alignment else None
        self._hook_error: BaseException | None = None
        self.irq_lines: dict[int, Callable[[], bool]] = {}
        """Level-sensitive interrupt lines by IRQ number (the peripherals' request outputs)."""
        self.time_s = 0.0
        """Emulated time since power-on."""
        self.instructions = 0
        self.exceptions_taken = 0
        self.deepest = 0
        """The most exceptions active at once (2 = one handler preempted another)."""
        self.ignored_stores: list[tuple[int, int]] = []
        """(address, size) of the last stores to read-only memory (flash), which were ignored."""
        self.ignored_store_count = 0
        self.faults: list[str] = []
        """What went wrong, one line each (bad access, bad instruction, bad EXC_RETURN, lockup)."""
        self.locked_up = False
        self.sleeping = False
        """The core executed WFI and waits for an exception."""
        self._slice = AWAKE_SLICE
        self._wfi_at: dict[int, bool] = {}
        self._cpsie_at: dict[int, bool] = {}
        self._priorities: dict[int, int] = {}
        self.vector_base = 0
        self._trap: str | None = None
        self._vectors: dict[int, tuple[int, ...]] = {}
        self._hclk = 12e6  # until the first slice asks the chip
        self._hclk_stale = True
        sp, pc, lr, xpsr, primask = (
            getattr(arm, f"UC_ARM_REG_{r}") for r in ("SP", "PC", "LR", "XPSR", "PRIMASK")
        )
        self._returns: _Returns | None = None
        """The usual exception return, done in C (exception.c), or None: all of them in Python."""
        self._native_lines = 0
        """The interrupt lines (bits by IRQ number) exception.c can see the level of."""
        python_hook = _HOOK_INTR(self._raw_interrupt)
        lib = native_library(_EXCEPTION_C)
        if lib is None:
            self._raw_hook(UC_HOOK_INTR, python_hook)
        else:
            self._returns = _Returns(
                reg_read_batch=ctypes.cast(_uclib.uc_reg_read_batch, ctypes.c_void_p).value,
                reg_write_batch=ctypes.cast(_uclib.uc_reg_write_batch, ctypes.c_void_p).value,
                mem_read=ctypes.cast(_uclib.uc_mem_read, ctypes.c_void_p).value,
                python=ctypes.cast(python_hook, ctypes.c_void_p).value,
            )
            self._returns.read_ids[:] = [sp, pc]
            self._returns.write_ids[:] = [*_FRAME_REGS, sp, arm.UC_ARM_REG_APSR_NZCV, pc]
            self._mmio_callbacks.append((python_hook, self._returns))
            self._raw_hook(
                UC_HOOK_INTR,
                ctypes.cast(lib.exception_hook, _HOOK_INTR),
                ctypes.c_void_p(ctypes.addressof(self._returns)),
            )
        self._entry_regs = RegisterBatch(self.uc, [*_FRAME_REGS, sp, xpsr, primask])
        self._after_regs = RegisterBatch(self.uc, [pc, *_FRAME_REGS, sp, xpsr, primask])
        self._state: list[int] | None = None
        """The registers `_entry_regs` reads, as the last slice left them (None: not known)."""
        self._entry_writes = RegisterBatch(self.uc, [sp, lr, primask])
        self._return_reads = RegisterBatch(self.uc, [sp, pc, primask])
        self._chain_writes = RegisterBatch(self.uc, [lr, pc])
        self._frame_buf = ctypes.create_string_buffer(_FRAME.size)
        self._return_writes = RegisterBatch(self.uc, [*_FRAME_REGS, sp, arm.UC_ARM_REG_APSR_NZCV, pc])
        self._pc_reg = RegisterBatch(self.uc, [pc])
        self._primask_reg = RegisterBatch(self.uc, [primask])
        self.map_registers(
            SCS, 0x1000, {SCB_CPUID: _CPUID_M0PLUS, SYST_CALIB: 0x40000000 | 5999}, words=SCS_REGISTERS
        )
        self.on_write(SYST_CSR, SYST_CVR + 4, self._systick_write)
        self.on_read(SYST_CSR, SYST_CVR + 4, self._systick_read)
        self.on_write(NVIC_ISER, NVIC_ICPR + 4, self._nvic_write)
        self.on_read(NVIC_ISER, NVIC_ICPR + 4, self._nvic_read)
        self.on_write(SCB_ICSR, SCB_AIRCR + 4, self._scb_write)
        self.on_write(SCB_SHPR2, SCB_SHPR3 + 4, self._priorities_written)
        self.on_write(NVIC_IPR, NVIC_IPR + 32, self._priorities_written)
        self._reset_private()

    # ------------------------------------------------------------------ memory
    def map(self, base: int, size: int, data: bytes = b"", *, fill: int = 0, read_only: bool = False) -> None:
        """Map memory (1 KB multiples) holding `data` at reset, `fill` bytes after it.

        `read_only` memory (flash) ignores the core's plain stores, as the chip's flash does
        outside its programming sequence; each is counted in `ignored_stores`. The engine
        enforces it (the page is mapped without write permission), so no hook runs for the
        loads and fetches.
        """
        self.uc.mem_map(base, size, UC_PROT_READ | UC_PROT_EXEC if read_only else UC_PROT_ALL)
        image = bytes(data).ljust(size, bytes([fill]))
        self._regions.append((base, size, image))
        self.uc.mem_write(base, image)
        if read_only:
            self.uc.hook_add(UC_HOOK_MEM_WRITE_PROT, self._ignored_store, begin=base, end=base + size - 1)
        if self._alignment is not None:
            self._alignment.add(base, base + size - 1, code=read_only)

    def _ignored_store(self, uc: Uc, access: int, address: int, size: int, value: int, data: object) -> bool:
        """A store to read-only memory: ignored (the engine then goes on with the next instruction)."""
        self.ignored_stores.append((address, size))
        del self.ignored_stores[:-16]
        self.ignored_store_count += 1
        return True

    def map_registers(
        self,
        base: int,
        size: int,
        reset: dict[int, int] | None = None,
        *,
        words: frozenset[int] | None = None,
        clocked: Callable[[], bool] | None = None,
    ) -> Registers:
        """Map a window of device registers served from Python; `reset` is {address: word}.

        `words` are the registers that exist (None: every word); `clocked` gates the clock.
        """
        regs = Registers(base, size, reset or {}, words=words, clocked=clocked)
        regs.on_bad = self._bad_access
        self._mmio_map(regs)
        for page in range(base >> 10, (base + size) >> 10):
            self._registers[page] = regs
        return regs

    def _mmio_map(self, regs: Registers) -> None:
        """Serve a register window to unicorn with callbacks of our own.

        The binding's `mmio_map` wraps each callback in two Python layers (an exception guard
        and an adapter), a third of what a register access costs; here an exception is caught
        once, kept, and raised after the slice (`step`), as the binding does.
        """
        uc = self.uc
        returns = self._returns

        def read(handle: object, offset: int, size: int, data: object) -> int:
            try:
                if returns is not None and returns.done:
                    self._returned()  # the time the model sees counts the return's cycles
                return regs.mmio_read(uc, offset, size, None)
            except BaseException as exc:
                self._hook_error = self._hook_error or exc
                uc.emu_stop()
                return 0

        def write(handle: object, offset: int, size: int, value: int, data: object) -> None:
            try:
                if returns is not None and returns.done:
                    self._returned()
                regs.mmio_write(uc, offset, size, value, None)
            except BaseException as exc:
                self._hook_error = self._hook_error or exc
                uc.emu_stop()

        callbacks = (_MMIO_READ(read), _MMIO_WRITE(write))
        self._mmio_callbacks.append(callbacks)  # kept alive as long as the engine
        reader, user = callbacks[0], 0
        lib = native_library(_REGISTERS_C)
        if lib is not None:  # plain reads in C, the rest through `read`
            reader = ctypes.cast(lib.registers_read, _MMIO_READ)
            user = ctypes.addressof(regs.native_window(callbacks[0]))
        status = _uclib.uc_mmio_map(uc._uch, regs.base, regs.size, reader, user, callbacks[1], 0)
        if status:
            raise UcError(status)

    def _raw_hook(self, kind: int, callback: object, user_data: ctypes.c_void_p | None = None) -> None:
        """A hook called by the engine without the binding's wrappers (see `_mmio_map`)."""
        handle = _uc_hook_h()
        self._mmio_callbacks.append((callback, handle))
        status = _uclib.uc_hook_add(
            self.uc._uch,
            ctypes.byref(handle),
            kind,
            callback,
            user_data if user_data is not None else ctypes.c_void_p(0),
            ctypes.c_uint64(1),
            ctypes.c_uint64(0),
        )
        if status:
            raise UcError(status)

    def _raw_interrupt(self, handle: object, intno: int, data: object) -> None:
        try:
            if self._returns is not None and self._returns.done:
                self._returned()
            self._interrupt_hook(self.uc, intno, None)
        except BaseException as exc:
            self._hook_error = self._hook_error or exc
            self.uc.emu_stop()

    def _bad_access(self, address: int, what: str) -> None:
        """An access to a register offset nobody models (or unaligned): stop the slice, then a
        HardFault."""
        if what.startswith("unaligned"):
            self._trap = self._trap or f"{what} at register {address:#010x}"
        else:
            self._trap = self._trap or f"{what} of unmodelled register {address:#010x}"
        self.uc.emu_stop()

    def on_read(self, begin: int, end: int, fn: ReadHook) -> None:
        """Call `fn(address, size)` before every read of a register word in [begin, end)."""
        self._registers[begin >> 10].on_read(begin, end, fn)

    def on_write(self, begin: int, end: int, fn: WriteHook) -> None:
        """Call `fn(address, size, value)` after every write to a register word in [begin, end)."""
        self._registers[begin >> 10].on_write(begin, end, fn)

    def hook_write(self, begin: int, end: int, fn: WriteHook) -> int:
        """A write hook on RAM-backed memory (costs every access some speed while it exists;
        returns the handle for `uc.hook_del`)."""
        return self.uc.hook_add(
            UC_HOOK_MEM_WRITE, lambda uc, acc, a, s, v, d: fn(a, s, v & 0xFFFFFFFF), begin=begin, end=end - 1
        )

    def read32(self, address: int) -> int:
        """One aligned word, from a register window or from memory (no hook runs)."""
        regs = self._registers.get(address >> 10)
        if regs is not None:
            return regs.word(address)
        return int.from_bytes(self.uc.mem_read(address, 4), "little")

    def write32(self, address: int, value: int) -> None:
        """Set one aligned word (no hook runs)."""
        regs = self._registers.get(address >> 10)
        if regs is not None:
            regs.set_word(address, value)
        else:
            self.uc.mem_write(address, (value & 0xFFFFFFFF).to_bytes(4, "little"))

    def load(self, address: int, data: bytes) -> None:
        """Place an image in mapped memory, and make it part of what a reset restores."""
        for i, (base, size, init) in enumerate(self._regions):
            if base <= address and address + len(data) <= base + size:
                image = bytearray(init)
                image[address - base : address - base + len(data)] = data
                self._regions[i] = (base, size, bytes(image))
                self.uc.mem_write(address, data)
                if self._alignment is not None:
                    self._alignment.forget()
                return
        raise ValueError(f"{len(data)} bytes at {address:#010x} fall outside mapped memory")

    # ------------------------------------------------------------------ reset
    def reset(self, *, keep: tuple[int, ...] = ()) -> None:
        """Reset: memory regions back to their reset image (except bases in `keep`, e.g. SRAM),
        SP and PC from the vector table at 0 (the boot alias of flash)."""
        for base, _size, init in self._regions:
            if base not in keep:
                self.uc.mem_write(base, init)
        for regs in set(self._registers.values()):
            regs.reset()
        self._reset_private()
        for reg in (*_FRAME_REGS, arm.UC_ARM_REG_R4, arm.UC_ARM_REG_R5, arm.UC_ARM_REG_R6, arm.UC_ARM_REG_R7):
            self.uc.reg_write(reg, 0)
        for reg in (arm.UC_ARM_REG_R8, arm.UC_ARM_REG_R9, arm.UC_ARM_REG_R10, arm.UC_ARM_REG_R11):
            self.uc.reg_write(reg, 0)
        self.uc.reg_write(arm.UC_ARM_REG_PRIMASK, 0)
        self.uc.reg_write(arm.UC_ARM_REG_CONTROL, 0)
        sp, pc = self.read32(self.boot_base), self.read32(self.boot_base + 4)
        self.uc.reg_write(arm.UC_ARM_REG_MSP, sp)
        self.uc.reg_write(arm.UC_ARM_REG_SP, sp)
        self._state = None
        self._pc = pc & ~1
        if not pc & 1:
            self._fault(f"reset vector {pc:#010x} is not a Thumb address")

    boot_base = 0x08000000
    """Where the reset vector is read (flash, aliased at 0 on the chip)."""

    def _reset_private(self) -> None:
        self.active: list[int] = []
        self._pending: set[int] = set()
        self._nvic_enabled = 0
        self._nvic_pending = 0
        self._tick_next_s: float | None = None
        self._countflag_read = False
        self.locked_up = False
        self.sleeping = False
        self._slice = AWAKE_SLICE
        self._priorities = {}
        self.vector_base = self.boot_base
        if self._returns is not None:
            self._returns.fast = self._returns.done = 0

    # ------------------------------------------------------------------ running
    def step(self, limit_s: float, *, run_s: float = MAX_SLICE_S) -> None:
        """Run one slice, ending no later than emulated time `limit_s` (or the next SysTick),
        and running instructions for `run_s` at most.

        Asleep (after WFI) or locked up, no instruction runs: time goes straight to that end.
        """
        if self._hclk_stale:  # clock changes take effect at the next slice
            self._hclk, self._hclk_stale = self._hclk_hz(), False
        hclk, now = self._hclk, self.time_s
        end = limit_s if limit_s < now + MAX_SLICE_S else now + MAX_SLICE_S
        tick = self._tick_next_s
        if tick is not None and tick < end:
            end = tick
        if self.locked_up:
            self._sleep_until(end)
            return
        best = self._best_pending()
        if self.sleeping:
            if best is None or (self.active and best[0] >= self._current_priority()):
                self._sleep_until(end)
                return
            self.sleeping, self._slice = False, AWAKE_SLICE
        if now + run_s < end:
            end = now + run_s
        waiting = best is not None and self._take(best)
        n = int((end - self.time_s) * hclk / self.cpi)
        n = 1 if n < 1 or waiting else n if n < self._slice else self._slice
        self._trap = None
        uc = self.uc
        uc._hook_exception = None  # what the binding's own hooks (`hook_add`) raised
        returns = self._returns
        if returns is not None:
            # exception.c may return to Thread mode only when the return could not tail-chain.
            enabled = self._nvic_enabled
            returns.fast = (
                len(self.active) == 1
                and not self._pending
                and not self._nvic_pending
                and not enabled & ~self._native_lines
            )
            returns.enabled = enabled
        # `until` = 0 never comes: the firmware runs from flash at 0x08000000.
        status = _EMU_START(uc._uch, self._pc | 1, 0, 0, n)
        if status:
            self._trap = self._trap or f"{UcError(status)}"
        elif uc._hook_exception is not None:
            error, uc._hook_exception = uc._hook_exception, None
            raise error
        if returns is not None and returns.done:
            self._returned()
        if self._hook_error is not None:
            error, self._hook_error = self._hook_error, None
            raise error
        check = self._alignment
        if check is not None and check.hits():
            self._trap = self._trap or check.take()
        # PC and what an exception entry stacks, in one call: a core that sleeps next keeps them
        state = self._after_regs.read()
        self._pc, self._state = state[0], state[1:]
        if self._trap is not None:
            self._fault(f"{self._trap} at pc {self._pc:#010x}")
        elif self._after_wfi():
            self.sleeping = True
        elif self._slice < 1 << 20:
            self._slice *= 2  # busy code: longer slices, fewer calls
        self.instructions += n
        self.time_s += n * self.cpi / hclk
        if self._countflag_read or (self._tick_next_s is not None and self.time_s >= self._tick_next_s):
            self._systick_advance()

    def clock_changed(self) -> None:
        """The core clock may have changed: ask for it again before the next slice."""
        self._hclk_stale = True

    def _cpsie_next(self) -> bool:
        """Step over a `cpsie i` at the PC here without a slice of its own (the caller clears
        PRIMASK): an exception waits behind PRIMASK (the firmware's sleep loop wakes with it
        set), and is taken right after it. False (nothing done) for any other instruction."""
        known = self._cpsie_at.get(self._pc)
        if known is None:
            try:
                known = int.from_bytes(self.uc.mem_read(self._pc, 2), "little") == _CPSIE_I
            except UcError:
                known = False
            self._cpsie_at[self._pc] = known
        if not known:
            return False
        self._pc += 2  # the next slice starts there (or the exception's frame returns there)
        self.instructions += 1
        self.time_s += self.cpi / self._hclk
        return True

    def _after_wfi(self) -> bool:
        """The slice stopped right after a WFI (unicorn returns there); flash does not change,
        so the answer is kept per address."""
        known = self._wfi_at.get(self._pc)
        if known is None:
            try:
                known = int.from_bytes(self.uc.mem_read(self._pc - 2, 2), "little") == _WFI
            except UcError:
                known = False
            self._wfi_at[self._pc] = known
        return known

    def _sleep_until(self, end: float) -> None:
        """No instruction runs (asleep or locked up): time goes straight to `end`."""
        if end > self.time_s:
            self.time_s = end
        if self._countflag_read or (self._tick_next_s is not None and self.time_s >= self._tick_next_s):
            self._systick_advance()

    def _current_priority(self) -> int:
        """The priority the core runs at: the most urgent active exception's, or Thread mode's."""
        active = self.active
        if not active:
            return _THREAD_PRIORITY
        return min(self._priority(e) for e in active)

    def pend(self, exception: int) -> None:
        """Make a system exception pending (SysTick, PendSV, HardFault...)."""
        self._pending.add(exception)
        if self._returns is not None:
            self._returns.fast = 0  # the next return may chain into it: Python's to do

    def _returned(self) -> None:
        """Account for the return exception.c did (to Thread mode): the handler is no longer
        active, and the unstacking took its cycles."""
        returns = self._returns
        assert returns is not None
        for _ in range(returns.done):
            self.active.pop()
            self.time_s += ENTRY_CYCLES / self._hclk
        returns.done = 0

    def describe_line(self, irq: int, *, control: int, status: int, pairs: Sequence[tuple[int, int]]) -> None:
        """Let exception.c see interrupt line `irq`'s level from two register words: up while,
        for one of `pairs` (enable bits, flag bits), `control` has an enable bit and `status` a
        flag bit, with the window's clock on. It must say what `irq_lines[irq]` says, always."""
        returns = self._returns
        if returns is None or returns.lines == _LINES or len(pairs) > _PAIRS:
            return  # no C (or no room): that line's returns stay in Python
        line = returns.line[returns.lines]
        window = self._registers[control >> 10]
        words = ctypes.addressof((ctypes.c_uint32 * (window.size // 4)).from_buffer(window.mem))
        line.control = words + (control - window.base)
        window = self._registers[status >> 10]
        words = ctypes.addressof((ctypes.c_uint32 * (window.size // 4)).from_buffer(window.mem))
        line.status = words + (status - window.base)
        line.gate, line.gate_bit = _gate_address(window.gate), window.gate[2] if window.gate else 0
        line.irq, line.pairs = irq, len(pairs)
        for i, (enable, flags) in enumerate(pairs):
            line.enable[i], line.flags[i] = enable, flags
        returns.lines += 1
        self._native_lines |= 1 << irq

    def lock_up(self, what: str) -> None:
        """The core stops executing for good (until a reset): `what` is recorded as a fault."""
        self.faults.append(what)
        self.locked_up = True

    def freeze(self) -> None:
        """Stop executing without a fault: a main loop stuck for good, as the watchdog sees it."""
        self.locked_up = True

    def _fault(self, what: str) -> None:
        self.sleeping = False
        self.faults.append(what)
        if EXC_HARDFAULT in self.active:
            self.faults.append("lockup: fault inside the HardFault handler")
            self.locked_up = True
            return
        self._enter(EXC_HARDFAULT)

    # ------------------------------------------------------------------ exceptions
    def _priority(self, exc: int) -> int:
        """The exception's priority as SHPR2/3 and NVIC IPR set it (kept until they are written)."""
        known = self._priorities.get(exc)
        if known is None:
            known = self._priorities[exc] = self._priority_now(exc)
        return known

    def _priorities_written(self, address: int, size: int, value: int) -> None:
        self._priorities.clear()

    def _priority_now(self, exc: int) -> int:
        if exc == EXC_HARDFAULT:
            return -1
        if exc == EXC_SVCALL:
            return self.read32(SCB_SHPR2) >> 24 & 0xC0
        if exc in (EXC_PENDSV, EXC_SYSTICK):
            return self.read32(SCB_SHPR3) >> (16 if exc == EXC_PENDSV else 24) & 0xC0
        n = exc - IRQ0
        return self.read32(NVIC_IPR + 4 * (n // 4)) >> (8 * (n % 4)) & 0xC0

    def _best_pending(self) -> tuple[int, int] | None:
        """(priority, exception) of the most urgent pending exception that is not active."""
        lines, enabled = self._nvic_pending, self._nvic_enabled
        if enabled:
            for n, level in self.irq_lines.items():
                if enabled >> n & 1 and level():
                    lines |= 1 << n
            lines &= enabled
        elif not self._pending:
            return None
        if not lines and not self._pending:
            return None
        if not self.active and not lines and len(self._pending) == 1:  # the usual case: one SysTick
            (only,) = self._pending
            return self._priority(only), only
        candidates = [*self._pending]
        while lines:
            low = lines & -lines  # one set bit at a time, lowest first
            candidates.append(IRQ0 + low.bit_length() - 1)
            lines ^= low
        ranked = [(self._priority(e), e) for e in candidates if e not in self.active]
        return min(ranked) if ranked else None

    def _take_pending(self) -> bool:
        """Enter the most urgent pending exception if it may preempt.

        Returns True when one waits behind PRIMASK, which any instruction (`cpsie i`) may clear:
        the next slice is then kept short. One that waits behind an active handler's priority
        is taken at that handler's return (the return hook calls this again), so need not be.
        """
        best = self._best_pending()
        return best is not None and self._take(best)

    def _take(self, best: tuple[int, int]) -> bool:
        """`_take_pending` for the (priority, exception) `_best_pending` found."""
        state = self._state or self._entry_regs.read()  # the frame, SP, xPSR and PRIMASK
        if state[-1] & 1 and best[1] != EXC_HARDFAULT:
            if not self._cpsie_next():
                return True
            state[-1] = 0  # `cpsie i` ran: the exception is taken right after it
            if best[0] >= self._current_priority():
                self._primask_reg.write((0,))
                self._state = None
                return False
        if best[0] < self._current_priority():
            self._enter(best[1], state)
        return False

    def _enter(self, exc: int, state: list[int] | None = None) -> None:
        uc = self.uc
        *regs, sp, xpsr, primask = self._entry_regs.read() if state is None else state
        self._state = None
        xpsr = xpsr & 0xF0000000 | 1 << 24 | (self.active[-1] if self.active else 0)
        if sp & 4:
            sp -= 4
            xpsr |= 1 << 9
        sp -= _FRAME.size
        frame = _FRAME.pack(*regs, self._pc, xpsr)
        if _MEM_WRITE(uc._uch, sp, frame, _FRAME.size):  # no RAM where SP points: the core cannot stack
            self.lock_up(f"lockup: exception {exc} cannot push its frame at sp {sp:#010x}")
            return
        lr = EXC_RETURN_HANDLER if self.active else EXC_RETURN_THREAD
        self._entry_writes.write((sp, lr, primask))
        self._pending.discard(exc)
        if exc >= IRQ0:
            self._nvic_pending &= ~(1 << (exc - IRQ0))
        self.active.append(exc)
        self.exceptions_taken += 1
        self.deepest = max(self.deepest, len(self.active))
        self.time_s += ENTRY_CYCLES / self._hclk
        vector = self._vector(exc)
        self._pc = vector & ~1
        if not vector & 1:
            self._fault(f"vector {exc} ({vector:#010x}) is not a Thumb address")

    def _vector(self, exc: int) -> int:
        """A vector table entry (flash does not change while running, so the table is cached)."""
        table = self._vectors.get(self.vector_base)
        if table is None:
            raw = self.uc.mem_read(self.vector_base, 4 * 48)
            table = self._vectors[self.vector_base] = struct.unpack("<48I", raw)
        return table[exc]

    def _interrupt_hook(self, uc: Uc, intno: int, data: object) -> None:
        if intno != _EXCP_EXCEPTION_EXIT:
            # An undefined instruction, BKPT, SVC (not modelled) or a fault: a HardFault.
            self._trap = f"CPU exception {intno} ({_EXCP_NAMES.get(intno, 'other')})"
            uc.emu_stop()
            return
        sp, address, primask = self._return_reads.read()
        exc_return = address | 1
        expected = EXC_RETURN_HANDLER if len(self.active) > 1 else EXC_RETURN_THREAD
        if not self.active or exc_return != expected:
            self.faults.append(f"bad EXC_RETURN {exc_return:#010x} with active exceptions {self.active}")
            self.locked_up = True
            uc.emu_stop()
            return
        self.time_s += ENTRY_CYCLES / self._hclk
        returning = self.active.pop()
        best = self._best_pending()
        if best is not None and best[0] < self._current_priority() and not primask & 1:
            # Tail-chaining: the frame stays on the stack, the next handler starts at once with
            # the same EXC_RETURN (ARMv6-M skips the unstacking and stacking in between).
            self.time_s -= ENTRY_CYCLES / self._hclk / 2  # the chain costs less than both
            self._chain(best[1], exc_return)
            return
        status = _MEM_READ(uc._uch, sp, self._frame_buf, _FRAME.size)
        if status:
            self.active.append(returning)
            self._trap = f"exception return cannot read its frame at sp {sp:#010x}"
            uc.emu_stop()
            return
        *regs, pc, xpsr = _FRAME.unpack(self._frame_buf.raw)
        sp += _FRAME.size + (4 if xpsr & 1 << 9 else 0)
        self._return_writes.write((*regs, sp, xpsr & 0xF0000000, (pc & ~1) | 1))
        self._pc = pc & ~1

    def _chain(self, exc: int, exc_return: int) -> None:
        """Enter `exc` straight from the handler that just returned (its frame stays)."""
        self._pending.discard(exc)
        if exc >= IRQ0:
            self._nvic_pending &= ~(1 << (exc - IRQ0))
        self.active.append(exc)
        self.exceptions_taken += 1
        vector = self._vector(exc)
        self._pc = vector & ~1
        self._chain_writes.write((exc_return, vector | 1))
        if not vector & 1:
            self._fault(f"vector {exc} ({vector:#010x}) is not a Thumb address")

    # ------------------------------------------------------------------ SysTick
    def _systick_period_s(self, csr: int | None = None) -> float:
        """One SysTick period: (RVR + 1) core clocks, or 8 times that with CLKSOURCE = 0."""
        csr = self.read32(SYST_CSR) if csr is None else csr
        reload = (self.read32(SYST_RVR) & 0xFFFFFF) + 1
        return reload * (1 if csr & 4 else 8) / self._hclk

    def _systick_write(self, address: int, size: int, value: int) -> None:
        if address == SYST_CSR:
            if value & 1 and self._tick_next_s is None:
                self._tick_next_s = self.time_s + self._systick_period_s(value)
            elif not value & 1:
                self._tick_next_s = None
        elif address == SYST_CVR and self._tick_next_s is not None:
            self._tick_next_s = self.time_s + self._systick_period_s()

    def _systick_read(self, address: int, size: int) -> None:
        if address == SYST_CSR:
            self._countflag_read = True
        elif address == SYST_CVR and self._tick_next_s is not None:
            period = self._systick_period_s()
            left = max(0.0, self._tick_next_s - self.time_s) / period
            self.write32(SYST_CVR, int(left * (self.read32(SYST_RVR) & 0xFFFFFF)))

    def _systick_advance(self) -> None:
        if self._countflag_read:
            self.write32(SYST_CSR, self.read32(SYST_CSR) & ~(1 << 16))
            self._countflag_read = False
        if self._tick_next_s is None or self.time_s < self._tick_next_s:
            return
        csr = self.read32(SYST_CSR)
        self.write32(SYST_CSR, csr | 1 << 16)
        if csr & 2:
            self.pend(EXC_SYSTICK)
        self._tick_next_s += self._systick_period_s()
        if self._tick_next_s <= self.time_s:  # far behind (a reload changed): restart from now
            self._tick_next_s = self.time_s + self._systick_period_s()

    # ------------------------------------------------------------------ NVIC, SCB
    def _nvic_write(self, address: int, size: int, value: int) -> None:
        if self._returns is not None:
            self._returns.fast = 0  # enabled or pending lines changed: the slice's returns are Python's
        if address == NVIC_ISER:
            self._nvic_enabled |= value
        elif address == NVIC_ICER:
            self._nvic_enabled &= ~value
        elif address == NVIC_ISPR:
            self._nvic_pending |= value
        elif address == NVIC_ICPR:
            self._nvic_pending &= ~value

    def _nvic_read(self, address: int, size: int) -> None:
        for reg, value in ((NVIC_ISER, self._nvic_enabled), (NVIC_ICER, self._nvic_enabled)):
            self.write32(reg, value)
        for reg, value in ((NVIC_ISPR, self._nvic_pending), (NVIC_ICPR, self._nvic_pending)):
            self.write32(reg, value)

    def _scb_write(self, address: int, size: int, value: int) -> None:
        if address == SCB_ICSR:
            if value & 1 << 28:
                self.pend(EXC_PENDSV)
            if value & 1 << 26:
                self.pend(EXC_SYSTICK)
        elif address == SCB_VTOR:
            self.vector_base = value & 0xFFFFFF80
        elif address == SCB_AIRCR and value >> 16 == _AIRCR_VECTKEY and value & 4:
            if self._on_reset_request is not None:
                self._on_reset_request()
            self.uc.emu_stop()

    @property
    def nvic_enabled(self) -> int:
        """The NVIC's interrupt enable bits (ISER)."""
        return self._nvic_enabled
