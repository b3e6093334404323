"""What the golden IR texts are made of: file name -> expected text.

Two kinds of file, both written by :func:`pzc.ir.text.to_text`:

- ``<example>.<task>.ir``: every task of ``examples/*.pzs`` built by ``pzc.pipeline.build``
  with the default lowering options (what ``pzc compile --emit x.ir`` writes). A task
  no MILP can express records its lowering note as ``<example>.<task>.note``.
- ``pass.<family>.<label>.ir``: one reformulation pass on a small model
  (``small/levels.pzs``, ``small/modes.pzs``), MathOptInterface-bridge style: the IR
  the pass receives (``== in ==``) and the IR it returns (``== out ==``). Each pass,
  and each variant of a pass (``circuit-state`` with naive bounds), is pinned once, in
  the first chain below that runs it.

The chains are re-run pass by pass here, and the last IR of each is checked against
package's own ``pzc.lower.lower``, so the per-pass files describe the
chain the compiler really runs.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

from conftest import EXAMPLES, ROOT

GOLDEN = ROOT / "tests" / "golden"
SMALL = GOLDEN / "small"


@lru_cache(maxsize=1)
def example_specs() -> tuple:
    """(file stem, analysed spec) of every example, parsed once per test session."""
    import pzc.pipeline as api

    return tuple((path.stem, api.load(path)) for path in sorted(EXAMPLES.glob("*.pzs")))


def example_goldens() -> dict[str, str]:
    """``<example>.<task>.ir`` (or ``.note``) for every task of every example."""
    import pzc.pipeline as api
    from pzc.ir.text import to_text

    out = {}
    for stem, spec in example_specs():
        for task in spec.tasks:
            compiled = api.build(spec, task)
            if compiled.lowered is None:
                out[f"{stem}.{task}.note"] = compiled.lowering_note + "\n"
            else:
                out[f"{stem}.{task}.ir"] = to_text(compiled.lowered.ir) + "\n"
    return out


@dataclass(frozen=True)
class Chain:
    """One pass chain on a small model; ``record`` maps the passes it pins to file labels."""

    family: str        # "levels" (fixed-level circuits) or "modes" (circuits with a state)
    task: str
    options: dict
    record: dict
    scenario: bool = False  # levels only: add the stiff_leg system as a robust scenario


LEVEL_CHAINS = (
    Chain("levels", "energy", {}, {p: p for p in (
        "level-indicators", "pairwise-exclusion", "transition-indicators", "condensed-dynamics",
        "initial-state", "final-box", "energy-objective", "charge-limit", "scaling")}),
    Chain("levels", "energy", {"transitions": "edgeflow", "dynamics": "sparse"},
          {"edge-flow": "edge-flow", "sparse-dynamics": "sparse-dynamics"}),
    Chain("levels", "energy", {}, {"final-box": "final-box-scenario"}, scenario=True),
    Chain("levels", "switches", {}, {"switches-objective": "switches-objective"}),
    Chain("levels", "error", {}, {"error-objective": "error-objective"}),
)

MODE_CHAINS = (
    Chain("modes", "energy", {}, {p: p for p in (
        "mode-indicators", "mode-pairwise-exclusion", "circuit-state", "products-hull",
        "circuit-update", "mode-final-box", "mode-energy-objective", "mode-charge-limit",
        "scaling")}),
    Chain("modes", "energy", {"transitions": "edgeflow", "products": "bigm"},
          {"mode-edge-flow": "mode-edge-flow", "products-bigm": "products-bigm"}),
    Chain("modes", "energy", {"products": "naive"},
          {"circuit-state": "circuit-state-naive", "products-naive": "products-naive"}),
    Chain("modes", "final", {}, {"mode-final-objective": "mode-final-objective"}),
    Chain("modes", "switches", {}, {"mode-switches-objective": "mode-switches-objective"}),
)


def _start(chain: Chain):
    """(first Lowered, passes, the package's own lowering) of a chain on its small model."""
    import pzc.pipeline as api
    from pzc.lower import LoweringOptions, default_chain, lower
    from pzc.lower.driver import start

    spec = api.load(SMALL / f"{chain.family}.pzs")
    task = api.build(spec, chain.task).switched
    if chain.scenario:
        task = replace(task, loads=task.loads + (_stiff_leg(spec, chain.task, task),))
    options = LoweringOptions(**chain.options)
    return start(task), default_chain(task, options), lower(task, options)


def _stiff_leg(spec, task_name: str, task):
    """The stiff_leg actuator as a robust scenario load of the task's actuator node."""
    from pzc.task.discretize import plant_for
    from pzc.task.from_levels import initial_state

    t, (load,) = spec.tasks[task_name], task.actuators
    plant = plant_for(spec.actuators["stiff_leg"], t.sample)
    return replace(load, name=f"{load.name}#stiff_leg", plant=plant,
                   x0=initial_state(plant, t.start), scenario="stiff_leg")


def _chain_files(chain: Chain) -> dict[str, str]:
    from pzc.ir.text import to_text

    lowered, passes, reference = _start(chain)
    names = [p.name for p in passes]
    options = ", ".join(f"{k}={v}" for k, v in chain.options.items()) or "defaults"
    out = {}
    for p in passes:
        before = to_text(lowered.ir)
        assert p.accepts(lowered), p.name
        lowered, _ = p.apply(lowered)
        if p.name in chain.record:
            header = (f"# pass {p.name} on tests/golden/small/{chain.family}.pzs, task "
                      f"{chain.task}{' + scenario stiff_leg' if chain.scenario else ''}, "
                      f"options {options}\n# chain: {', '.join(names)}\n")
            out[f"pass.{chain.family}.{chain.record[p.name]}.ir"] = (
                f"{header}== in ==\n{before}\n== out ==\n{to_text(lowered.ir)}\n")
    if to_text(lowered.ir) != to_text(reference.ir):
        raise AssertionError(f"the pass-by-pass replay of {chain} differs from the compiler's lowering")
    missing = set(chain.record) - set(names)
    if missing:
        raise AssertionError(f"{chain} does not run {sorted(missing)}")
    return out


def pass_goldens() -> dict[str, str]:
    out = {}
    for chain in LEVEL_CHAINS + MODE_CHAINS:
        files = _chain_files(chain)
        if set(files) & set(out):
            raise AssertionError(f"two chains pin {sorted(set(files) & set(out))}")
        out.update(files)
    return out


def all_goldens() -> dict[str, str]:
    return {**example_goldens(), **pass_goldens()}


def stored_goldens() -> dict[str, str]:
    """The golden files on disk (``*.ir`` and ``*.note`` beside this module)."""
    return {p.name: p.read_text(encoding="utf-8")
            for p in sorted(GOLDEN.iterdir()) if p.suffix in (".ir", ".note")}
