"""The raw models: a lowered task as a Pyomo ConcreteModel or a cvxpy Problem a user can
inspect, extend and re-solve, and the way back from their solution to a pzc Result.

Both are built from the IR *before* the scaling pass (``Layout.unscaled``): variables,
rows and the objective are in physical units (the objective in J, V, switches or the
squared error, ``Layout.objective_unit``); the scaling pzc applies for its own solvers
stays inside pzc's solve. Every IR block becomes one named component:

    Pyomo   a ``Var`` per variable block, indexed by the block's shape (``model.z[k, l]``),
            a ``Constraint`` per row block (``model.final[i]``), ``model.objective``, and
            on circuits with fixed levels the ``Expression`` ``model.node_V[k, i]`` (the
            node voltage Σ_m b_m z[k, m], the input the actuator sees)
    cvxpy   a ``Variable`` per block, named after it (``problem.var_dict["z"]``), shaped
            like the block (one- or two-dimensional; a block of more dimensions is
            flattened in C order), the rows as constraints, the objective

Component docs name the pass that created the block (``Block.origin``) and what an
element is (``Block.note``). :func:`solution_of` reads a solved (possibly user-modified)
model back as a :class:`pzc.ir.Solution` on the scaled IR, which the lowering chain's
inverse then decodes like any back end's answer (pzc.pipeline.Compiled.finish_from).
"""
from __future__ import annotations

import keyword
import re
from typing import Any, Optional

import numpy as np

from pzc.ir import Block, IRModel, Solution, Status, VarKind

#: ``lowered`` below is a pzc.lower.chain.Lowered (the lowering's IR, layout and trail),
#: taken as given: solvers rank with lower, so this module does not import it
Lowered = Any

#: names the raw models give to the components pzc adds besides the IR blocks
OBJECTIVE = "objective"
NODE_VOLTAGES = "node_V"

_NOT_NAME = re.compile(r"[^A-Za-z0-9_]")


def physical_ir(lowered: Lowered) -> IRModel:
    """The IR in physical units: the model before the scaling pass, or the IR itself when
    the chain did not scale (``LoweringOptions(scale=False)``)."""
    return lowered.layout.unscaled if lowered.layout.unscaled is not None else lowered.ir


#: SI prefixes the objective's unit takes (factor, prefix)
_PREFIXES = ((1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "\u00b5"), (1e-3, "m"), (1.0, ""))


def objective_unit(lowered: Lowered) -> tuple[float, str]:
    """(factor, unit): the raw models' objective is the physical objective divided by
    ``factor``, in ``unit``. Energies and voltages take the SI prefix of their dearest
    coefficient (an on-off charging of 400 nJ: nJ), so the objective stays physical and
    readable and solvers' absolute tolerances keep their meaning. Measured on
    examples/brief.pzs: with the objective in J, HiGHS (default options, and also with
    mip_abs_gap 0, presolve off or tighter feasibility tolerances) returns two chargings,
    800 nJ, as optimal where one, 400 nJ, is (highspy 1.16.1); in nJ it finds 400 nJ
    (tests/test_raw_models.py). Counts and the squared error keep their own unit."""
    unit = lowered.layout.objective_unit or ""
    if unit not in ("J", "V"):
        return 1.0, unit
    ir = physical_ir(lowered)
    top = float(np.max(np.abs(ir.c))) if ir.c.size else 0.0
    if ir.is_quadratic:
        top = max(top, float(np.max(np.abs(ir.Q.data))))
    factor, prefix = next(((f, p) for f, p in _PREFIXES if top < f * 1000), _PREFIXES[-1])
    return factor, prefix + unit


def component_names(ir: IRModel) -> tuple[dict[str, str], dict[str, str]]:
    """(variable block -> component name, row block -> component name): identifiers,
    unique across both, a row block sharing a variable block's name gets ``_rows``."""
    taken = {OBJECTIVE, NODE_VOLTAGES}

    def name(raw: str, suffix: str) -> str:
        nm = _NOT_NAME.sub("_", raw) or "block"
        nm = f"b_{nm}" if nm[0].isdigit() or keyword.iskeyword(nm) else nm
        while nm in taken:
            nm += suffix
        taken.add(nm)
        return nm

    variables = {b.name: name(b.name, "_vars") for b in ir.var_blocks}
    rows = {b.name: name(b.name, "_rows") for b in ir.row_blocks}
    return variables, rows


def _covered(ir: IRModel) -> None:
    """Every column and row lies in exactly one block (what the chain's passes make)."""
    for what, blocks, n in (("column", ir.var_blocks, ir.n_vars), ("row", ir.row_blocks, ir.n_rows)):
        count = np.zeros(n, dtype=int)
        for b in blocks:
            count[b.slice] += 1
        if np.any(count != 1):
            raise ValueError(f"IR {ir.name!r}: a {what} outside its blocks; no named raw model")


def _doc(block: Block) -> str:
    return f"{block.note} (pass {block.origin})" if block.note else f"pass {block.origin}"


def _index(block: Block) -> list:
    """The block's element indices in C order: ints for 1-D blocks, tuples otherwise."""
    shape = block.shape or (block.size,)
    if len(shape) == 1:
        return list(range(block.size))
    return [tuple(int(i) for i in idx) for idx in np.ndindex(*shape)]


# ------------------------------------------------------------------------- Pyomo
def to_pyomo(lowered: Lowered):
    """The lowered task as a Pyomo ConcreteModel in physical units (module docstring)."""
    import pyomo.environ as pyo
    from pyomo.common.gc_manager import PauseGC

    ir = physical_ir(lowered)
    _covered(ir)
    with PauseGC():  # tens of thousands of new objects (as pzc.solvers.pyomo.build_model)
        model = pyo.ConcreteModel(name=ir.name)
        xs = _pyomo_variables(model, ir)
        _pyomo_rows(model, ir, xs)
        factor, unit = objective_unit(lowered)
        model.add_component(OBJECTIVE, pyo.Objective(
            expr=_pyomo_objective(ir, xs, factor),
            sense=pyo.maximize if ir.sense == "max" else pyo.minimize, doc=f"in {unit}"))
        _pyomo_node_voltages(model, lowered, xs)
    return model


def _pyomo_variables(model, ir: IRModel) -> np.ndarray:
    """One indexed Var per block; the flat array of Pyomo variables in IR column order."""
    import pyomo.environ as pyo
    from pzc.solvers.highs import integer_bounds

    names, _ = component_names(ir)
    lb, ub, _ = integer_bounds(ir)
    domain = {int(VarKind.CONTINUOUS): pyo.Reals, int(VarKind.BINARY): pyo.Binary,
              int(VarKind.INTEGER): pyo.Integers}
    xs = np.empty(ir.n_vars, dtype=object)
    for b in ir.var_blocks:
        index = _index(b)
        kinds = ir.kinds[b.slice]
        kind = int(kinds[0]) if b.size and np.all(kinds == kinds[0]) else None
        var = pyo.Var(index, dense=True, doc=_doc(b),
                      domain=domain[kind] if kind is not None else pyo.Reals)
        model.add_component(names[b.name], var)
        for k, idx in enumerate(index):
            v, j = var[idx], b.start + k
            if kind is None:
                v.domain = domain[int(ir.kinds[j])]
            v.setlb(float(lb[j]) if np.isfinite(lb[j]) else None)
            v.setub(float(ub[j]) if np.isfinite(ub[j]) else None)
            xs[j] = v
    return xs


def _pyomo_rows(model, ir: IRModel, xs: np.ndarray) -> None:
    """One indexed Constraint per row block (a free row is skipped)."""
    import pyomo.environ as pyo
    from pyomo.core.expr.numeric_expr import LinearExpression
    from pzc.solvers.highs import canonical_csr

    _, names = component_names(ir)
    A = canonical_csr(ir.A)

    def row(i: int):
        s, e = A.indptr[i], A.indptr[i + 1]
        body = LinearExpression(constant=0.0, linear_coefs=A.data[s:e].tolist(),
                                linear_vars=xs[A.indices[s:e]].tolist())
        lo, hi = float(ir.row_lo[i]), float(ir.row_hi[i])
        if lo == hi:
            return body == lo
        if not (np.isfinite(lo) or np.isfinite(hi)):
            return pyo.Constraint.Skip
        return (lo if np.isfinite(lo) else None, body, hi if np.isfinite(hi) else None)

    for b in ir.row_blocks:
        index = _index(b)
        flat = dict(zip(index, range(b.start, b.start + b.size)))
        model.add_component(names[b.name], pyo.Constraint(
            index, rule=lambda _, *idx, flat=flat: row(flat[idx[0] if len(idx) == 1 else idx]),
            doc=_doc(b)))


def _pyomo_objective(ir: IRModel, xs: np.ndarray, factor: float):
    """(c0 + c·x + ½xᵀQx) / factor (:func:`objective_unit`)."""
    import pyomo.environ as pyo
    from pyomo.core.expr.numeric_expr import LinearExpression

    nz = np.flatnonzero(ir.c)
    expr = LinearExpression(constant=float(ir.c0) / factor, linear_coefs=(ir.c[nz] / factor).tolist(),
                            linear_vars=xs[nz].tolist())
    if not ir.is_quadratic:
        return expr
    import scipy.sparse as sp

    Q = sp.csr_matrix(ir.Q)
    U = sp.triu((Q + Q.T) * 0.5, format="coo")
    coef = np.where(U.row == U.col, 0.5 * U.data, U.data) / factor  # ½xᵀQx over i <= j
    keep = coef != 0
    return expr + pyo.quicksum(float(a) * xs[i] * xs[j] for a, i, j in
                               zip(coef[keep], U.row[keep].tolist(), U.col[keep].tolist()))


def _pyomo_node_voltages(model, lowered: Lowered, xs: np.ndarray) -> None:
    """``node_V[k, i]`` = Σ_m b_m[i] z[k, m] on circuits with fixed levels (the node
    voltage a level leaves, SwitchedTask.mode_values); on circuits with a continuous
    state the node voltages are the variable block ``c`` itself."""
    import pyomo.environ as pyo

    task, z = lowered.task, lowered.layout.indicators
    if not task.is_finite_state or z is None:
        return
    values = task.mode_values()  # (modes, nodes)
    steps, modes = z.shape
    grid = xs[z.slice].reshape(steps, modes)
    index = [(k, i) for k in range(steps) for i in range(values.shape[1])]
    model.add_component(NODE_VOLTAGES, pyo.Expression(
        index, rule=lambda _, k, i: sum(float(values[m, i]) * grid[k, m] for m in range(modes)
                                        if values[m, i] != 0),
        doc="node voltage in V at step k (the input the actuator sees)"))


# ------------------------------------------------------------------------- cvxpy
def to_cvxpy(lowered: Lowered):
    """The lowered task as a cvxpy Problem in physical units (module docstring)."""
    import cvxpy as cp
    import scipy.sparse as sp

    from pzc.solvers.highs import integer_bounds

    ir = physical_ir(lowered)
    _covered(ir)
    names, _ = component_names(ir)
    lb, ub, _ = integer_bounds(ir)
    variables = [_cvxpy_variable(b, ir, names[b.name]) for b in ir.var_blocks]
    x = cp.hstack([cp.vec(v, order="C") for v in variables])
    constraints = []
    binary = ir.kinds == int(VarKind.BINARY)  # bounds a binary's domain does not imply:
    bounded = (np.isfinite(lb) & ~(binary & (lb <= 0)), np.isfinite(ub) & ~(binary & (ub >= 1)))
    for b in ir.var_blocks:  # a level fixed off at step 0 has ub 0
        for side, mask in zip(("lo", "hi"), bounded):
            j = b.start + np.flatnonzero(mask[b.slice])
            if j.size:
                constraints.append(x[j] >= lb[j] if side == "lo" else x[j] <= ub[j])
    A = sp.csr_matrix(ir.A)
    for b in ir.row_blocks:
        rows, lo, hi = A[b.slice], ir.row_lo[b.slice], ir.row_hi[b.slice]
        eq = lo == hi
        for mask, side in ((eq, "eq"), (~eq & np.isfinite(lo), "lo"), (~eq & np.isfinite(hi), "hi")):
            if mask.any():
                body = rows[np.flatnonzero(mask)] @ x
                rhs = (lo if side != "hi" else hi)[mask]
                constraints.append(body == rhs if side == "eq" else body >= rhs if side == "lo"
                                   else body <= rhs)
    factor, _ = objective_unit(lowered)
    objective = float(ir.c0) / factor + (ir.c / factor) @ x
    if ir.is_quadratic:  # ½xᵀQx; Q is PSD where the lowering marks a sum of squares
        Q = sp.csr_matrix(ir.Q) / factor
        objective = objective + 0.5 * cp.quad_form(x, (Q + Q.T) * 0.5, assume_PSD=True)
    goal = cp.Maximize(objective) if ir.sense == "max" else cp.Minimize(objective)
    return cp.Problem(goal, constraints)


def _cvxpy_variable(block: Block, ir: IRModel, name: str):
    import cvxpy as cp

    shape = block.shape if 1 <= len(block.shape) <= 2 else (block.size,)
    kinds = ir.kinds[block.slice]
    binary = bool(block.size) and bool(np.all(kinds == int(VarKind.BINARY)))
    integer = not binary and bool(np.any(kinds != int(VarKind.CONTINUOUS)))
    if integer and not np.all(kinds == int(VarKind.INTEGER)):
        raise ValueError(f"block {block.name!r} mixes variable kinds: cvxpy needs one per Variable")
    return cp.Variable(shape, name=name, boolean=binary, integer=integer)


# ------------------------------------------------------------------------- reading back
#: cvxpy status -> pzc status (optimal only when the solver proved it)
CVXPY_STATUS = {"optimal": Status.OPTIMAL, "optimal_inaccurate": Status.FEASIBLE,
                "infeasible": Status.INFEASIBLE, "infeasible_inaccurate": Status.INFEASIBLE,
                "unbounded": Status.ERROR, "unbounded_inaccurate": Status.ERROR,
                "user_limit": Status.FEASIBLE, "solver_error": Status.ERROR}


def physical_values(lowered: Lowered, model) -> Optional[np.ndarray]:
    """The values of the IR's columns (physical units) held by a raw model, or None when
    a variable has no value (the model was not solved)."""
    ir = physical_ir(lowered)
    names, _ = component_names(ir)
    x = np.full(ir.n_vars, np.nan)
    for b in ir.var_blocks:
        x[b.slice] = _block_values(model, names[b.name], b)
    return None if np.isnan(x).any() else x


def _block_values(model, name: str, block: Block) -> np.ndarray:
    if is_pyomo(model):
        var = model.component(name)
        return np.array([np.nan if var[i].value is None else var[i].value for i in _index(block)],
                        dtype=float)
    value = model.var_dict[name].value
    return np.full(block.size, np.nan) if value is None else np.asarray(value, float).ravel(order="C")


def is_pyomo(model) -> bool:
    return hasattr(model, "component") and hasattr(model, "component_objects")


def model_status(model, results: Any = None, has_values: bool = True) -> tuple[Status, str]:
    """(status, message) of a solved raw model. cvxpy's Problem knows its status; a Pyomo
    model does not, so the solver's ``results`` say it (classic SolverFactory or the
    pyomo.contrib.solver interface); without them values are a candidate (FEASIBLE) that
    the independent check then verifies."""
    if not is_pyomo(model):
        status = CVXPY_STATUS.get(str(model.status), Status.UNKNOWN)
        return status, f"cvxpy status: {model.status}"
    if results is None:
        return (Status.FEASIBLE if has_values else Status.UNKNOWN), "no solver results given"
    from pzc.solvers.pyomo import CONTRIB_TERMINATION, LEGACY_TERMINATION, LIMIT

    if hasattr(results, "solver") and hasattr(results.solver, "termination_condition"):
        tc, table = str(results.solver.termination_condition), LEGACY_TERMINATION
    else:
        tc, table = results.termination_condition.name, CONTRIB_TERMINATION
    status = table.get(tc, Status.UNKNOWN)
    if status == LIMIT:
        status = Status.FEASIBLE if has_values else Status.UNKNOWN
    return status, f"Pyomo termination: {tc}"


def solution_of(lowered: Lowered, model, results: Any = None, solver: str = "") -> Solution:
    """A solved raw model as a Solution of ``lowered.ir`` (scaled, as a back end returns
    it), for ``lowered.invert``; ``info["raw_model"]`` holds the model's own objective
    and how far its values are from the IR's rows and bounds (physical units)."""
    x = physical_values(lowered, model)
    status, message = model_status(model, results, x is not None)
    if x is None:
        return Solution(Status.UNKNOWN if status.has_solution else status, message=message,
                        solver=solver)
    ir = physical_ir(lowered)
    objective = ir.objective_value(x)
    scaling = lowered.ir.scaling
    scale = scaling.col_scale if scaling is not None else 1.0
    obj_scale = scaling.obj_scale if scaling is not None else 1.0
    return Solution(status, x=x / scale, objective=objective / obj_scale, solver=solver,
                    message=message,
                    info={"raw_model": {"objective": objective,
                                        "max_violation": ir.max_violation(x)}})


# ------------------------------------------------------------------------- file header
def model_header(lowered: Lowered, unscaled: bool = False) -> list[str]:
    """The lines (without comment marks) that head an emitted model (``--emit``): what
    each variable block is, and whether the objective is scaled and by what factor."""
    ir = physical_ir(lowered) if unscaled else lowered.ir
    unit = lowered.layout.objective_unit or "physical units"
    lines = [f"pzc model of task {lowered.task.name!r}: {ir.n_vars} variables, {ir.n_rows} rows, "
             f"{'maximise' if ir.sense == 'max' else 'minimise'} the objective"]
    if ir.scaling is None:
        lines.append(f"objective: unscaled, in {unit}")
        if unit == "J":
            lines.append("  (in J, HiGHS stops short of the optimum of nJ energies: solve the scaled model)")
    else:
        lines.append(f"objective: scaled, {unit} = {ir.scaling.obj_scale:.12g} * objective "
                     "(pzc compile --emit-unscaled FILE writes it unscaled)")
        if np.any(ir.scaling.col_scale != 1):
            lines.append("columns: plant states scaled, physical = col_scale * value; "
                         "rows divided by powers of two")
        else:
            lines.append("rows: divided by powers of two; columns unscaled")
    lines.append("variables: block[shape] kind, what an element is (the pass that made it);")
    lines.append("  element (i, j) of block B is named B_i_j in .lp/.mps files, B[i,j] in .ir")
    for b in ir.var_blocks:
        kinds = sorted({VarKind(int(k)).name.lower() for k in ir.kinds[b.slice]})
        shape = ",".join(str(n) for n in (b.shape or (b.size,)))
        lines.append(f"  {b.name}[{shape}] {'/'.join(kinds)}, {b.note or 'no note'} ({b.origin})")
    return lines
