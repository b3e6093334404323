"""The compilers that measure a generated law (docs/onboard.md): the host C compiler
(the law as a shared library, loaded with ctypes for the exactness check and the closed
loop) and arm-none-eabi-gcc (the law cross-compiled for a Cortex-M0+ and a Cortex-M4 at
-O2, its sections read with arm-none-eabi-size, the image run by pzc.codegen.emulate).

A law directory holds ``pzc_law.h`` and ``pzc_law.c`` (docs/onboard.md, the C
interface); every build happens in a build directory of the caller's, never in the law
directory. A missing compiler is :class:`ToolchainMissing` (a usage error: a message
saying what to install, exit code 2), never a traceback.

Float ABI per target: the Cortex-M0+ has no FPU, everything is soft float. The
Cortex-M4 is built as a Cortex-M4F (``-mfloat-abi=hard -mfpu=fpv4-sp-d16``) for every
number format: float32 arithmetic runs on the FPU, double arithmetic (the FPU is single
precision only) runs in libgcc's software routines with doubles passed in FPU
registers, and q15 uses no floating point at all.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from pzc.diagnostics import UsageError

#: the files of a law directory that make up the law (main.c is the example, not the law)
LAW_HEADER, LAW_SOURCE = "pzc_law.h", "pzc_law.c"
CROSS_PREFIX = "arm-none-eabi-"
CROSS_INSTALL = ("apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi "
                 "(Debian/Ubuntu; README.md, \"On-board laws\")")
C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic")

#: the bare-metal image the emulator runs: code and constants in flash at 0, data and
#: bss in RAM at 0x20000000 (the Cortex-M memory map); no startup code: the emulator
#: loads .data at its RAM address and RAM starts zeroed, as a reset handler would leave it
FLASH_BASE, FLASH_SIZE = 0x00000000, 0x00100000
RAM_BASE, RAM_SIZE = 0x20000000, 0x00010000
LINKER_SCRIPT = f"""ENTRY(pzc_law_decide)
MEMORY {{
  FLASH (rx) : ORIGIN = {FLASH_BASE:#010x}, LENGTH = {FLASH_SIZE:#x}
  RAM (rwx)  : ORIGIN = {RAM_BASE:#010x}, LENGTH = {RAM_SIZE:#x}
}}
SECTIONS {{
  .text : {{ *(.text*) *(.rodata*) }} > FLASH
  .ARM.exidx : {{ *(.ARM.exidx*) }} > FLASH
  .data : {{ *(.data*) }} > RAM AT> FLASH
  .bss (NOLOAD) : {{ *(.bss*) *(COMMON) }} > RAM
}}
"""


class ToolchainMissing(UsageError):
    """A compiler the command needs is not installed (exit code 2 with this message)."""


class BuildFailed(UsageError):
    """The law did not compile or link; the message carries the compiler's output."""


@dataclass(frozen=True)
class Target:
    """A microcontroller the law is cross-compiled for."""

    name: str
    flags: tuple[str, ...]
    float_abi: str  # what the certificate says about floating point on this target


TARGETS = {
    "cortex-m0plus": Target("cortex-m0plus", ("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"),
                            "soft (no FPU)"),
    "cortex-m4": Target("cortex-m4", ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                                      "-mfpu=fpv4-sp-d16"),
                        "hard, fpv4-sp-d16 (float32 on the FPU; double in libgcc software routines)"),
}


@dataclass(frozen=True)
class Sections:
    """Berkeley sizes in bytes (arm-none-eabi-size): text includes the constants."""

    text: int
    data: int
    bss: int

    @property
    def flash(self) -> int:
        return self.text + self.data

    def to_dict(self) -> dict:
        return {"text": self.text, "data": self.data, "bss": self.bss}


@dataclass(frozen=True)
class CrossBuild:
    """The law cross-compiled for one target: its object, the linked bare-metal image
    (the law and the libgcc routines it calls) and the sizes of both."""

    target: Target
    obj: Path
    elf: Path
    object_sections: Sections
    image_sections: Sections


# --------------------------------------------------------------------------- finding
def host_compiler() -> str:
    """The host C compiler: $CC if set, else gcc, else cc; ToolchainMissing otherwise."""
    for name in ([os.environ["CC"]] if os.environ.get("CC") else ["gcc", "cc"]):
        path = shutil.which(name)
        if path:
            return path
    raise ToolchainMissing("no host C compiler found (tried "
                           f"{os.environ.get('CC') or 'gcc, cc'} on PATH); the law's host build "
                           "(exactness check, `pzc simulate --law`) needs one: apt-get install -y gcc")


def cross_tool(tool: str) -> Optional[str]:
    """Path of arm-none-eabi-TOOL, or None."""
    return shutil.which(CROSS_PREFIX + tool)


def cross_missing_reason() -> Optional[str]:
    """Why the cross-compiled figures cannot be measured here, or None when they can."""
    missing = [CROSS_PREFIX + t for t in ("gcc", "size") if cross_tool(t) is None]
    if missing:
        return f"{' and '.join(missing)} not found on PATH; install with {CROSS_INSTALL}"
    return None


def require_cross() -> None:
    reason = cross_missing_reason()
    if reason:
        raise ToolchainMissing(reason)


def version_line(compiler: str) -> str:
    """The first line of ``compiler --version``."""
    out = subprocess.run([compiler, "--version"], capture_output=True, text=True, check=False)
    return out.stdout.splitlines()[0].strip() if out.stdout else compiler


# --------------------------------------------------------------------------- building
def law_files(law_dir: Path) -> tuple[Path, Path]:
    """(header, source) of a law directory; a usage error naming what is missing."""
    law_dir = Path(law_dir)
    if not law_dir.is_dir():
        raise UsageError(f"--law {str(law_dir)!r}: not a directory; expected the output "
                         "directory of `pzc codegen`")
    files = law_dir / LAW_HEADER, law_dir / LAW_SOURCE
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise UsageError(f"--law {str(law_dir)!r}: {', '.join(missing)} not found; expected "
                         "the output directory of `pzc codegen`")
    return files


def _run(cmd: list[str], what: str) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        detail = "\n".join((out.stderr or out.stdout).strip().splitlines()[:20])
        raise BuildFailed(f"{what} failed ({' '.join(cmd)}):\n{detail}")
    return out


def build_host(law_dir: Path, build_dir: Path) -> Path:
    """The law as a host shared library in ``build_dir`` (for ctypes)."""
    _, source = law_files(law_dir)
    lib = Path(build_dir) / "libpzc_law.so"
    _run([host_compiler(), *C_FLAGS, "-fPIC", "-shared", "-o", str(lib), str(source)],
         f"the host build of {source}")
    return lib


def cross_compile(law_dir: Path, target: str, build_dir: Path) -> CrossBuild:
    """Compile the law for ``target`` (a key of TARGETS) at -O2 and link the bare-metal
    image the emulator runs (entry pzc_law_decide, libgcc for the soft-float routines)."""
    require_cross()
    tgt, (_, source) = TARGETS[target], law_files(law_dir)
    build_dir = Path(build_dir)
    obj, elf, script = (build_dir / f"pzc_law-{target}{ext}" for ext in (".o", ".elf", ".ld"))
    script.write_text(LINKER_SCRIPT)
    gcc = cross_tool("gcc")
    _run([gcc, *C_FLAGS, *tgt.flags, "-ffreestanding", "-c", "-o", str(obj), str(source)],
         f"cross-compiling {source} for {target}")
    _run([gcc, *tgt.flags, "-nostdlib", "-nostartfiles", "-T", str(script), "-o", str(elf),
          str(obj), "-lgcc"], f"linking the {target} image of {source}")
    return CrossBuild(tgt, obj, elf, section_sizes(obj), section_sizes(elf))


def section_sizes(binary: Path) -> Sections:
    """.text/.data/.bss (Berkeley format) of an object or image, by arm-none-eabi-size."""
    out = _run([cross_tool("size"), "-B", str(binary)], f"arm-none-eabi-size {binary}")
    rows = [line.split() for line in out.stdout.strip().splitlines()]
    if len(rows) < 2 or rows[0][:3] != ["text", "data", "bss"]:
        raise BuildFailed(f"arm-none-eabi-size printed an unexpected table:\n{out.stdout}")
    text, data, bss = (int(v) for v in rows[1][:3])
    return Sections(text, data, bss)


# --------------------------------------------------------------------------- header
@dataclass(frozen=True)
class LawHeader:
    """What the C side of a law declares in pzc_law.h: the sizes and the number type."""

    nx: int
    steps: int
    real: str  # "double", "float" or "int16_t"

    @property
    def fmt(self) -> str:
        return {"double": "double", "float": "float32", "int16_t": "q15"}[self.real]


_DEFINE = r"#define\s+{}\s+\(?\s*(\d+)"
_TYPEDEF = re.compile(r"typedef\s+(double|float|int16_t)\s+pzc_real\s*;")


def read_header(law_dir: Path) -> LawHeader:
    """PZC_NX, PZC_STEPS and the pzc_real typedef of the law's header."""
    header, _ = law_files(law_dir)
    text = header.read_text()
    found = {name: re.search(_DEFINE.format(name), text) for name in ("PZC_NX", "PZC_STEPS")}
    real = _TYPEDEF.search(text)
    missing = [n for n, m in found.items() if m is None] + ([] if real else ["typedef pzc_real"])
    if missing:
        raise UsageError(f"{header}: {', '.join(missing)} not found; expected the header "
                         "`pzc codegen` writes (docs/onboard.md)")
    return LawHeader(int(found["PZC_NX"].group(1)), int(found["PZC_STEPS"].group(1)), real.group(1))


# --------------------------------------------------------------------------- host law
#: the C number type of each pzc_real, for ctypes and for packing a state into memory
REAL_CTYPES = {"double": "c_double", "float": "c_float", "int16_t": "c_int16"}
Q15_ONE = 32768  # x_phys = x * scale / 32768 (pzc_law.h)


def encode_state(header: LawHeader, x_phys, scale) -> list:
    """The state vector as the law takes it: physical SI values for double and float32;
    for q15 x = round(x_phys * 32768 / scale), saturated to int16 (pzc_law.h)."""
    if header.real != "int16_t":
        return [float(v) for v in x_phys]
    return [max(-Q15_ONE, min(Q15_ONE - 1, round(float(v) * Q15_ONE / float(s))))
            for v, s in zip(x_phys, scale)]


class HostLaw:
    """A law directory built for the host and loaded with ctypes: :meth:`decide` is
    pzc_law_decide on a physical state. The build directory lives as long as this object."""

    def __init__(self, law_dir: Path, scale: Optional[Sequence[float]] = None,
                 lib: Optional[Path] = None):
        """``scale``: the q15 scale per state when the caller knows it better than the
        library's pzc_state_scale (which holds it in pzc_real); ``lib``: the law's host
        library when the caller built it (:func:`build_host`), else it is built here."""
        import ctypes
        import tempfile

        self.header = read_header(law_dir)
        self._tmp = None if lib is not None else tempfile.TemporaryDirectory(prefix="pzc-law-")
        self._lib = ctypes.CDLL(str(lib if lib is not None else build_host(law_dir, Path(self._tmp.name))))
        real = getattr(ctypes, REAL_CTYPES[self.header.real])
        nx = self.header.nx
        self._state_type, self._plan_type = real * nx, ctypes.c_int8 * max(1, self.header.steps)
        self._decide = self._lib.pzc_law_decide
        self._decide.argtypes = [ctypes.c_int, ctypes.POINTER(real), ctypes.POINTER(ctypes.c_int8)]
        self._decide.restype = ctypes.c_int
        names = (ctypes.c_char_p * nx).in_dll(self._lib, "pzc_state_names")
        self.state_names = tuple(n.decode() for n in names)
        self.scale = tuple(float(v) for v in
                           (scale if scale is not None else (real * nx).in_dll(self._lib, "pzc_state_scale")))

    @property
    def steps(self) -> int:
        return self.header.steps

    def encode(self, x_phys) -> list:
        return encode_state(self.header, x_phys, self.scale)

    def given_state(self, x_phys) -> list[float]:
        """The physical state the law reads for ``x_phys``: a q15 law's int16 state
        decoded (x * scale / 32768), any other law's ``x_phys`` itself."""
        if self.header.real != "int16_t":
            return [float(v) for v in x_phys]
        return [q * s / Q15_ONE for q, s in zip(self.encode(x_phys), self.scale)]

    def decide(self, k: int, x_phys) -> tuple[int, list[int]]:
        """(action or PZC_NO_FEASIBLE, planned remainder plan[0..N-k-1]) at step k."""
        if not 0 <= k < self.steps:
            raise ValueError(f"step {k} outside 0..{self.steps - 1}")
        plan = self._plan_type()
        action = self._decide(k, self._state_type(*self.encode(x_phys)), plan)
        return int(action), [int(v) for v in plan[:self.steps - k]]

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
