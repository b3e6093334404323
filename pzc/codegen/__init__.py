"""`pzc codegen`: a task family compiled to an allocation-free C law (issue 14).

:func:`generate` builds the law (:mod:`pzc.codegen.law` for circuits with fixed levels,
:mod:`pzc.codegen.law_error` for those minimising the final error,
:mod:`pzc.codegen.law_affine` for circuits with a continuous node state, with fewer
cells, then its measured reduction, when the proved-exact tables exceed --max-bytes) over the task's ``family`` box
(:mod:`pzc.codegen.family`), writes it as C (:mod:`pzc.codegen.emit_c`), builds it with
the host gcc and checks it against the exact solver (:mod:`pzc.codegen.exactness`),
measures it on the check's verification points (:mod:`pzc.codegen.certificate`: the
Cortex-M0+/M4 sections and the emulated instructions per decision, null with the reason
where arm-none-eabi-gcc or unicorn is missing), and writes pzc_law.h, pzc_law.c, main.c
and certificate.json. Everything goes to a temporary
directory beside the output first and is renamed into place at the end, so a failure
never leaves a partial output directory. `pzc codegen` is :func:`generate_for_command`
(progress bars on stderr, a missing compiler as exit 1) and prints
:meth:`GeneratedLaw.text`.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError

LAWS = ("receding", "open-loop")
DEFAULT_MAX_BYTES = 16 * 1024
#: at most this many screened candidates go through the exact steps 2-3 (LPs); more are
#: cut by the measured reduction (step 4 of pzc.codegen.law)
EXACT_LIMIT = 4000


@dataclass(frozen=True)
class GeneratedLaw:
    out_dir: Path
    certificate: dict
    seconds: dict

    @property
    def ok(self) -> bool:
        ex = self.certificate["exactness"]
        return ex["final_box_met_share"] == 1.0

    def text(self) -> str:
        """The lines `pzc codegen` prints."""
        c, ex = self.certificate, self.certificate["exactness"]
        gap = ex["worst_energy_gap"]
        return "\n".join([
            f"law of task '{c['task']}' ({c['law']}, {c['format']}) in {self.out_dir}: "
            f"{c['sequences']} sequences, {c['table_bytes']:,} bytes of tables "
            f"({'proved exact' if c['pruning']['proved_exact'] else 'reduced by sampling'})",
            f"exactness over {ex['points']:,} points: exact {ex['exact_share']:.2%} "
            f"({ex['exact_share_feasible']:.2%} of the feasible ones), worst energy gap "
            f"{'none' if gap is None else f'{gap:.3%}'}, final box met on {ex['final_box_met_share']:.2%} "
            f"of the feasible points, {ex['infeasible_points']:,} points without a feasible sequence",
            *(target_line(name, fig) for name, fig in c["targets"].items()),
            f"generation {self.seconds['generation_s']:.1f} s, check {self.seconds['check_s']:.1f} s, "
            f"measurement {self.seconds['measure_s']:.1f} s"])


def _size_error(law, table_bytes: int, max_bytes: int, smaller_formats: tuple = (),
                receding: bool = False) -> PzcError:
    """E-law-size; the help names only what can make this law smaller: a narrower box, the
    smaller number formats this kind of law has, the open-loop law, a larger limit."""
    ways = ["narrow the `family` box"]
    if smaller_formats:
        ways.append("use --format " + " or ".join(smaller_formats))
    if receding:
        ways.append("--law open-loop")
    return PzcError(Diagnostic(
        Code.LAW_SIZE, f"the law of task '{law.task}' needs {table_bytes:,} bytes of tables "
        f"({law.sequences} sequences), over --max-bytes {max_bytes:,}",
        expected=f"tables of at most {max_bytes:,} bytes",
        help=", ".join(ways) + ", or raise --max-bytes"))


def generate(spec, task: Optional[str], out_dir, law: str = "receding", fmt: str = "double",
             max_bytes: int = DEFAULT_MAX_BYTES, points: Optional[int] = None,
             progress: Optional[Callable[[str, int, int], None]] = None) -> GeneratedLaw:
    """Build, emit, compile and check the law of ``task``; returns what was written."""
    import pzc.pipeline as api
    from pzc.codegen import certificate, emit_c, exactness
    from pzc.codegen.family import state_box
    from pzc.codegen.law import build_law
    from pzc.codegen.law_affine import build_affine_law, fitted

    if law not in LAWS or fmt not in emit_c.FORMATS:
        raise PzcError(Diagnostic(Code.ARGUMENT, f"unknown law {law!r} or format {fmt!r}",
                                  expected=f"--law {'|'.join(LAWS)}, --format {'|'.join(emit_c.FORMATS)}"))
    spec = spec if hasattr(spec, "tasks") else api.load(spec)
    t = api.pick_task(spec, task)
    if t.sensing is not None:  # thesis chapter IV: the update law (pzc.codegen.update_check)
        from pzc.codegen.update_check import generate_update_law

        return generate_update_law(spec, t, out_dir, law, fmt, max_bytes, points, progress)
    switched = api.switched_task(spec, t)
    box = state_box(t, switched)
    exactness.find_gcc()  # before the work: a missing compiler is said at once
    t0 = time.perf_counter()
    on_step = (lambda i, n: progress("law", i, n)) if progress else None
    if on_step:  # the bar from the start (the first step is the longest)
        on_step(0, switched.steps)
    run = exactness.check if box.levels else exactness.check_affine
    if box.levels and switched.objective == "error":  # the least-error law (pzc.codegen.law_error)
        from pzc.codegen import emit_error, error_check, law_error

        built = law_error.build_error_law(switched, box, law, fmt, progress=on_step)
        files = emit_error.emit_error(built, fmt, Path(spec.file).name)  # whole tables scanned
        for cells in law_error.GRID_CELLS:  # the finest search grids that fit
            if files.table_bytes > max_bytes:
                break
            gridded = law_error.with_buckets(built, cells)
            more = emit_error.emit_error(gridded, fmt, Path(spec.file).name)
            if more.table_bytes <= max_bytes:
                built, files = gridded, more
                break
        run = error_check.check
    elif box.levels:  # thesis Case 1: fixed levels
        built = build_law(switched, box, law, fmt, max_candidates=EXACT_LIMIT, progress=on_step)
        files = emit_c.emit(built, fmt, Path(spec.file).name)
    else:  # Case 2: a continuous node state
        refuse_margin(t, switched)
        on_cells = (lambda i, n: progress("cells", i, n)) if progress else None
        built = build_affine_law(switched, box, law, fmt, max_candidates=EXACT_LIMIT, progress=on_step,
                                 cells_progress=on_cells)
        built = fitted(built, lambda b: emit_c.emit_affine(b, fmt, Path(spec.file).name).table_bytes,
                       max_bytes, on_cells,
                       reduce_progress=(lambda i, n: progress("reduce", i, n)) if progress else None)
        files = emit_c.emit_affine(built, fmt, Path(spec.file).name)
    t1 = time.perf_counter()
    if files.table_bytes > max_bytes:
        q15 = box.levels and switched.objective != "error"  # the kinds of law q15 is made for
        smaller = emit_c.FORMATS[emit_c.FORMATS.index(fmt) + 1:len(emit_c.FORMATS) - (not q15)]
        raise _size_error(built, files.table_bytes, max_bytes, smaller, law == "receding")
    with staged_dir(out_dir, files) as tmp, certificate.started_builds(tmp) as builds:
        with tempfile.TemporaryDirectory() as build:
            lib = exactness.build_shared(tmp, Path(build) / "libpzc_law.so")
            result = run(switched, built, lib, fmt, points or exactness.MIN_POINTS,
                         progress=(lambda i, n: progress("check", i, n)) if progress else None)
        t2 = time.perf_counter()
        part = law_certificate(spec.file, built, fmt, files.table_bytes, result)
        if box.levels:  # the family box (the tube's first step) and the tube of every step
            part["box"] = box_json(built, box)
            part["tube"] = built.tube_json()
        cert = measured_certificate(tmp, part, result, progress, builds)
        certificate.write(tmp, cert)
    seconds = {"generation_s": t1 - t0, "check_s": t2 - t1, "measure_s": time.perf_counter() - t2}
    return GeneratedLaw(out_dir, cert, seconds)


def refuse_margin(t, switched) -> None:
    """The Case-2 law serves its family box at every step (no tube): a `margin` there is
    refused at its position rather than ignored."""
    margins = t.family.margins if t.family is not None else ()
    if margins:
        raise PzcError(Diagnostic(
            Code.UNSUPPORTED, f"task '{t.name}' has a circuit with a continuous state: its on-board law "
            "serves the family box at every step, without a tube to widen", margins[0].span,
            expected="a `family` without `margin` on a circuit with modes",
            help="remove the `margin` item, or bound the states of every step in the family box"))


def measured_certificate(law_dir: Path, law_part: dict, exact, progress=None, builds=None) -> dict:
    """The certificate with the targets measured on the exactness check's points, in
    :func:`pzc.codegen.certificate.emulation_order` within its EMULATION_BUDGET;
    ``builds``: the compilers started on the law while it was checked
    (:func:`pzc.codegen.certificate.started_builds`)."""
    from pzc.codegen import certificate, toolchain

    order = certificate.emulation_order(exact.corner)
    total = len(order) * len(toolchain.TARGETS)
    done = [0]
    if progress:
        progress("measure", 0, total)

    def on_point(n: int) -> None:
        done[0] += n
        if done[0] % 200 == 0:
            progress("measure", done[0], total)

    part = {**law_part, "emulated_points": certificate.emulated_points(
        len(order), int(exact.corner.sum()), certificate.EMULATION_BUDGET)}
    cert = certificate.complete(law_dir, part, exact.steps[order], exact.states[order],
                                scale=law_part.get("state_scale"),
                                progress=on_point if progress else None,
                                max_instructions=certificate.EMULATION_BUDGET, builds=builds)
    if progress and done[0]:
        progress("measure", total, total)
    return cert


def generate_for_command(spec, task: Optional[str], out_dir, law: str, fmt: str, max_bytes: int) -> GeneratedLaw:
    """`pzc codegen`: :func:`generate` with a bar per stage on stderr when it is a terminal
    (:func:`pzc.util.progress.stage_bars`; nothing when piped). A
    missing host compiler is :class:`~pzc.diagnostics.Unanswered` (exit 1): the input is
    good, this machine cannot build and check the law."""
    from pzc.codegen.exactness import ToolchainMissing
    from pzc.diagnostics import Unanswered
    from pzc.util.progress import stage_bars

    try:
        with stage_bars() as progress:
            return generate(spec, task, out_dir, law, fmt, max_bytes, progress=progress)
    except ToolchainMissing as exc:
        raise Unanswered(str(exc)) from None


@contextlib.contextmanager
def staged_dir(out_dir, files):
    """A temporary directory beside ``out_dir`` holding the law's three C files; when the
    body finishes it replaces ``out_dir`` (:func:`_replace_dir`), on any failure it is
    removed, so `pzc codegen` never leaves a partial output directory."""
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    if not parent.is_dir():
        raise PzcError(Diagnostic(Code.IO, f"cannot write {out_dir}: {parent} is not a directory",
                                  expected="--out in an existing directory"))
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        for name, text in (("pzc_law.h", files.header), ("pzc_law.c", files.source), ("main.c", files.main)):
            (tmp / name).write_text(text)
        yield tmp
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _replace_dir(new: Path, target: Path) -> None:
    """Rename ``new`` to ``target``; an existing target is moved aside first and removed
    after, so the target is whole at every moment it exists."""
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.resolve().parent))
        os.replace(target, old / "x")
        os.replace(new, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(new, target)


def law_certificate(spec_file: str, law, fmt: str, table_bytes: int, exact) -> dict:
    """The law's part of certificate.json (docs/onboard.md) and its exactness; the
    targets and tool versions are added by :func:`measured_certificate`. A q15 law
    carries ``state_scale``, the box's per-entry scales its state is encoded with
    (x_phys = x * scale / 32768): its pzc_state_scale is int16 and holds 1s."""
    from pzc.codegen.emit_c import q15_state_scale, with_entry_scales

    box = law.box
    cert = {"spec": str(spec_file), "task": law.task, "law": law.kind, "format": fmt,
            "state": list(law.state_names), "box": box_json(law, box)}
    if fmt == "q15":
        from pzc.codegen.q15 import certificate_part

        scales = q15_state_scale(box.lo, box.hi)
        cert["state_scale"] = [float(v) for v in with_entry_scales(law, scales)]
        cert["q15"] = certificate_part(law, scales)
    return {**cert, "actions": list(law.actions), "sequences": law.sequences,
            "table_bytes": table_bytes,
            "pruning": {"screened": law.stats["relevant"], "stored": law.stats["stored"],
                        "proved_exact": law.exact},
            "exactness": exact.to_json()}


def box_json(law, box) -> dict:
    """certificate.json ``box``: each entry of ``box``'s range, then the charge limit's
    entries' (pzc.codegen.charges: charges.left over the values the law serves)."""
    out = {n: [float(a), float(b)] for n, a, b in zip(box.names, box.lo, box.hi)}
    return {**out, **(law.charges.box_json() if law.charges else {})}


def target_line(name: str, fig: dict) -> str:
    """One target's measured figures, or why they are missing."""
    if fig.get("text") is None:
        return f"{name}: not measured ({fig['reason']})"
    line = f"{name}: flash {fig['flash']:,} B"
    if fig.get("instructions_worst") is None:
        return f"{line}; instructions not measured ({fig['reason']})"
    return (f"{line}, RAM {fig['ram']:,} B, instructions per decision worst "
            f"{fig['instructions_worst']:,} / mean {fig['instructions_mean']:,.0f} over "
            f"{fig['points']:,} emulated points")
