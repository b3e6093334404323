"""The fuzz runner: seeded specs through pzc in worker processes (docs/reliability.md).

    python -m fuzz.run --count 10000 --seed 1 --workers 2            # the long run
    python -m fuzz.run --count 1000 --seed 7 --out /tmp/fuzz-7        # a medium run
    python -m fuzz.run --replay /tmp/fuzz-7/failures/traceback/7-123.pzs   # one input, verbose

Each worker is a forked process with an address-space limit (RLIMIT_AS); the parent gives
it one input at a time and kills it when the input runs over its CPU-time budget (or, as a
safety net against sleeps and deadlocks, four times that on the wall clock). So a hang,
a memory blow-up (MemoryError, or the process killed) and an interpreter crash (a signal
such as SIGSEGV, with the Python stack faulthandler wrote) each get their class instead of
stopping the run. Failing inputs are saved with their seed and index under ``OUT/failures``.
Exit status: 0 when no input failed, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import re
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path

from fuzz.check import CLASSES, Budget, Outcome, run_input
from fuzz.mutate import FuzzInput, argument_cases, mutated

CRASH_SIGNALS = {signal.SIGSEGV, signal.SIGBUS, signal.SIGABRT, signal.SIGFPE, signal.SIGILL}


def generate(seed: int, count: int, grammar_share: float, arguments: bool = True) -> list[FuzzInput]:
    """The argument cases, then ``count`` inputs: mutated examples and a share drawn from
    the grammar."""
    n_grammar = round(count * grammar_share)
    inputs = (argument_cases(seed) if arguments else []) + [mutated(seed, i) for i in range(count - n_grammar)]
    if n_grammar:
        from fuzz.grammar import grammar_texts

        texts = grammar_texts(seed, n_grammar)
        start = len(inputs)
        inputs += [FuzzInput(seed, start + j, "grammar", t.encode("utf-8", "surrogatepass"))
                   for j, t in enumerate(texts)]
    return inputs


def _serve(conn, workdir: Path, budget: Budget, memory_bytes: int) -> None:
    """A worker: bounded memory, C-level output silenced, faulthandler on; one input per message."""
    import faulthandler
    import resource

    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    fault_log = open(workdir / "fault.log", "w")  # noqa: SIM115 - lives as long as the worker
    os.dup2(fault_log.fileno(), 2)
    faulthandler.enable(fault_log)
    while True:
        item = conn.recv()
        if item is None:
            return
        index, data, argv = item
        try:
            outcome = run_input(data, workdir / "input.pzs", budget, index, argv)
        except MemoryError:
            outcome = Outcome("memory", "MemoryError: over the address-space limit (RLIMIT_AS)")
        conn.send(outcome)


@dataclass
class Worker:
    process: multiprocessing.Process
    conn: object
    workdir: Path
    item: FuzzInput | None = None
    started: float = 0.0
    cpu_started: float = 0.0


#: the wall clock that stops an input whose CPU time stays under its budget (a sleep or a
#: deadlock), as a multiple of the CPU budget
WALL_SAFETY_FACTOR = 4.0


def cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system, with waited-for children) of a process, from /proc; None
    where /proc is missing. The hang criterion is CPU time, so that a busy machine does
    not turn a slow input into a "hang"."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    utime, stime, cutime, cstime = (int(fields[k]) for k in (11, 12, 13, 14))
    return (utime + stime + cutime + cstime) / os.sysconf("SC_CLK_TCK")


class Pool:
    """Worker processes, each restarted after a hang or a crash."""

    def __init__(self, n: int, out: Path, budget: Budget, memory_bytes: int):
        self.context = multiprocessing.get_context("fork")  # forks share the imported pzc
        self.out, self.budget, self.memory = out, budget, memory_bytes
        self.workers = [self._start(k) for k in range(n)]

    def _start(self, k: int) -> Worker:
        workdir = self.out / "work" / f"w{k}"
        workdir.mkdir(parents=True, exist_ok=True)
        mine, theirs = self.context.Pipe()
        proc = self.context.Process(target=_serve, args=(theirs, workdir, self.budget, self.memory),
                                    daemon=True)
        proc.start()
        theirs.close()
        return Worker(proc, mine, workdir)

    def restart(self, k: int) -> None:
        old = self.workers[k]
        if old.process.is_alive():
            old.process.kill()
        old.process.join()
        old.conn.close()
        self.workers[k] = self._start(k)

    def close(self) -> None:
        for w in self.workers:
            if w.process.is_alive():
                w.conn.send(None)
            w.process.join(timeout=5)
            if w.process.is_alive():
                w.process.kill()


def _death(worker: Worker) -> Outcome:
    """What a worker's unexpected end means: a crash signal, or the kernel's OOM kill."""
    code = worker.process.exitcode
    fault = (worker.workdir / "fault.log").read_text(errors="replace")
    stack = " | ".join(ln.strip() for ln in fault.splitlines() if 'File "' in ln)[:600]
    if code is not None and code < 0 and -code in CRASH_SIGNALS:
        return Outcome("segfault", f"worker died of {signal.Signals(-code).name}: {stack}")
    return Outcome("memory", f"worker ended with exit code {code} (killed: out of memory?) {stack}")


def run(inputs: list[FuzzInput], pool: Pool, time_budget: float, on_result) -> None:
    """Feed every input to the pool; ``on_result(item, outcome)`` for each, in completion order."""
    pending = list(reversed(inputs))
    while pending or any(w.item for w in pool.workers):
        for w in pool.workers:
            if w.item is None and pending:
                w.item, w.started = pending.pop(), time.monotonic()
                w.cpu_started = cpu_seconds(w.process.pid) or 0.0
                w.conn.send((w.item.index, w.item.data, w.item.argv))
        busy = [w for w in pool.workers if w.item]
        ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=0.5)
        for k, w in enumerate(list(pool.workers)):
            outcome = _poll(w, ready, time_budget) if w.item else None
            if outcome is None:
                continue
            item, w.item = w.item, None
            if outcome.klass == "hang" or not w.process.is_alive():
                pool.restart(k)
            on_result(item, outcome)


def _poll(w: Worker, ready: list, time_budget: float) -> Outcome | None:
    """The busy worker's outcome if it has one: its answer, its death, or a hang."""
    if w.conn in ready:
        try:
            return w.conn.recv()
        except (EOFError, OSError):
            w.process.join()
            return _death(w)
    if w.process.sentinel in ready:
        w.process.join()
        return _death(w)
    cpu = cpu_seconds(w.process.pid)
    if cpu is not None and cpu - w.cpu_started > time_budget:
        return Outcome("hang", f"over the CPU-time budget of {time_budget:g} s")
    wall = time.monotonic() - w.started
    if wall > (time_budget if cpu is None else WALL_SAFETY_FACTOR * time_budget):
        return Outcome("hang", f"over the wall-clock limit of {wall:.0f} s"
                       + ("" if cpu is None else f" with {cpu - w.cpu_started:.1f} s of CPU"))
    return None


def save_failure(out: Path, item: FuzzInput, outcome: Outcome) -> Path:
    folder = out / "failures" / outcome.klass
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{item.seed}-{item.index}.pzs"
    path.write_bytes(item.data)
    path.with_suffix(".txt").write_text(
        f"seed {item.seed} index {item.index}\norigin {item.origin}\nclass {outcome.klass}\n"
        + (f"command: pzc {' '.join(item.argv)}\n" if item.argv else "") +
        f"{outcome.detail}\ncommands: {outcome.commands}\n"
        f"reproduce: python -m fuzz.run --replay {path}\n", encoding="utf-8")
    return path


def signature(outcome: Outcome, origin: str) -> str:
    """A failure's kind for grouping: the exception and where it was raised, the diagnostic
    code of an unpositioned one, or for a hang or crash the mutation operators."""
    what, _, detail = outcome.detail.partition(": ")
    if outcome.klass in ("traceback", "guard"):
        where = detail.rsplit(" at ", 1)[-1] if " at " in detail else ""
        exc = re.search(r"internal error: (\w+)", detail) if outcome.klass == "guard" else None
        return f"{outcome.klass}: {exc.group(1) if exc else detail.split(':', 1)[0]} {where}".strip()
    if outcome.klass == "unpositioned":
        return f"unpositioned: {what} {detail.split(']', 1)[0]}]"
    return f"{outcome.klass}: {origin.split(':')[0]} {origin.split(':')[-1]}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fuzz.run", description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=1000, help="inputs to generate (default 1000)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--time-budget", type=float, default=30.0,
                   help="CPU seconds per input (default 30; the wall clock stops an input at "
                   f"{WALL_SAFETY_FACTOR:g}x that)")
    p.add_argument("--memory", type=float, default=4.0, help="GiB of address space per worker (default 4)")
    p.add_argument("--grammar-share", type=float, default=0.2,
                   help="share of inputs drawn from the grammar (default 0.2)")
    p.add_argument("--solve-share", type=float, default=Budget.solve_share,
                   help="share of clean inputs that get a full solve (default %(default)s)")
    p.add_argument("--out", type=Path, default=None, help="results folder (default fuzz-out/seed-N)")
    p.add_argument("--no-arguments", action="store_true",
                   help="leave out the fixed command-line cases (run first by default)")
    p.add_argument("--replay", type=Path, help="run one saved input in-process and print its outcome")
    args = p.parse_args(argv)
    budget = Budget(solve_share=args.solve_share, seed=args.seed)
    if args.replay:
        return _replay(args.replay, budget)
    out = args.out or Path("fuzz-out") / f"seed-{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    inputs = generate(args.seed, args.count, args.grammar_share, not args.no_arguments)
    import pzc.pipeline  # noqa: F401 - imported once here, shared by the forked workers
    import pzc.cli  # noqa: F401

    counts, kinds, failures = Counter(), Counter(), []

    def on_result(item: FuzzInput, outcome: Outcome) -> None:
        counts[outcome.klass] += 1
        if outcome.failed:
            kinds[signature(outcome, item.origin)] += 1
            failures.append({"index": item.index, "origin": item.origin, "class": outcome.klass,
                             "detail": outcome.detail, "file": str(save_failure(out, item, outcome))})
        done = sum(counts.values())
        if done % 100 == 0 or done == len(inputs):
            print(f"[{done}/{len(inputs)} {time.monotonic() - t0:.0f} s] "
                  + " ".join(f"{k}={counts[k]}" for k in CLASSES if counts[k]), file=sys.stderr, flush=True)

    pool = Pool(args.workers, out, budget, int(args.memory * 2**30))
    try:
        run(inputs, pool, args.time_budget, on_result)
    finally:
        pool.close()
    elapsed = time.monotonic() - t0
    summary = {"seed": args.seed, "count": len(inputs), "workers": args.workers,
               "time_budget_s": args.time_budget, "memory_GiB": args.memory, "elapsed_s": round(elapsed, 1),
               "counts": {k: counts[k] for k in CLASSES}, "failure_kinds": dict(kinds.most_common()),
               "failures": failures}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(f"{len(inputs)} inputs, seed {args.seed}, {elapsed:.0f} s: "
          + ", ".join(f"{k} {counts[k]}" for k in CLASSES))
    for kind, n in kinds.most_common():
        print(f"  {n:5d}  {kind}")
    print(f"failing inputs in {out / 'failures'}; summary in {out / 'summary.json'}")
    return 1 if failures else 0


def _replay(path: Path, budget: Budget) -> int:
    """One saved input, in this process, with the budget that found it; prints the outcome."""
    import tempfile

    budget = Budget(tasks=10**6, solve_share=1.0, time_limit=budget.time_limit, seed=budget.seed)
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_input(path.read_bytes(), Path(tmp) / path.name, budget)
    print(f"{outcome.klass}: {outcome.detail}")
    for command, code in outcome.commands:
        print(f"  pzc {command} -> exit {code}")
    return 1 if outcome.failed else 0


if __name__ == "__main__":
    sys.exit(main())
