"""certificate.json of a generated law (docs/onboard.md): what the law stores (from the
law), its exactness over the box (from pzc.codegen.exactness), and what this module
measures on the compiled C: section sizes per target (arm-none-eabi-size) and
instructions per decision over the verification points (the emulator), with the
emulated decisions checked against the host build's on every point.

Every figure is measured; one that cannot be (a toolchain or the emulator missing) is
``null`` with a ``"reason"`` beside it, never an estimate.
"""
from __future__ import annotations

import contextlib
import json
import platform
import tempfile
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Mapping, Optional, Sequence

import numpy as np

from pzc.codegen import emulate, toolchain
from pzc.outputs import write_text

CERTIFICATE = "certificate.json"
#: the law's part, in the order of docs/onboard.md
LAW_KEYS = ("spec", "task", "law", "format", "state", "box", "actions", "sequences", "table_bytes")
SIZE_KEYS = ("text", "data", "bss")
COUNT_KEYS = ("instructions_worst", "instructions_mean")
#: instructions emulated per target at most when `pzc codegen` measures its law (a
#: deterministic budget that keeps generation within the issue's minute, docs/onboard.md):
#: a law whose decisions are long is measured on a prefix of :func:`emulation_order`, and
#: its certificate says how many points each target ran
EMULATION_BUDGET = 40_000_000
ORDER_SEED = 0


def unmeasured(reason: str, keys: Sequence[str] = SIZE_KEYS + COUNT_KEYS) -> dict:
    """Figures that could not be measured: each null, and why."""
    return {**{k: None for k in keys}, "reason": reason}


def emulation_order(corner: np.ndarray, seed: int = ORDER_SEED) -> np.ndarray:
    """Indices of the verification points in the order they are emulated: the box
    corners first (in the check's order), then the others in a seeded random
    permutation, so any prefix is the corners plus a uniform sample of the rest."""
    corner = np.asarray(corner, bool)
    rest = np.flatnonzero(~corner)
    return np.concatenate([np.flatnonzero(corner), np.random.default_rng(seed).permutation(rest)])


def emulated_points(total: int, corners: int, budget: Optional[int]) -> dict:
    """What the certificate says about the points the targets were emulated on."""
    order = (f"the {corners:,} box corners of the exactness check first, then its other "
             f"points in a seeded random order (numpy default_rng({ORDER_SEED}).permutation)")
    return {"of": total, "order": order, "instruction_budget_per_target": budget,
            "rule": "each target emulates the points in this order until the instructions "
                    "emulated reach the budget; its `points` says how many it ran (all "
                    "when it equals `of`)"}


@dataclass(frozen=True)
class Builds:
    """The builds :func:`measure` needs, compiling in threads (:func:`started_builds`):
    the host library and, where the cross toolchain is installed, each target's image."""

    host: Future
    cross: Mapping[str, Future]


@contextlib.contextmanager
def started_builds(law_dir: Path, targets: Sequence[str] = tuple(toolchain.TARGETS)) -> Iterator[Builds]:
    """Start the compilers on the law of ``law_dir`` at once, so they run while the
    caller checks the law; on leaving, the builds are waited for and removed. A build
    that fails raises where its result is taken (in :func:`measure`)."""
    with tempfile.TemporaryDirectory(prefix="pzc-cross-") as build_dir:
        with ThreadPoolExecutor(max_workers=1 + len(targets)) as pool:
            host_dir = Path(build_dir) / "host"
            host_dir.mkdir()
            cross = {} if toolchain.cross_missing_reason() else {
                t: pool.submit(toolchain.cross_compile, law_dir, t, Path(build_dir)) for t in targets}
            yield Builds(pool.submit(toolchain.build_host, law_dir, host_dir), cross)


def target_figures(law_dir: Path, target: str, build_dir: Path, host: toolchain.HostLaw,
                   steps: Sequence[int], states: np.ndarray, host_actions: Sequence[int],
                   progress: Optional[Callable[[int], None]] = None,
                   max_instructions: Optional[int] = None,
                   build: Optional[Future] = None) -> dict:
    """Sizes and instruction counts of the law on one target (null + reason where the
    cross toolchain or the emulator is missing), and ``host_mismatches``: the points
    where the emulated decision differs from the host build's (0 when the figures
    describe the law that was checked for exactness; the first such point is named).
    ``build``: the target's image being compiled (:func:`started_builds`), else it is
    compiled here."""
    reason = toolchain.cross_missing_reason()
    if reason:
        return unmeasured(reason)
    build = build.result() if build is not None else toolchain.cross_compile(law_dir, target, build_dir)
    image, obj = build.image_sections, build.object_sections
    out = {**image.to_dict(), "flash": image.flash, "object": obj.to_dict(),
           "float_abi": build.target.float_abi, "flags": " ".join(("-O2",) + build.target.flags)}
    reason = emulate.missing_reason()
    if reason:
        return {**out, **unmeasured(reason, COUNT_KEYS + ("ram",))}
    m = emulate.measure(emulate.EmulatedLaw(build, host.header, host.scale), steps, states,
                        host_actions, progress, max_instructions)
    out.update(m.to_dict(), ram=image.data + image.bss + m.stack_worst)
    if m.mismatches:
        i = m.mismatches[0]
        out["first_mismatch"] = {"k": int(steps[i]), "x": [float(v) for v in states[i]]}
    return out


def tool_versions() -> dict:
    """The compilers and emulator the figures were measured with; null + reason if absent."""
    versions, reasons = {"gcc": toolchain.version_line(toolchain.host_compiler())}, {}
    cross = toolchain.cross_tool("gcc")
    versions["arm-none-eabi-gcc"] = toolchain.version_line(cross) if cross else None
    if cross is None:
        reasons["arm-none-eabi-gcc"] = toolchain.cross_missing_reason()
    emulator = emulate.missing_reason()
    if emulator is None:
        import unicorn

        versions["unicorn"] = unicorn.__version__
    else:
        versions["unicorn"], reasons["unicorn"] = None, emulator
    versions["python"] = platform.python_version()
    return {**versions, **({"reason": reasons} if reasons else {})}


def measure(law_dir: Path, steps: Sequence[int], states: np.ndarray,
            targets: Sequence[str] = tuple(toolchain.TARGETS),
            progress: Optional[Callable[[int], None]] = None,
            scale: Optional[Sequence[float]] = None, max_instructions: Optional[int] = None,
            builds: Optional[Builds] = None) -> dict:
    """``targets`` and ``measured_with`` of the certificate: the law of ``law_dir``
    built for the host (its decisions on the points (steps[i], states[i]) are the
    reference) and for each target; ``progress(1)`` after each emulated point (a
    progress bar over len(steps) * len(targets)); ``scale`` the q15 state scales
    (default: the law's pzc_state_scale); ``max_instructions`` the emulation budget
    per target (:func:`pzc.codegen.emulate.measure`; None: every point); ``builds``
    the builds started by :func:`started_builds` (None: compiled here, one by one)."""
    host = toolchain.HostLaw(law_dir, scale, lib=builds.host.result() if builds else None)
    try:
        actions = [host.decide(int(k), x)[0] for k, x in zip(steps, states)]
        with tempfile.TemporaryDirectory(prefix="pzc-cross-") as build_dir:
            figures = {t: target_figures(law_dir, t, Path(build_dir), host, steps, states, actions,
                                         progress, max_instructions,
                                         builds.cross.get(t) if builds else None) for t in targets}
    finally:
        host.close()
    return {"targets": figures, "measured_with": tool_versions()}


def assemble(law_part: Mapping, exactness: Optional[Mapping], measured: Mapping,
             exactness_reason: str = "") -> dict:
    """The certificate: the law's part (LAW_KEYS, then anything else it adds), the
    exactness results (or null + reason) and the measurements of :func:`measure`."""
    missing = [k for k in LAW_KEYS if k not in law_part]
    if missing:
        raise ValueError(f"the law's part of the certificate lacks {', '.join(missing)}")
    ordered = {k: law_part[k] for k in LAW_KEYS}
    ordered.update({k: v for k, v in law_part.items() if k not in ordered})
    if exactness is None:
        ordered["exactness"] = {"points": None, "reason": exactness_reason or "not checked"}
    else:
        ordered["exactness"] = dict(exactness)
    return {**ordered, "targets": dict(measured["targets"]),
            "measured_with": dict(measured["measured_with"])}


def write(out_dir: Path, certificate: Mapping) -> Path:
    """certificate.json in ``out_dir`` (written atomically)."""
    path = Path(out_dir) / CERTIFICATE
    write_text(path, json.dumps(certificate, indent=2, default=_jsonable) + "\n")
    return path


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def complete(law_dir: Path, law_certificate: Mapping, steps: Sequence[int], states: np.ndarray,
             scale: Optional[Sequence[float]] = None,
             progress: Optional[Callable[[int], None]] = None,
             max_instructions: Optional[int] = None, builds: Optional[Builds] = None) -> dict:
    """A certificate with the law's part and exactness (as `pzc codegen` writes them)
    and the measured ``targets`` and ``measured_with`` of :func:`measure` on the
    verification points, in place of whatever it had there."""
    measured = measure(law_dir, steps, states, progress=progress, scale=scale,
                       max_instructions=max_instructions, builds=builds)
    kept = {k: v for k, v in law_certificate.items() if k not in ("targets", "measured_with")}
    return {**kept, **measured}


def certify(law_dir: Path, law_part: Mapping, exactness: Optional[Mapping], steps: Sequence[int],
            states: np.ndarray, exactness_reason: str = "",
            progress: Optional[Callable[[int], None]] = None) -> dict:
    """Measure the law of ``law_dir`` on the verification points (steps[i], states[i])
    and write its certificate.json there (:func:`measure`, :func:`assemble`)."""
    cert = assemble(law_part, exactness, measure(law_dir, steps, states, progress=progress),
                    exactness_reason)
    write(law_dir, cert)
    return cert
