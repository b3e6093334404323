"""Every diagnostic code pzc emits: its stage and a one-line explanation.

A :class:`pzc.diagnostics.Diagnostic` carries one :class:`Code`; it renders rustc-like as
``error[E-overdamped]: ...``. ``pzc explain CODE`` prints the explanation, and
``docs/diagnostics.md`` lists every code (``tests/test_codes.py`` keeps the two, and the
call sites, in step). A code names *what is wrong*, not where: one code may be raised by
several stages' checks of the same kind of value, and its stage is the first that can.

This module imports nothing of pzc (rank 0 of the layer table in tests/test_architecture.py).
"""
from __future__ import annotations

import difflib
from enum import Enum


class Stage(str, Enum):
    """The pipeline stage that reports a code (docs/pipeline.md)."""

    SOURCE = "source"  # reading the file: pzc.grammar.source
    SYNTAX = "syntax"  # parsing: pzc.grammar
    SEMANTIC = "semantic"  # checking names, units and values: pzc.semantic (`pzc check`)
    TASK = "task"  # building the task's model: pzc.pipeline.build
    COMMAND = "command"  # what a command or its arguments cannot take: pzc.cli, pzc.study
    SOLVE = "solve"  # a back end that refuses the task or is not installed

    def __str__(self) -> str:
        return self.value


class Code(str, Enum):
    """A diagnostic code: the rendered name (``E-...``), its stage and its explanation."""

    def __new__(cls, name: str, stage: Stage, explanation: str):
        member = str.__new__(cls, name)
        member._value_ = name
        member.stage = stage
        member.explanation = explanation
        return member

    def __str__(self) -> str:  # rendered as error[E-...] (a plain str Enum would print Code.X)
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    # -- reading the file ------------------------------------------------------------------
    IO = ("E-io", Stage.SOURCE, "the spec file cannot be read (missing, a directory, no permission)")
    ENCODING = ("E-encoding", Stage.SOURCE,
                "a byte that is not UTF-8 text; a leading BOM and CRLF or CR line ends are fine")
    LIMIT = ("E-limit", Stage.SOURCE,
             "an input beyond pzc's size limits: a file over 64 KiB, nesting deeper than 100 levels, "
             "a horizon over 2,000 steps, a power window of more than 100,000 chargings")
    # -- parsing ---------------------------------------------------------------------------
    SYNTAX = ("E-syntax", Stage.SYNTAX,
              "the text does not parse: an unexpected token or character, a misspelled keyword, "
              "a missing unit or `}`")
    # -- names, units, structure -----------------------------------------------------------
    UNKNOWN_NAME = ("E-unknown-name", Stage.SEMANTIC,
                    "a name that nothing declares (actuator, circuit, level, node, mode, signal, task, "
                    "objective, ...); the help names close matches")
    UNIT = ("E-unit", Stage.SEMANTIC, "an unknown unit, or a unit exponent outside -12..12")
    DIMENSION = ("E-dimension", Stage.SEMANTIC, "a unit of the wrong kind for the field or signal")
    MISSING_FIELD = ("E-missing-field", Stage.SEMANTIC,
                     "a required field or block is absent, or one a computation needs (a capacitance "
                     "for `minimize energy`, a recovery loop for an exchange)")
    DUPLICATE = ("E-duplicate", Stage.SEMANTIC,
                 "something given twice: a field, block name, level, edge, node, start or final signal")
    UNUSED_FIELD = ("E-unused-field", Stage.SEMANTIC,
                    "a field no computation would read (a `weight` without `minimize error`, a solar "
                    "`area` without the values it scales, ...)")
    # -- numbers ---------------------------------------------------------------------------
    NUMBER = ("E-number", Stage.SEMANTIC,
              "a number that is not finite, or whose magnitude is outside the range pzc computes with")
    SIGN = ("E-sign", Stage.SEMANTIC,
            "a value that must be positive (or zero or positive) is not: an inertia, tolerance, "
            "standard deviation, weight, or a range reaching zero")
    WHOLE = ("E-whole", Stage.SEMANTIC,
             "a count that must be a whole number is not: steps, a seed, a charge limit, a delay in "
             "samples, a number of measurements or robust scenarios")
    PERCENT = ("E-percent", Stage.SEMANTIC, "a percentage outside its range (an efficiency, a ± spread)")
    SPREAD = ("E-spread", Stage.SEMANTIC,
              "a `+- SD` spread where none belongs: on a circuit node's start, on a noise level")
    # -- actuators -------------------------------------------------------------------------
    ACTUATOR_FORM = ("E-actuator-form", Stage.SEMANTIC,
                     "an actuator mixes the fields of two forms (physical, transfer function, matrices)")
    ZERO_GAIN = ("E-zero-gain", Stage.SEMANTIC,
                 "a gain that is (or whose range contains) zero: the input could not move the actuator")
    TRANSFER = ("E-transfer", Stage.SEMANTIC,
                "a transfer function that is not strictly proper, has a zero numerator, divides by zero, "
                "or uses a variable other than `s`")
    MATRIX = ("E-matrix", Stage.SEMANTIC,
              "matrices of the wrong shape: A not square, B of the wrong length, states ≠ size of A")
    PARAM_RANGE = ("E-param-range", Stage.SEMANTIC,
                   "an uncertain parameter range that cannot hold: backwards, a nominal outside it, a "
                   "range on a field that takes none, or `robust` without any range")
    # -- circuits --------------------------------------------------------------------------
    CIRCUIT_FORM = ("E-circuit-form", Stage.SEMANTIC,
                    "a circuit of the wrong form for what uses it: levels and modes mixed, several "
                    "actuators or `maximize final` on fixed levels, `minimize error` on nodes and modes")
    LEVEL = ("E-level", Stage.SEMANTIC,
             "a level the circuit cannot give: above the supply, fewer than two, a return from an "
             "empty storage")
    LEVEL_CYCLE = ("E-level-cycle", Stage.SEMANTIC,
                   "computed levels that refer to each other in a cycle, so none has a voltage")
    SELF_EDGE = ("E-self-edge", Stage.SEMANTIC,
                 "an edge from a level to itself, or an exchange between a node and itself")
    UNREACHABLE = ("E-unreachable", Stage.SEMANTIC, "a level that no edge path reaches from the initial level")
    OVERDAMPED = ("E-overdamped", Stage.SEMANTIC,
                  "a recovery loop that does not ring (R² >= 4L/Ceq, eq 3.6), so its transfers and "
                  "exchanges have no closed form")
    MODE_KIND = ("E-mode-kind", Stage.SEMANTIC,
                 "a mode whose kind contradicts its map: a charge mode without the supply, or a supply "
                 "connection in a mode that is not `charge`")
    MODE_MAP = ("E-mode-map", Stage.SEMANTIC,
                "a mode assignment that is not affine in the node voltages, or not a voltage")
    NODE_CAPACITANCE = ("E-node-capacitance", Stage.SEMANTIC,
                        "a circuit node without a capacitance (neither its own nor an attached "
                        "actuator's), or one that contradicts the attached actuator's")
    LEAKY_HOLD = ("E-leaky-hold", Stage.SEMANTIC,
                  "a mode holds a leaky actuator's node at a voltage from neither the supply nor "
                  "ground, so its hold loss has no source pzc could charge it to")
    # -- tasks -----------------------------------------------------------------------------
    HORIZON = ("E-horizon", Stage.SEMANTIC,
               "a zero or negative horizon, or one that is not a whole number of samples")
    START = ("E-start", Stage.SEMANTIC,
             "a start the model cannot express: a transfer function with zeros starts at rest only")
    RESAMPLING = ("E-resampling", Stage.SEMANTIC,
                  "discrete-time matrices that have no real continuous equivalent to resample from")
    SCHEDULE = ("E-schedule", Stage.SEMANTIC,
                "a sensor schedule that cannot fit the task: more updates than measurements, more "
                "measurements than steps, a delay too long for the horizon")
    POWER_WINDOW = ("E-power-window", Stage.SEMANTIC,
                    "a storage voltage window that gives no whole charging of the load, or does not run "
                    "upwards from a positive voltage")
    EMPTY_BOX = ("E-empty-box", Stage.SEMANTIC,
                 "a `family` range that holds no value: its low end above its high end")
    UNBOUNDED_BOX = ("E-unbounded-box", Stage.SEMANTIC,
                     "a `family` box that leaves a state of the task without a range (every actuator "
                     "state and every circuit node needs one, so the on-board law's domain is bounded)")
    MARGIN = ("E-margin", Stage.SEMANTIC,
              "a `family` margin that cannot hold: negative, given twice, or on a circuit node (the "
              "circuit's node voltages are exact: only the plant is disturbed)")
    RANGE = ("E-range", Stage.TASK,
             "a model with numbers no solver takes (NaN, coefficients above 1e15, bounds above 1e20 "
             "after scaling), e.g. from an inertia of 1e19 kg·m²")
    # -- commands and their arguments --------------------------------------------------------
    ARGUMENT = ("E-argument", Stage.COMMAND,
                "a command-line value that cannot be read (an --offset that is not one voltage, an "
                "--noise of the wrong length)")
    API_ARGUMENT = ("E-api-argument", Stage.COMMAND,
                    "a Python API call given an argument it cannot take: a wrong type (e.g. a "
                    "control.TransferFunction where a spec or a path is expected), or a wrong number of "
                    "matplotlib Axes for a plot")
    UNSUPPORTED = ("E-unsupported", Stage.COMMAND,
                   "a well-formed task the command or back end does not take (e.g. `pzc lqr` on a "
                   "circuit with modes, `pzc simulate` with `minimize error`)")
    EMIT = ("E-emit", Stage.COMMAND,
            "`--emit` cannot write the model: a file name without .lp, .mps or .ir, or a task without "
            "a MILP")
    PATH = ("E-path", Stage.COMMAND, "a sweep spec path that names no block, field or value of the spec")
    VARIATION = ("E-variation", Stage.COMMAND,
                 "a sweep variation PATH=VALUES whose values cannot be read: a bad list or range, a "
                 "value of the wrong kind")
    SWEEP_PLAN = ("E-sweep-plan", Stage.COMMAND,
                  "variations that do not make a sweep: none, one path varied twice, a value that "
                  "does not change the task, zip groups that do not match")
    LAW_SIZE = ("E-law-size", Stage.COMMAND,
                "`pzc codegen`: the law's tables would exceed --max-bytes; narrow the family box or "
                "choose a smaller format")
    SCHEDULER = ("E-scheduler", Stage.COMMAND, "the Dask scheduler given with --scheduler cannot be reached")
    # -- back ends -------------------------------------------------------------------------
    REFUSED = ("E-refused", Stage.SOLVE,
               "the back end refused the task: outside what it can solve, or its deterministic "
               "budget ran out before it decided (exit 1); the help names one that can")
    UNAVAILABLE = ("E-unavailable", Stage.SOLVE,
                   "the back end needs an optional package that is not installed (exit 1); the "
                   "help names the extra to install")
    SOLVER = ("E-solver", Stage.SOLVE, "a robust design round whose solver returned no solution")


def lookup(name: str) -> Code | None:
    """The code called ``name`` (its rendered form, e.g. ``E-overdamped``), or None."""
    try:
        return Code(name)
    except ValueError:
        return None


def close_matches(name: str) -> list[str]:
    """Codes spelled like ``name``, for an unknown ``pzc explain`` argument."""
    names = [c.value for c in Code]
    return difflib.get_close_matches(name, names, n=3, cutoff=0.75) or \
        difflib.get_close_matches("E-" + name.removeprefix("E-").lower(), names, n=3, cutoff=0.75)


def explain(code: Code) -> str:
    """``pzc explain``'s text: the code, its stage and its explanation."""
    return f"{code.value} ({code.stage} stage): {code.explanation}"
