"""The Cortex-M0+'s alignment rule on the emulated core: memcheck.c, built once with the host's
C compiler and installed as a unicorn code hook.

Unicorn does not fault an unaligned halfword or word access on the M0 (QEMU 5 checks alignment
only for exclusive accesses); ARMv6-M HardFaults on every one. The check looks at instructions,
not accesses: before each load or store runs, the hook works out its address from the registers
and the Thumb encoding, and stops the engine before an unaligned one (the store never lands, as
on the chip). A memory hook, the obvious way, costs every access some 400 ns even in C (unicorn
recovers the guest PC for each access it hands a hook: measured, 17-24 % of the emulator's time
at 50 Hz SET_TARGETS, 320 000 accesses per emulated second); the code hook costs a few per cent.
The C is compiled into the user's own cache folder (`app.boards.emulator.native`). Without a C
compiler the check is a memory hook in Python, at half the emulator's speed; it sees the access itself, so an
unaligned store there lands before the fault.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from unicorn import UC_HOOK_CODE, UC_HOOK_MEM_READ, UC_HOOK_MEM_WRITE, UC_MEM_WRITE, Uc, UcError
from unicorn import arm_const as arm
from unicorn.unicorn_py3.unicorn import uc_hook_h
from unicorn.unicorn_py3.unicorn import uclib as _uclib

from app.boards.emulator.native import native_library

__all__ = ["Unaligned"]

SOURCE = Path(__file__).with_name("memcheck.c")


_RANGES = 8


class _State(ctypes.Structure):
    _fields_ = [
        ("address", ctypes.c_uint64),
        ("size", ctypes.c_int32),
        ("store", ctypes.c_int32),
        ("hits", ctypes.c_int32),
        ("ranges", ctypes.c_int32),
        ("stop", ctypes.c_void_p),
        ("reg_read", ctypes.c_void_p),
        ("mem_read", ctypes.c_void_p),
        ("begin", ctypes.c_uint64 * _RANGES),
        ("end", ctypes.c_uint64 * _RANGES),
        ("cache_base", ctypes.c_uint64),
        ("cache_halfwords", ctypes.c_uint64),
        ("cache", ctypes.c_void_p),
        ("regs", ctypes.c_int32 * 9),
    ]


def _library() -> ctypes.CDLL | None:
    """memcheck.c as a shared library, or None without a C compiler."""
    return native_library(SOURCE)


class Unaligned:
    """The alignment check on one engine, over the memory ranges `add` names; `take()` after
    each slice."""

    def __init__(self, uc: Uc) -> None:
        lib = _library()
        self._uc = uc
        self._state = _State(
            stop=_address(_uclib.uc_emu_stop),
            reg_read=_address(_uclib.uc_reg_read),
            mem_read=_address(_uclib.uc_mem_read),
        )
        self._state.regs[:] = [*(getattr(arm, f"UC_ARM_REG_R{i}") for i in range(8)), arm.UC_ARM_REG_SP]
        self._cache: ctypes.Array[ctypes.c_uint32] | None = None
        self.native = lib is not None
        """The check runs in C (False: in Python, slower)."""
        if lib is not None:
            handle = uc_hook_h()
            status = _uclib.uc_hook_add(
                uc._uch,
                ctypes.byref(handle),
                UC_HOOK_CODE,
                ctypes.cast(lib.memcheck_hook, ctypes.c_void_p),
                ctypes.cast(ctypes.pointer(self._state), ctypes.c_void_p),
                ctypes.c_uint64(1),
                ctypes.c_uint64(0),
            )
            if status:
                raise UcError(status)

    def add(self, begin: int, end: int, *, code: bool = False) -> None:
        """Check accesses to [begin, end] (inclusive); `code`: the instructions there (flash)
        do not change while running, so what each is is kept."""
        state = self._state
        if state.ranges == _RANGES:
            raise ValueError(f"the alignment check covers {_RANGES} ranges at most")
        state.begin[state.ranges], state.end[state.ranges] = begin, end
        state.ranges += 1
        if not self.native:
            self._uc.hook_add(UC_HOOK_MEM_READ | UC_HOOK_MEM_WRITE, self._python_hook, begin=begin, end=end)
        elif code and self._cache is None:
            halfwords = (end - begin + 1) // 2
            self._cache = (ctypes.c_uint32 * halfwords)()
            state.cache_base, state.cache_halfwords = begin, halfwords
            state.cache = ctypes.addressof(self._cache)

    def forget(self) -> None:
        """The code changed (an image was loaded): what each instruction is, is looked up again."""
        if self._cache is not None:
            ctypes.memset(self._cache, 0, ctypes.sizeof(self._cache))

    def _python_hook(self, uc: Uc, access: int, address: int, size: int, value: int, data: object) -> None:
        if size > 1 and address & (size - 1):
            state = self._state
            state.hits += 1
            if state.hits == 1:
                state.address, state.size, state.store = address, size, access == UC_MEM_WRITE
                uc.emu_stop()

    def hits(self) -> int:
        """Unaligned accesses since the last `take` (0: nothing to say, cheap to ask)."""
        return self._state.hits

    def take(self) -> str | None:
        """The first unaligned access since the last call, in words, or None."""
        state = self._state
        if not state.hits:
            return None
        what = "store" if state.store else "load"
        state.hits = 0
        return f"unaligned {state.size}-byte {what} at {state.address:#010x}"


def _address(fn: object) -> int | None:
    return ctypes.cast(fn, ctypes.c_void_p).value
