"""`pzc codegen` for a sensor-scheduling task: the chapter-IV update law, checked and measured.

:func:`generate_update_law` runs `pzc schedule`'s three steps (pzc.analysis.sensing:
step 1's sequence, the measurement and update times, the exact Monte Carlo), builds the
law (:mod:`pzc.codegen.update_law`), writes it as C (:mod:`pzc.codegen.update_c`), builds
it with the host gcc and checks it in two ways, then measures it on the Cortex-M0+/M4 as
every law is measured (:func:`pzc.codegen.measured_certificate`):

- **decisions**: at points of each update step the C law's sequence (host build, ctypes)
  against the exact optimum of eq 4.7 over all 2^m sequences (the schedule's re-solver,
  :class:`pzc.analysis.sensing_solve.Resolver`, cross-checked by evaluating every
  sequence): the box corners of the check are the ends of the proved region's axes and
  its centre; then uniform points of the proved region (where the law must be exact) and
  draws from the estimate's distribution (where it is exact unless the optimum is one of
  the sequences left out);
- **the Monte Carlo**: the loop of `pzc schedule` (pzc.analysis.sensing.onoff) on the same
  random draws with the C law making every update; its mean weighted final error against
  the exact one, with the standard error of each and of the paired difference.

Everything goes to a temporary directory beside the output and is renamed into place at
the end (pzc.codegen.staged_dir), so a failure leaves no partial directory.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from pzc.codegen import GeneratedLaw, target_line
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError

#: relative tolerance of "the same error" (ties between sequences are exact decisions)
SAME = 1e-9


@dataclass(frozen=True)
class UpdateExactness:
    """The decision check; ``steps``/``states``/``corner`` are the points, as
    :class:`pzc.codegen.exactness.Exactness` gives them to the measurement."""

    points: int
    region_points: int
    region_exact: int
    region_within_rounding: int  # gap at most the bound on the C format's rounding of the scores
    distribution_points: int
    distribution_exact: int
    worst_gap: float  # (rad/s)²-like units of the weighted error: e_C - e*
    worst_relative_gap: float
    resolver_agrees: int  # points where the schedule's re-solver and the enumeration agree
    steps: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros(0, int))
    states: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros((0, 0)))
    corner: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros(0, bool))

    @property
    def exact_share(self) -> float:
        return (self.region_exact + self.distribution_exact) / self.points

    def to_json(self) -> dict:
        return {"points": self.points, "exact_share": self.exact_share,
                "proved_region": {"points": self.region_points, "exact": self.region_exact,
                                  "exact_share": self.region_exact / max(self.region_points, 1),
                                  "within_rounding": self.region_within_rounding},
                "estimate_distribution": {"points": self.distribution_points,
                                          "exact": self.distribution_exact,
                                          "exact_share": self.distribution_exact / max(self.distribution_points, 1)},
                "worst_error_gap": self.worst_gap, "worst_relative_error_gap": self.worst_relative_gap,
                "reference": "the least estimated final error (eq 4.7) over all 2^m sequences: the "
                             "schedule's re-solver, checked by evaluating every sequence",
                "resolver_agrees_with_enumeration": {"points": self.points, "agreed": self.resolver_agrees}}


def _ball(rng, count: int, d: int, radius: float) -> np.ndarray:
    """``count`` points uniform in the d-ball of ``radius``."""
    g = rng.standard_normal((count, d))
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    return g * radius * rng.uniform(0, 1, (count, 1)) ** (1.0 / d)


def check_points(law, total: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(steps, states, corner, in_region): per update step the centre and the ends of the
    region's axes (the corners) and uniform points of the proved region (radius at most
    RADIUS), ``in_region``; then as many draws of the estimate's distribution (some
    outside the region); ``total`` at least in all."""
    from pzc.codegen.update_law import RADIUS

    steps, states, corner, region = [], [], [], []
    per = math.ceil(total / len(law.tables))
    for t in law.tables:
        d = t.axes.shape[1]
        r = min(t.radius, RADIUS)
        ends = np.vstack([np.zeros((1, d)), r * np.eye(d), -r * np.eye(d)])
        rest = max(per - len(ends), 2)
        inside = _ball(rng, rest // 2, d, r)
        drawn = rng.standard_normal((rest - rest // 2, d))
        ts = np.vstack([ends, inside, drawn])
        steps.append(np.full(len(ts), t.step))
        states.append(t.centre + ts @ t.axes.T)
        corner.append(np.arange(len(ts)) < len(ends))
        region.append(np.arange(len(ts)) < len(ends) + len(inside))
    return (np.concatenate(steps), np.vstack(states), np.concatenate(corner), np.concatenate(region))


def every_error(plant, m: int, X: np.ndarray) -> np.ndarray:
    """(P, 2^m) estimated final error of every sequence at every point, in state
    coordinates (ReSolveProblem.errors' formula, all sequences at once)."""
    from pzc.analysis.sensing_solve.problem import ReSolveProblem, decode

    prob = ReSolveProblem.create(plant.A, plant.B, plant.u_on, plant.W, m, plant.x_d)
    reach = decode(np.arange(1 << m), m).astype(float) @ prob.G.T  # (2^m, n)
    out = np.empty((len(X), 1 << m))
    for s in range(0, len(X), 256):
        dev = (X[s:s + 256] @ prob.Am.T - plant.x_d)[:, None, :] + reach[None, :, :]
        out[s:s + 256] = np.einsum("pui,ij,puj->pu", dev, plant.W, dev)
    return out


def check(law, host, points: int, seed: int = 1, progress=None) -> UpdateExactness:
    """The decision check of the module docstring, with the host build ``host``
    (:class:`pzc.codegen.toolchain.HostLaw`)."""
    from pzc.analysis.sensing_solve import Resolver

    rng = np.random.default_rng(seed)
    steps, states, corner, region = check_points(law, points, rng)
    plant = law.plant
    exact = np.zeros(len(steps), bool)
    rounded = np.zeros(len(steps), bool)
    eps = 2.0 ** -24 if host.header.real == "float" else 2.0 ** -53
    gap = rel = 0.0
    agrees = 0
    for n, t in enumerate(law.tables):
        at = np.flatnonzero(steps == t.step)
        m = plant.N - t.step
        X = states[at]
        errors = every_error(plant, m, X)
        best = errors.min(axis=1)
        res = Resolver(plant.A, plant.B, plant.u_on, plant.W, m, plant.x_d, samples_hint=len(X)).solve(X)
        agrees += int(np.sum(np.abs(res.errors - best) <= SAME * (1 + best)))
        codes = np.array([_code(law.bits(host.decide(t.step, x)[1])) for x in X])
        e_law = errors[np.arange(len(X)), codes]
        exact[at] = e_law <= best + SAME * (1 + best)
        # the C scores carry at most (n + 3) roundings of magnitude |e(μ)| + |g|·|δ| each
        mag = np.max(np.abs(t.offset)[None, :] + np.abs(X - t.centre) @ np.abs(t.slope).T, axis=1)
        rounded[at] = e_law <= best + SAME * (1 + best) + 2 * (X.shape[1] + 3) * eps * mag
        gap = max(gap, float(np.max(e_law - best)))
        rel = max(rel, float(np.max((e_law - best) / np.maximum(best, 1e-300))))
        if progress:
            progress(n + 1, len(law.tables))
    return UpdateExactness(len(steps), int(region.sum()), int(exact[region].sum()),
                           int(rounded[region].sum()), int((~region).sum()),
                           int(exact[~region].sum()), gap, rel, agrees, steps, states, corner)


def _code(bits: np.ndarray) -> int:
    return int(np.sum(np.asarray(bits, np.int64) << np.arange(len(bits), dtype=np.int64)))


class LawResolver:
    """The C law as the Monte Carlo's re-solver of one update step (the interface of
    :class:`pzc.analysis.sensing_solve.Resolver`): each sample's estimate goes through
    pzc_law_decide; the error reported is that of the sequence it chose."""

    method = "pzc_law_decide (host gcc build, ctypes)"

    def __init__(self, law, host, step: int):
        from pzc.analysis.sensing_solve.problem import ReSolveProblem

        p = law.plant
        self.law, self.host, self.step = law, host, step
        self.problem = ReSolveProblem.create(p.A, p.B, p.u_on, p.W, p.N - step, p.x_d)

    def solve(self, xhat, prev=0, workers: int = 1):
        from pzc.analysis.sensing_solve import Resolution

        xhat = np.atleast_2d(np.asarray(xhat, float))
        seqs = np.array([self.law.bits(self.host.decide(self.step, x)[1]) for x in xhat], np.uint8)
        return Resolution(seqs, self.problem.errors(xhat, seqs), self.method)


def law_monte_carlo(found, law, host) -> dict:
    """`pzc schedule`'s Monte Carlo (same plant, times, draws) with the C law updating,
    against the exact one ``found.monte_carlo``."""
    from pzc.analysis.sensing.onoff import onoff_closed_loop

    exact = found.monte_carlo
    run = onoff_closed_loop(found.plant, found.times, found.nominal, found.samples, rng=found.seed,
                            update_times=found.update_times,
                            resolver_for=lambda T, _samples: LawResolver(law, host, T))
    diff = run.weighted - exact.weighted
    same = np.all(run.sequences == exact.sequences, axis=1)
    se_diff = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0
    return {"samples": found.samples, "seed": found.seed,
            "measurement_times": list(found.times), "update_times": list(found.update_times),
            "exact_mean": exact.mean, "exact_standard_error": exact.standard_error,
            "law_mean": run.mean, "law_standard_error": run.standard_error,
            "difference": run.mean - exact.mean, "difference_standard_error": se_diff,
            "within_one_standard_error": bool(abs(run.mean - exact.mean) <= exact.standard_error),
            "samples_with_the_exact_sequence": int(same.sum())}


def law_part(spec_file: str, law, fmt: str, table_bytes: int, exact: UpdateExactness, mc: dict) -> dict:
    """The law's part of certificate.json (docs/onboard.md, "The chapter-IV update law")."""
    from pzc.codegen.update_law import RADIUS

    lo = np.min([t.centre - RADIUS * np.sqrt(np.sum(t.axes ** 2, axis=1)) for t in law.tables], axis=0)
    hi = np.max([t.centre + RADIUS * np.sqrt(np.sum(t.axes ** 2, axis=1)) for t in law.tables], axis=0)
    return {"spec": str(spec_file), "task": law.task, "law": law.kind, "format": fmt,
            "state": list(law.state), "box": {n: [float(a), float(b)] for n, a, b in zip(law.state, lo, hi)},
            "actions": list(law.actions), "sequences": law.sequences, "table_bytes": table_bytes,
            "nominal": [law.actions[int(m)] for m in law.nominal],
            "updates": [t.region_json() for t in law.tables],
            "pruning": {"stored": law.sequences, "of": int(sum(t.candidates for t in law.tables)),
                        "proved_exact": all(np.isinf(t.radius) for t in law.tables)},
            "exactness": exact.to_json(), "monte_carlo": mc}


def _refused(t, exc) -> PzcError:
    from pzc.codegen.law import LawRefused

    return LawRefused(Diagnostic(Code.REFUSED, f"schedule of task '{t.name}': {exc}",
                                 t.spans.get("sensor", t.span), expected="a task `pzc schedule` answers"))


def generate_update_law(spec, t, out_dir, law_kind: str = "receding", fmt: str = "double",
                        max_bytes: Optional[int] = None, points: Optional[int] = None,
                        progress=None):
    """`pzc codegen` of the sensing task ``t`` (see the module docstring)."""
    from pzc.analysis.sensing.milp_resolve import ResolveFailed
    from pzc.analysis.sensing.schedule_task import schedule
    from pzc.analysis.sensing.step_one import StepOneFailed
    from pzc.analysis.sensing_solve import HorizonTooLong, TableTooLarge
    from pzc.codegen import (DEFAULT_MAX_BYTES, _size_error, staged_dir, certificate, exactness,
                             measured_certificate, toolchain)
    from pzc.codegen.update_c import FORMATS, emit_update
    from pzc.codegen.update_law import build_update_law, require_update

    if law_kind != "receding":
        raise PzcError(Diagnostic(Code.ARGUMENT, f"task '{t.name}' is a sensor-scheduling task: its law "
                                  f"is the chapter-IV update law, which has no --law {law_kind}",
                                  expected="no --law (the update law decides at the update steps)"))
    if fmt not in FORMATS:
        raise PzcError(Diagnostic(Code.ARGUMENT, f"the update law of task '{t.name}' is generated in "
                                  f"{' or '.join(FORMATS)}, not --format {fmt}",
                                  expected=f"--format {'|'.join(FORMATS)}"))
    require_update(t)
    exactness.find_gcc()
    t0 = time.perf_counter()
    try:
        found, _ = schedule(spec, t.name)
    except (StepOneFailed, ResolveFailed, HorizonTooLong, TableTooLarge) as exc:
        raise _refused(t, exc) from None
    built = build_update_law(found, t, found.level_task,
                             progress=(lambda i, n: progress("law", i, n)) if progress else None)
    files = emit_update(built, fmt, Path(spec.file).name)
    t1 = time.perf_counter()
    max_bytes = DEFAULT_MAX_BYTES if max_bytes is None else max_bytes
    if files.table_bytes > max_bytes:
        raise _size_error(built, files.table_bytes, max_bytes, ("float32",) if fmt == "double" else ())
    with staged_dir(out_dir, files) as tmp, certificate.started_builds(tmp) as builds:
        with tempfile.TemporaryDirectory() as build:
            exactness.build_shared(tmp, Path(build) / "libpzc_law.so")  # -Werror, and main.c builds
        host = toolchain.HostLaw(tmp)
        try:
            result = check(built, host, points or exactness.MIN_POINTS,
                           progress=(lambda i, n: progress("check", i, n)) if progress else None)
            mc = law_monte_carlo(found, built, host)
        finally:
            host.close()
        t2 = time.perf_counter()
        cert = measured_certificate(tmp, law_part(spec.file, built, fmt, files.table_bytes, result, mc),
                                    result, progress, builds)
        certificate.write(tmp, cert)
    seconds = {"generation_s": t1 - t0, "check_s": t2 - t1, "measure_s": time.perf_counter() - t2}
    return GeneratedUpdateLaw(out_dir, cert, seconds)


class GeneratedUpdateLaw(GeneratedLaw):
    """What `pzc codegen` wrote for a sensing task: ok when the C law is exact on every
    point of the proved regions (up to its number format's rounding of the scores) and
    its Monte Carlo mean is within one standard error of the exact one."""

    @property
    def ok(self) -> bool:
        c = self.certificate
        region = c["exactness"]["proved_region"]
        return region["within_rounding"] == region["points"] and c["monte_carlo"]["within_one_standard_error"]

    def text(self) -> str:
        c, ex, mc = self.certificate, self.certificate["exactness"], self.certificate["monte_carlo"]
        ups = "; ".join(f"step {u['step']}: {u['stored']} of {u['candidates']}, {u['exact']}"
                        for u in c["updates"])
        return "\n".join([
            f"update law of task '{c['task']}' (thesis chapter IV, {c['format']}) in {self.out_dir}: "
            f"{c['sequences']} sequences, {c['table_bytes']:,} bytes of tables ({ups})",
            f"decisions over {ex['points']:,} points: exact on {ex['proved_region']['exact_share']:.2%} "
            f"of the proved region's ({ex['proved_region']['within_rounding']:,} of "
            f"{ex['proved_region']['points']:,} within the format's rounding) and "
            f"{ex['estimate_distribution']['exact_share']:.2%} of the estimate's draws; worst error "
            f"gap {ex['worst_error_gap']:.3g}",
            f"Monte Carlo ({mc['samples']:,} samples, seed {mc['seed']}): law {mc['law_mean']:.6g} "
            f"± {mc['law_standard_error']:.3g}, exact {mc['exact_mean']:.6g} ± "
            f"{mc['exact_standard_error']:.3g}: difference {mc['difference']:.3g} "
            f"({'within' if mc['within_one_standard_error'] else 'NOT within'} one standard error); "
            f"{mc['samples_with_the_exact_sequence']:,} samples applied the exact sequence",
            *(target_line(name, fig) for name, fig in c["targets"].items()),
            f"generation {self.seconds['generation_s']:.1f} s, check {self.seconds['check_s']:.1f} s, "
            f"measurement {self.seconds['measure_s']:.1f} s"])
