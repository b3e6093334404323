"""issue 15 item 5: figures fit to show, asserted on the Figure objects (not pixels):
SI-prefixed sweep axes, one line per zip group, the motion between samples, mode names
on the input panel, every boxed signal of a robust design, µ in units, the grouped mode
graph, the gait-study axes."""
import importlib.util
import re
import shutil

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import pzc
import pzc.pipeline
from pzc.diagnostics import UsageError
from pzc.report.figure import POINTS_PER_STEP, between_samples
from pzc.report.text import display_unit, si_axis
from pzc.study.output import figure as sweep_figure
from pzc.study.plan import plan
from conftest import EXAMPLES, ROOT

TABLE21 = EXAMPLES / "table21.pzs"

ONOFF = """
circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on   charge
    on  -> off  drain
}
"""

#: the robust.pzs leg with +-3 % stiffness and boxes on both signals (a small robust design)
ROBUST_TWO_BOXES = ONOFF + """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     3.4e-11 N*m*s/rad
    stiffness   3.2e-6 N*m/rad +- 3 %
    gain        8e-8 N*m/V
    capacitance 1 nF
}
task both {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  2 ms
    final    theta 0.3 rad +- 0.05 rad
    final    omega 0 rad/s +- 200 rad/s
    minimize energy
    robust   samples 20
}
"""

#: the gait_study.pzs leg, given by discrete matrices only (no continuous model)
DISCRETE_ONLY = ONOFF + """
actuator leg {
    A      [[0.984, 9.795e-5], [-270.343, 0.955]]
    B      [1.273e-4, 2.527]
    sample 0.1 ms
    states theta rad, omega rad/s
    capacitance 1 nF
}
task reach {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.05 rad +- 0.05 rad
    minimize energy
}
"""


@pytest.fixture(scope="module")
def brief():
    return pzc.compile(str(EXAMPLES / "brief.pzs"))


@pytest.fixture(scope="module")
def recovery():
    return pzc.compile(str(EXAMPLES / "recovery_dynamic.pzs"))


def _rows(study, energies, objective_unit="J", objectives=None):
    """Rows as the sweep writes them (no solve): one per point of ``study``."""
    rows = []
    for k, (point, energy) in enumerate(zip(study.points, energies)):
        row = {"status": "optimal", "checked": True, "objective_unit": objective_unit,
               "objective": energy if objectives is None else objectives[k], "energy_J": energy,
               "power_W": energy / 2e-3}
        for path, given, si in point.values:
            row[path], row[f"{path}.given"] = si, given
        rows.append(row)
    return rows


# ------------------------------------------------------------------ sweep
def test_sweep_figure_is_si_prefixed_without_a_duplicate_energy_panel():
    study = plan(TABLE21, ["task.strict.horizon=1.5ms,2ms,3ms"])
    fig = sweep_figure(study, _rows(study, [800e-9, 800e-9, 400e-9]))
    assert isinstance(fig, Figure) and len(fig.axes) == 2  # the objective is the energy
    assert [a.get_ylabel() for a in fig.axes] == ["energy [nJ]", "average power [µW]"]
    assert fig.axes[-1].get_xlabel() == "task.strict.horizon [ms]"
    assert list(fig.axes[0].lines[0].get_xdata()) == pytest.approx([1.5, 2.0, 3.0])
    assert list(fig.axes[0].lines[0].get_ydata()) == pytest.approx([800, 800, 400])


@pytest.mark.parametrize("switches", [[2, 3], [3, 3]])
def test_sweep_figure_keeps_the_objective_panel_of_switches_with_integer_ticks(switches):
    study = plan(TABLE21, ["task.strict_switches.horizon=1.5ms,2ms"], task="strict_switches")
    fig = sweep_figure(study, _rows(study, [800e-9, 1.2e-6], "switches", switches))
    assert [a.get_ylabel() for a in fig.axes] == ["objective [switches]", "energy [µJ]", "average power [µW]"]
    fig.canvas.draw()
    lo, hi = fig.axes[0].get_ylim()
    ticks = [t for t in fig.axes[0].get_yticks() if lo <= t <= hi]
    assert ticks and all(t == int(t) for t in ticks), ticks


def test_zipped_sweep_is_one_line_and_a_product_one_line_per_value():
    paths = ["task.strict.horizon=1.5ms,2ms,3ms", "task.strict.final.theta.tolerance=0.01rad,0.02rad,0.03rad"]
    zipped = plan(TABLE21, paths, zipped=True)
    fig = sweep_figure(zipped, _rows(zipped, [1e-6] * 3))
    assert all(len(a.lines) == 1 for a in fig.axes)
    assert "zipped with task.strict.final.theta.tolerance" in fig.axes[-1].get_xlabel()
    product = plan(TABLE21, paths)
    fig = sweep_figure(product, _rows(product, [1e-6] * 9))
    assert all(len(a.lines) == 3 for a in fig.axes)
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == [
        "final.theta.tolerance=0.01rad", "final.theta.tolerance=0.02rad", "final.theta.tolerance=0.03rad"]


def test_sweep_figure_into_the_callers_axes():
    study = plan(TABLE21, ["task.strict.horizon=1.5ms,2ms"])
    mine = Figure()
    axes = mine.subplots(2, 1)
    assert sweep_figure(study, _rows(study, [8e-7, 8e-7]), ax=axes) is mine


# ------------------------------------------------------------------ Result.plot
def test_trajectory_between_samples_comes_from_the_continuous_model(brief):
    t, fine = between_samples(brief)
    assert len(t) == brief.steps * POINTS_PER_STEP + 1
    for name, samples in brief.signals.items():  # through every sample ...
        np.testing.assert_allclose(fine[name][::POINTS_PER_STEP], samples, rtol=1e-6, atol=1e-9)
    # ... and not straight between them: omega bends inside a step under the held input
    omega = fine["omega"].reshape(-1)[:-1].reshape(brief.steps, POINTS_PER_STEP)
    ends = brief.signals["omega"]
    straight = ends[:-1, None] + (ends[1:] - ends[:-1])[:, None] * np.arange(POINTS_PER_STEP) / POINTS_PER_STEP
    assert np.max(np.abs(omega - straight)) > 1.0  # rad/s
    fig = brief.plot()
    theta = fig.axes[0]
    assert [line.get_label() for line in theta.lines] == ["continuous model", "samples"]
    assert len(theta.lines[0].get_xdata()) == len(t)


def test_input_panel_names_the_levels_and_modes(brief, recovery):
    names = [text.get_text() for text in brief.plot().axes[-1].texts]
    assert names == ["off", "on", "off"]
    seq = recovery.sequence
    changes = [m for k, m in enumerate(seq) if k == 0 or m != seq[k - 1]]
    assert [text.get_text() for text in recovery.plot().axes[-1].texts] == changes


def test_a_discrete_only_actuator_is_drawn_through_its_samples():
    result = pzc.compile(pzc.loads(DISCRETE_ONLY))
    assert between_samples(result) is None
    axis = result.plot().axes[0]
    assert [line.get_label() for line in axis.lines] == ["samples"]


def test_units_use_micro_sign():
    assert display_unit("um") == "µm" and display_unit("urad/us") == "µrad/µs"
    assert display_unit("rad/s") == "rad/s" and display_unit("units") == "units"
    assert si_axis([1.6e-6, np.nan], "J") == (1e-6, "µJ")


# ------------------------------------------------------------------ robust
def test_robust_plot_draws_every_boxed_signal():
    from pzc.analysis.robust import run_robust
    from pzc.analysis.robust.report import panel_count, plot_robust

    spec = pzc.loads(ROBUST_TWO_BOXES)
    out = run_robust(spec, spec.tasks["both"])

    fig = plot_robust(out)
    boxed = [r.signal for r in out.family.loads[0].rows]
    assert len(boxed) == 2 and len(fig.axes) == panel_count(out) == 3
    assert [a.get_ylabel() for a in fig.axes] == ["leg.theta [rad]", "leg.omega [rad/s]", "input [V]"]
    for axis in fig.axes[:-1]:
        assert axis.get_legend_handles_labels()[1] == ["nominal", "final box"]


# ------------------------------------------------------------------ pzc graph
def test_graph_groups_parallel_edges_and_has_a_legend():
    from pzc.analysis.graph import dot_from_file

    dot = dot_from_file(str(EXAMPLES / "recovery_dynamic.pzs"))
    edges = re.findall(r'^\s*"(\w+)" -> "(\w+)"', dot, re.M)
    assert len(edges) == 7 and {a for a, _ in edges} == {"hub1"}  # 49 parallel edges grouped
    assert "rank=same" in dot and "edge colours" in dot
    level = dot_from_file(str(EXAMPLES / "brief.pzs"))
    assert "edge colours" in level


def test_grouped_edges_keep_every_transition_of_a_partial_graph():
    from pzc.task.dot import grouped_edges

    compiled = pzc.pipeline.build(pzc.load(str(EXAMPLES / "recovery_dynamic.pzs")))
    task = compiled.switched
    graph = {"w1": {"w2": {}, "w3": {}}, "w2": {"w2": {}, "w3": {}}, "w3": {"w1": {}}}
    for name in ("w4", "w5", "w6", "w7"):
        graph[name] = {}
    hubs, edges = grouped_edges(type("T", (), {"modes": task.modes, "graph": graph})())
    assert [(h, p) for h, p, _ in hubs] == [("hub1", ("w1", "w2"))]
    reached = {(a, b) for a, h in edges if h == "hub1" for hh, b in edges if hh == "hub1"}
    reached |= {(a, b) for a, b in edges if "hub1" not in (a, b)}
    assert reached == {(a, b) for a in graph for b in graph[a]}


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")
def test_graph_output_draws_svg_and_png(tmp_path):
    from conftest import run_cli

    code, out, _ = run_cli("graph", str(EXAMPLES / "recovery_dynamic.pzs"), "--output", str(tmp_path / "g.svg"))
    assert code == 0 and out.startswith("digraph")
    assert "<svg" in (tmp_path / "g.svg").read_text()
    code, _, _ = run_cli("graph", str(EXAMPLES / "brief.pzs"), "--output", str(tmp_path / "g.png"))
    assert code == 0 and (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"


def test_graph_output_without_graphviz_is_a_usage_error(tmp_path, monkeypatch):
    from pzc.analysis.graph import render_dot

    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(UsageError, match="needs Graphviz's `dot` program"):
        render_dot("digraph {}", tmp_path / "g.svg")
    assert not (tmp_path / "g.svg").exists()
    render_dot("digraph {}", tmp_path / "g.dot")  # the text itself needs no Graphviz
    assert (tmp_path / "g.dot").read_text() == "digraph {}"


# ------------------------------------------------------------------ gait study
def _gait_example():
    spec = importlib.util.spec_from_file_location("gait_study_figures", ROOT / "examples" / "gait_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_gait_study_figures_have_plain_log_ticks_integer_counts_and_marked_misses():
    before = matplotlib.get_backend()
    g = _gait_example()
    rows54 = [{"samples": n, "angle_rad": a, "eps": e, "status": "optimal" if n == 40 and e >= 0.01 else "infeasible"}
              for n in (40, 10) for a in (0.06, 0.12) for e in (0.005, 0.01, 0.02)]
    rows55 = [{"task": task, "samples": n, "angle_rad": 0.12, "switches": None if n == 20 and task == "tight" else s}
              for task in ("loose", "tight") for n, s in ((20, 4), (40, 2), (80, 2))]
    fig54, fig55 = g.figures(rows54, rows55)
    for fig in (fig54, fig55):
        fig.canvas.draw()
    ax = fig54.axes[0]
    assert ax.get_yscale() == "log"
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and all(re.fullmatch(r"[0-9.]+", s) for s in labels), labels  # 0.010, not 10^-2
    assert not [t.get_text() for t in ax.get_yticklabels(minor=True) if t.get_text()]
    missed = [line for line in ax.lines if line.get_marker() == "x"]
    assert len(missed) == 1 and list(missed[0].get_xdata()) == [0.06, 0.12]  # N = 10 reaches neither
    tight = fig55.axes[1]
    assert [t.get_text() for t in tight.get_xticklabels() if t.get_text()] == ["20", "40", "80"]
    counts = [float(t.get_text().replace("\u2212", "-")) for t in tight.get_yticklabels() if t.get_text()]
    assert all(c == int(c) for c in counts)
    assert [list(line.get_xdata()) for line in tight.lines if line.get_marker() == "x"] == [[20]]
    assert matplotlib.get_backend() == before


def test_receding_plot_draws_each_loop_between_its_samples_from_the_continuous_model():
    """The receding plot's lines are the continuous model from each sample's state with
    that step's input held (eq 2.2): they pass through every sample and bend between them."""
    import pzc
    from pzc.analysis.receding import Disturbance, run_receding
    from pzc.analysis.receding.report import motion_between_samples, plot

    compiled = pzc.build(pzc.load(EXAMPLES / "receding.pzs"), "plus2")
    r = run_receding(compiled, Disturbance(offset_V=2.0))
    t, values = motion_between_samples(r, r.closed, per_step=12)
    assert len(t) == 12 * r.steps + 1 and t[-1] == pytest.approx(r.steps * r.sample_s)
    np.testing.assert_allclose(values[::12], r.closed.signals, rtol=1e-9, atol=1e-12)
    chords = (values[:-1:12] + values[12::12]) / 2  # straight lines between the samples
    assert np.max(np.abs(values[6::12] - chords)) > 1e-3 * np.max(np.abs(values))
    fig = plot(r)
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "closed loop"]
    assert len(lines) == 1 and len(lines[0].get_xdata()) == 12 * r.steps + 1
