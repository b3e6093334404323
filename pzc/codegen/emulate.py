"""Instructions per decision, measured by running the cross-compiled law in an
instruction-set emulator (unicorn, Thumb, M-class; docs/onboard.md).

The bare-metal image of :func:`pzc.codegen.toolchain.cross_compile` is loaded segment
by segment (.data at its RAM address, as a reset handler would copy it; RAM starts
zeroed, so .bss is cleared), the state is written to RAM, and pzc_law_decide(k, x, plan)
is called as the AAPCS says: r0 = k, r1 = &x, r2 = &plan, lr = a return address outside
the image (Thumb bit set), sp at the top of RAM; every call starts from the same saved
registers (a uc context) but r0. Emulation stops when the law returns there. The RAM
and the arguments' page are memory of this process (uc_mem_map_ptr), and the calls are
made by a loop in C (pzc_emulate of emulator.c, through libunicorn's own functions), a
chunk of points per call from Python. On the Cortex-M4 the FPU is enabled first (CPACR CP10/CP11 full access, what the
startup code of a Cortex-M4F does), so hard-float code runs.

What is counted: every instruction the core issues inside the image, from the entry
to the return. A basic-block hook adds the number of Thumb instructions of each block
(16- or 32-bit by the first halfword, ARMv7-M A5.1); an instruction inside an IT block
whose condition fails is counted, as the core issues it (it takes a cycle on a
Cortex-M3/M4). ARMv6-M (the M0+) has no IT. The hook is C (pzc_count_block of
emulator.c, built once per process with the host compiler and handed to libunicorn's
uc_hook_add): a Python hook costs a Python call per block, millions per measurement,
which was half the time of a `pzc codegen` run. It decodes the block from a copy of the
flash image taken after loading (the code never changes) and stops the emulation
(uc_emu_stop) once a call's count reaches MAX_INSTRUCTIONS. The stack depth is measured by
painting: the RAM above the image's .data/.bss is filled with STACK_PAINT before each
call, and the depth is the distance from the initial sp to the lowest byte that differs
after it (a push of the paint byte itself at the very bottom would go unseen). Only the
top STACK_WINDOW bytes are repainted and read per call; when a call writes into the
window's lowest STACK_GUARD bytes the whole stack region is read (the depth as above)
and repainted before the next call.
"""
from __future__ import annotations

import ctypes
import functools
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from pzc.codegen.toolchain import (FLASH_BASE, FLASH_SIZE, RAM_BASE, RAM_SIZE, CrossBuild,
                                   LawHeader, encode_state)

#: where pzc_law_decide returns to: a mapped page past the flash, never executed
RETURN_ADDRESS = FLASH_BASE + FLASH_SIZE
#: the caller's x and plan, in a page of their own (the image's .data/.bss start at RAM_BASE)
ARGS_BASE = 0x30000000
STATE_ADDRESS, PLAN_ADDRESS = ARGS_BASE, ARGS_BASE + 0x100
STACK_TOP = RAM_BASE + RAM_SIZE
#: a deterministic budget per decision: a law that runs longer is reported, not waited for
MAX_INSTRUCTIONS = 5_000_000
_PACK = {"double": "d", "float": "f", "int16_t": "h"}
_CPACR_FULL_ACCESS = 0xF << 20  # CP10 and CP11
STACK_PAINT = 0xA5
#: the top of the stack repainted and read per call (the laws use a few hundred bytes)
STACK_WINDOW = 0x1000
STACK_GUARD = 64

#: the host side of the emulation in C: the instruction counter and the loop over points
EMULATOR_C = Path(__file__).with_name("emulator.c")
#: points per call of the C loop (a progress report after each)
CHUNK = 200


class _BlockCounter(ctypes.Structure):
    _fields_ = [("code", ctypes.c_void_p), ("base", ctypes.c_uint64), ("size", ctypes.c_uint64),
                ("count", ctypes.c_uint64), ("limit", ctypes.c_uint64), ("stop", ctypes.c_void_p)]


class _Emulator(ctypes.Structure):
    _fields_ = [("uc", ctypes.c_void_p), ("context", ctypes.c_void_p),
                ("context_restore", ctypes.c_void_p), ("reg_write", ctypes.c_void_p),
                ("reg_read", ctypes.c_void_p), ("emu_start", ctypes.c_void_p),
                ("reg_r0", ctypes.c_int), ("reg_pc", ctypes.c_int),
                ("entry", ctypes.c_uint64), ("until", ctypes.c_uint64),
                ("counter", ctypes.POINTER(_BlockCounter)),
                ("ram", ctypes.c_void_p), ("image_ram", ctypes.c_void_p),
                ("image_end", ctypes.c_uint64), ("window", ctypes.c_uint64),
                ("ram_size", ctypes.c_uint64), ("guard", ctypes.c_uint64),
                ("paint", ctypes.c_uint8), ("repaint_all", ctypes.c_int),
                ("state", ctypes.c_void_p), ("plan", ctypes.c_void_p), ("state_bytes", ctypes.c_uint64)]


@functools.lru_cache(maxsize=None)
def _emulator_library() -> ctypes.CDLL:
    """emulator.c built with the host compiler (once per process) and loaded; the file
    is removed once loaded."""
    from pzc.codegen.toolchain import BuildFailed, host_compiler

    with tempfile.TemporaryDirectory(prefix="pzc-emu-") as tmp:
        lib = Path(tmp) / "libpzc_emulator.so"
        out = subprocess.run([host_compiler(), "-std=c99", "-O2", "-fPIC", "-shared", "-o", str(lib),
                              str(EMULATOR_C)], capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise BuildFailed(f"building the emulator's driver failed:\n{out.stderr.strip()}")
        found = ctypes.CDLL(str(lib))
    p = ctypes.POINTER
    found.pzc_emulate.restype = ctypes.c_int64
    found.pzc_emulate.argtypes = [p(_Emulator), ctypes.c_int64, p(ctypes.c_int32), ctypes.c_void_p,
                                  ctypes.c_int32, ctypes.c_uint64, p(ctypes.c_uint64), p(ctypes.c_int32),
                                  p(ctypes.c_int8), p(ctypes.c_uint64), p(ctypes.c_uint32), p(ctypes.c_int)]
    return found


def _function(lib, name: str) -> int:
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value


def _add_block_counter(uc, counter: _BlockCounter, begin: int, end: int) -> None:
    """Register pzc_count_block as a UC_HOOK_BLOCK hook of ``uc`` on [begin, end] with
    ``counter`` as its user data, through the binding's libunicorn and engine handle
    (the Python binding's hook_add only takes Python callables)."""
    from unicorn import UC_HOOK_BLOCK, UcError
    from unicorn.unicorn_py3.unicorn import uclib

    counter.stop = _function(uclib, "uc_emu_stop")
    handle = ctypes.c_size_t()
    status = uclib.uc_hook_add(uc._uch, ctypes.byref(handle), UC_HOOK_BLOCK,
                               _function(_emulator_library(), "pzc_count_block"),
                               ctypes.cast(ctypes.pointer(counter), ctypes.c_void_p),
                               ctypes.c_uint64(begin), ctypes.c_uint64(end))
    if status:
        raise UcError(status)


def missing_reason() -> Optional[str]:
    """Why the emulator cannot run here, or None."""
    try:
        import unicorn  # noqa: F401
        import elftools  # noqa: F401
    except ImportError as exc:
        return (f"the Python package {exc.name} is not installed; "
                "install the emulator with pip install 'pzc[embedded]'")
    try:  # the block counter is registered through the binding's libunicorn
        from unicorn.unicorn_py3.unicorn import uclib  # noqa: F401
    except ImportError:
        return (f"unicorn {unicorn.__version__}'s Python binding has no unicorn_py3.unicorn.uclib "
                "(the library the C block counter is registered with; tested with unicorn 2.1.4)")
    return None


def thumb_instructions(code: bytes) -> int:
    """Number of Thumb instructions in ``code``: a halfword starting 0b11101, 0b11110 or
    0b11111 opens a 32-bit instruction (ARMv7-M A5.1), any other is a 16-bit one."""
    count = at = 0
    while at + 1 < len(code):
        first = code[at] | code[at + 1] << 8
        at += 4 if first >> 11 in (0b11101, 0b11110, 0b11111) else 2
        count += 1
    return count


@dataclass(frozen=True)
class Decision:
    """One emulated call."""

    action: int
    plan: tuple[int, ...]
    instructions: int
    stack_bytes: int


class EmulatedLaw:
    """The image of one target in unicorn, ready to call pzc_law_decide repeatedly."""

    def __init__(self, build: CrossBuild, header: LawHeader, scale: Sequence[float]):
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn import arm_const as arm

        self.build, self.header, self.scale = build, header, tuple(scale)
        self._arm = arm
        uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        cortex_m4 = build.target.name == "cortex-m4"
        uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M4 if cortex_m4 else arm.UC_CPU_ARM_CORTEX_M0)
        uc.mem_map(FLASH_BASE, FLASH_SIZE + 0x1000)  # + the page holding RETURN_ADDRESS
        # RAM and the arguments' page are this process's memory (numpy views of it), so
        # restoring RAM, painting and reading the stack and passing x and plan need no copy
        # through the emulator per call
        self._ram, self._args = (_map_host_memory(uc, base, size)
                                 for base, size in ((RAM_BASE, RAM_SIZE), (ARGS_BASE, 0x1000)))
        with open(build.elf, "rb") as f:
            elf = ELFFile(f)
            for seg in elf.iter_segments():
                if seg["p_type"] == "PT_LOAD" and seg["p_filesz"]:
                    uc.mem_write(seg["p_vaddr"], seg.data())
            symbols = elf.get_section_by_name(".symtab").get_symbol_by_name("pzc_law_decide")
            if not symbols:
                raise ValueError(f"{build.elf}: no symbol pzc_law_decide")
            self.entry = symbols[0]["st_value"] | 1
        if cortex_m4:
            uc.reg_write(arm.UC_ARM_REG_C1_C0_2, _CPACR_FULL_ACCESS)
        ram_end = RAM_BASE + build.image_sections.data + build.image_sections.bss
        flash = bytes(uc.mem_read(FLASH_BASE, FLASH_SIZE))
        self._code = ctypes.create_string_buffer(flash, len(flash))
        self._counter = _BlockCounter(ctypes.addressof(self._code), FLASH_BASE, len(flash), 0,
                                      MAX_INSTRUCTIONS)
        _add_block_counter(uc, self._counter, FLASH_BASE, FLASH_BASE + FLASH_SIZE - 1)
        self.uc = uc
        self._image_ram = self._ram[:ram_end - RAM_BASE].copy()
        for reg, value in ((arm.UC_ARM_REG_R1, STATE_ADDRESS), (arm.UC_ARM_REG_R2, PLAN_ADDRESS),
                           (arm.UC_ARM_REG_SP, STACK_TOP), (arm.UC_ARM_REG_LR, RETURN_ADDRESS | 1)):
            uc.reg_write(reg, value)
        self._entry_context = uc.context_save()  # the registers of every call but r0 = k
        self._real = np.dtype(_PACK[header.real]).newbyteorder("<")
        self._driver = self._emulator(uc, ram_end - RAM_BASE)

    def _emulator(self, uc, image_end: int) -> "_Emulator":
        """What emulator.c's pzc_emulate reads: the engine, libunicorn's functions, the
        memory and the stack painting (STACK_WINDOW, STACK_GUARD, STACK_PAINT)."""
        from unicorn.unicorn_py3.unicorn import uclib

        arm, fn = self._arm, (lambda name: _function(uclib, name))
        return _Emulator(
            uc._uch, ctypes.cast(self._entry_context.context, ctypes.c_void_p).value,
            fn("uc_context_restore"), fn("uc_reg_write"), fn("uc_reg_read"), fn("uc_emu_start"),
            arm.UC_ARM_REG_R0, arm.UC_ARM_REG_PC, self.entry, RETURN_ADDRESS, ctypes.pointer(self._counter),
            self._ram.ctypes.data, self._image_ram.ctypes.data, image_end,
            max(image_end, RAM_SIZE - STACK_WINDOW), RAM_SIZE, STACK_GUARD, STACK_PAINT, 1,
            self._args.ctypes.data + STATE_ADDRESS - ARGS_BASE, self._args.ctypes.data + PLAN_ADDRESS - ARGS_BASE,
            self.header.nx * self._real.itemsize)

    def run(self, steps: Sequence[int], states: np.ndarray, budget: Optional[int] = None,
            total: int = 0) -> "Runs":
        """pzc_law_decide(k_i, x_i, plan) for the points in order (emulator.c's loop), each
        from a fresh RAM (the image's .data, zeroed .bss, the painted stack), while the
        instructions emulated so far (``total`` before the first) stay under ``budget``."""
        from unicorn import UcError

        steps = np.ascontiguousarray(steps, np.int32)
        n, horizon = len(steps), self.header.steps
        xs = np.array([encode_state(self.header, list(x), self.scale) for x in states], self._real)
        action, plans = np.zeros(n, np.int32), np.zeros((n, max(1, horizon)), np.int8)
        count, stack = np.zeros(n, np.uint64), np.zeros(n, np.uint32)
        emulated, status = ctypes.c_uint64(total), ctypes.c_int(0)
        p = np.ctypeslib.as_ctypes_type
        done = _emulator_library().pzc_emulate(
            ctypes.byref(self._driver), n, steps.ctypes.data_as(ctypes.POINTER(p(np.int32))),
            xs.ctypes.data, horizon, (2 ** 64 - 1) if budget is None else budget, ctypes.byref(emulated),
            action.ctypes.data_as(ctypes.POINTER(p(np.int32))), plans.ctypes.data_as(ctypes.POINTER(p(np.int8))),
            count.ctypes.data_as(ctypes.POINTER(p(np.uint64))), stack.ctypes.data_as(ctypes.POINTER(p(np.uint32))),
            ctypes.byref(status))
        if status.value > 0:
            raise UcError(status.value)
        if status.value < 0:
            raise RuntimeError(f"{self.build.target.name}: pzc_law_decide did not return within "
                               f"{MAX_INSTRUCTIONS} instructions (k = {int(steps[done])})")
        return Runs(steps[:done], action[:done], plans[:done], count[:done].astype(int), stack[:done].astype(int),
                    int(emulated.value))

    def decide(self, k: int, x_phys: Iterable[float]) -> Decision:
        """pzc_law_decide(k, x, plan) from a fresh RAM (the image's .data, zeroed .bss)."""
        r = self.run([k], np.array([list(x_phys)], float))
        plan = r.plans[0, :max(0, self.header.steps - k)]
        return Decision(int(r.action[0]), tuple(int(v) for v in plan), int(r.count[0]), int(r.stack[0]))


@dataclass(frozen=True)
class Runs:
    """Emulated calls (:meth:`EmulatedLaw.run`), per point: the action, the plan (row i:
    its first N - k_i entries), the instructions and the stack depth; ``total`` the
    instructions emulated so far after them."""

    steps: np.ndarray
    action: np.ndarray
    plans: np.ndarray
    count: np.ndarray
    stack: np.ndarray
    total: int


def _map_host_memory(uc, base: int, size: int) -> np.ndarray:
    """Map [base, base + size) of ``uc`` onto zeroed memory of this process (anonymous
    mmap, page aligned) and return it as a writable uint8 array."""
    import mmap

    from unicorn import UC_PROT_ALL

    mem = mmap.mmap(-1, size)
    view = np.frombuffer(mem, np.uint8)
    uc.mem_map_ptr(base, size, UC_PROT_ALL, view.ctypes.data)
    return view


@dataclass(frozen=True)
class Measurement:
    """Instructions per decision of one target over the verification points."""

    target: str
    points: int
    instructions_worst: int
    instructions_mean: float
    stack_worst: int
    mismatches: tuple[int, ...]  # indices of points where the emulated action != the host's

    def to_dict(self) -> dict:
        return {"points": self.points, "instructions_worst": self.instructions_worst,
                "instructions_mean": self.instructions_mean, "stack_bytes_worst": self.stack_worst,
                "host_mismatches": len(self.mismatches)}


def measure(law: EmulatedLaw, steps: Sequence[int], states: np.ndarray,
            host_actions: Sequence[int], progress: Optional[Callable[[int], None]] = None,
            max_instructions: Optional[int] = None) -> Measurement:
    """Emulate the points (k_i, x_i) in order and compare each returned action with the
    host build's ``host_actions[i]``; ``progress(1)`` after each point (a progress bar).
    With ``max_instructions`` (a deterministic budget: the counts do not depend on the
    clock) the points stop at the first whose emulation brings the instructions emulated
    so far to the budget; ``points`` of the result says how many were emulated."""
    counts, stacks, actions, total = [], [], [], 0
    for at in range(0, len(steps), CHUNK):
        runs = law.run(steps[at:at + CHUNK], states[at:at + CHUNK], max_instructions, total)
        counts.append(runs.count)
        stacks.append(runs.stack)
        actions.append(runs.action)
        total = runs.total
        if progress is not None and len(runs.count):
            progress(len(runs.count))
        if len(runs.count) < len(steps[at:at + CHUNK]):
            break
    counts, stack, action = (np.concatenate(v) if v else np.zeros(0, int) for v in (counts, stacks, actions))
    mismatches = np.flatnonzero(action != np.asarray(host_actions, int)[:len(action)])
    return Measurement(law.build.target.name, len(counts), int(counts.max(initial=0)),
                       float(counts.mean()) if len(counts) else 0.0, int(stack.max(initial=0)),
                       tuple(int(i) for i in mismatches))
