"""Results as notebook users expect them (issue 15 item 1): numpy arrays with a time
vector, ``plot(ax=...)`` returning the Figure, a short ``repr``, ``_repr_html_``,
``to_pandas()``; plot functions that return Figures and never switch matplotlib's
backend; wrong-typed arguments to the public API as PzcError."""
from __future__ import annotations

import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import pzc
from conftest import EXAMPLES, ROOT
from pzc.diagnostics import PzcError


@pytest.fixture(scope="module")
def brief():
    return pzc.compile(EXAMPLES / "brief.pzs")


@pytest.fixture(scope="module")
def circuit():
    return pzc.compile(EXAMPLES / "recovery_dynamic.pzs", "dynamic", backend="enumerate")


@pytest.fixture()
def svg_backend():
    """The process's backend set to svg for the test (as a notebook sets its own), restored after."""
    before = matplotlib.get_backend()
    matplotlib.use("svg")
    yield
    matplotlib.use(before)


# ------------------------------------------------------------------ arrays
def test_arrays_and_time_vector(brief):
    N, Ts = brief.steps, brief.sample_s
    assert (N, Ts) == (20, 100e-6)
    assert brief.t.shape == (N + 1,) and brief.t[0] == 0.0
    assert np.allclose(np.diff(brief.t), Ts) and brief.t[-1] == pytest.approx(N * Ts)
    assert brief.states.shape == (N + 1, 2) and brief.input_V.shape == (N,)
    assert list(brief.signals) == brief.signal_names == ["theta", "omega"]
    assert np.array_equal(brief.signals["omega"], brief.states[:, 1])
    assert brief.signals["theta"][-1] == pytest.approx(brief.final["theta"])
    assert len(brief.sequence) == N and brief.node_V == {}


def test_circuit_node_voltages(circuit):
    assert circuit.circuit_V.shape == (circuit.steps, 2)
    assert list(circuit.node_V) == ["u", "us"]
    assert np.array_equal(circuit.node_V["u"], circuit.input_V)
    assert circuit.objective_unit == "V" and circuit.objective == pytest.approx(circuit.node_V["us"][-1])


def test_json_contract_unchanged(brief):
    d = brief.to_dict()
    assert isinstance(d["states"], list) and d["states"][0] == brief.states[0].tolist()
    assert d["input_V"] == brief.input_V.tolist() and d["circuit_V"] == []
    assert pzc.Result(**d) == brief  # lists in, arrays held, the same document out


# ------------------------------------------------------------------ views
def test_repr_is_one_short_line(brief):
    text = repr(brief)
    assert "\n" not in text and len(text) < 200
    assert text == ("<pzc.Result task 'step': optimal, minimize energy = 400.1 nJ, 1 charging(s), "
                    "checked; 20 steps of 100 us, backend enumerate>")


def test_repr_html_holds_the_numbers(brief):
    html = brief._repr_html_()
    assert html.startswith("<table>") and html.count("<table>") == 2
    for text in ("optimal", "400.1 nJ", "1 / 2", "20 steps of 100 µs", "0.293685 rad",
                 "[0.27, 0.33]", "solve "):
        assert text in html
    assert "<td>theta</td><td>0.293685 rad</td><td>[0.27, 0.33]</td><td>yes</td>" in html


def test_to_pandas_columns(brief, circuit):
    pytest.importorskip("pandas")
    df = brief.to_pandas()
    assert list(df.columns) == ["theta", "omega", "mode", "input_V"]
    assert df.index.name == "t_s" and np.allclose(df.index, brief.t)
    assert np.array_equal(df["theta"].to_numpy(), brief.signals["theta"])
    assert df["mode"].iloc[:-1].tolist() == brief.sequence and df["mode"].isna().iloc[-1]
    assert np.isnan(df["input_V"].iloc[-1]) and np.array_equal(df["input_V"].to_numpy()[:-1], brief.input_V)
    assert list(circuit.to_pandas().columns)[-2:] == ["u_V", "us_V"]


def test_to_pandas_without_pandas_says_how_to_install(brief, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'pzc\[pandas\]'"):
        brief.to_pandas()


# ------------------------------------------------------------------ plots
def test_plot_returns_a_figure_and_takes_ax(brief, svg_backend, tmp_path):
    fig = brief.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    assert [a.get_ylabel() for a in fig.axes] == ["theta [rad]", "omega [rad/s]", "voltage [V]"]
    mine = Figure()
    ax = mine.subplots()
    assert brief.plot(ax=ax, signals=["theta"]) is mine
    samples = next(line for line in ax.lines if line.get_label() == "samples")
    assert np.array_equal(samples.get_ydata(), brief.signals["theta"])
    brief.plot(path=tmp_path / "r.svg")
    assert (tmp_path / "r.svg").read_text().lstrip().startswith("<?xml")
    assert matplotlib.get_backend() == "svg"


def test_plot_with_wrong_axes_is_a_pzc_error(brief):
    ax = Figure().subplots()
    with pytest.raises(PzcError, match=r"expected 3 matplotlib Axes \(one per panel\), got 1"):
        brief.plot(ax=ax)
    with pytest.raises(PzcError, match="names no panel"):
        brief.plot(signals=["phi"])


def test_every_plot_function_returns_a_figure_and_leaves_the_backend(svg_backend, circuit, tmp_path):
    from pzc.analysis.power import frequency, plots as power_plots, solar
    from pzc.analysis.sensing import section_4_4
    from pzc.analysis.sensing import plots as sensing_plots
    from pzc.analysis.sensing.responses import plot_responses
    from pzc.analysis.sensing.tables import UpdateTable, plot_table
    from pzc.report import plot

    plant = section_4_4("printed", 10.0)
    array = solar.fit_to_mpps().array
    dv = np.linspace(0.1, 1.5, 4)
    xs = np.zeros((plant.N + 1, 2))
    table = UpdateTable(16, 19, np.array([[0, 1], [1, 0]]), np.array([0.7, 0.3]))
    figures = {
        "report.plot": plot(circuit),
        "plot_single_measurement": sensing_plots.plot_single_measurement(plant),
        "plot_two_measurements": sensing_plots.plot_two_measurements(plant),
        "plot_full_measurement_mc": sensing_plots.plot_full_measurement_mc(np.ones(3), np.ones(3)),
        "plot_responses": plot_responses({"sample": 0, "states": {"open loop": xs}}, None, 1e-4),
        "plot_table": plot_table(table, tmp_path / "table.png"),
        "plot_iv_pv": power_plots.plot_iv_pv([solar.curves(array, 200.0, 20)]),
        "plot_frequency_vs_half_width": power_plots.plot_frequency_vs_half_width(
            [frequency.frequency_vs_half_width(array, 200.0, dv)]),
        "plot_max_frequency_vs_lux": power_plots.plot_max_frequency_vs_lux(
            frequency.max_frequency_vs_lux(array, [200.0, 400.0], dv)),
    }
    assert {name: type(f) for name, f in figures.items()} == {name: Figure for name in figures}
    assert (tmp_path / "table.png").read_bytes()[:4] == b"\x89PNG"
    assert matplotlib.get_backend() == "svg"


def test_the_issue_reproducer_keeps_the_svg_backend(tmp_path):
    """issue 15: `pzc.report.plot` switched the process's backend to Agg."""
    code = ("import matplotlib; matplotlib.use('svg'); import pzc; from pzc.report import plot; "
            f"plot(pzc.compile('examples/brief.pzs'), {str(tmp_path / 'r.png')!r}); "
            "print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "svg"
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"


def test_no_module_of_pzc_selects_a_backend():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "pzc").rglob("*.py")
                 if "matplotlib.use(" in p.read_text(encoding="utf-8")
                 or "import matplotlib.pyplot" in p.read_text(encoding="utf-8")]
    assert offenders == []


# ------------------------------------------------------------------ wrong-typed arguments
class TransferFunction:
    """Stands in for python-control's (not a dependency): what a user might pass."""


TransferFunction.__module__ = "control.xferfcn"


@pytest.mark.parametrize("call, message", [
    (lambda: pzc.compile(TransferFunction()),
     "pzc.compile(spec): expected a checked Spec (pzc.load / pzc.loads) or the path of a .pzs file, "
     "got control.TransferFunction"),
    (lambda: pzc.loads(object()), "pzc.loads(source): expected the .pzs text as a str, got object"),
    (lambda: pzc.loads(b"actuator a {}"), "pzc.loads(source): expected the .pzs text as a str, got bytes"),
    (lambda: pzc.loads("", file=3), "pzc.loads(file=...): expected the name diagnostics give the text, a str, got int"),
    (lambda: pzc.load(3.5), "pzc.load(path): expected the path of a .pzs file (str or os.PathLike), got float"),
    (lambda: pzc.compile(EXAMPLES / "brief.pzs", task=1),
     "pzc.compile(task=...): expected a task name (str) or None for the file's first task, got int"),
    (lambda: pzc.compile(EXAMPLES / "brief.pzs", backend=None),
     'pzc.compile(backend=...): expected a back end name, e.g. "auto" or "highs", got NoneType'),
    (lambda: pzc.compile(EXAMPLES / "brief.pzs", solve_options={"time_limit": 3}),
     "pzc.compile(solve_options=...): expected a pzc.solvers.SolveOptions or None, got dict"),
    (lambda: pzc.build("examples/brief.pzs"),
     "pzc.build(spec): expected a checked Spec (from pzc.load or pzc.loads), got str"),
    (lambda: pzc.solve(pzc.load(EXAMPLES / "brief.pzs")),
     "pzc.solve(compiled): expected the Compiled of pzc.build(spec, task), got pzc.Spec"),
], ids=["compile-tf", "loads-object", "loads-bytes", "loads-file", "load-float", "compile-task",
        "compile-backend", "compile-options", "build-path", "solve-spec"])
def test_wrong_typed_arguments_are_pzc_errors(call, message):
    from pzc.diagnostics import render_all

    with pytest.raises(PzcError) as caught:
        call()
    (diag,) = caught.value.diagnostics
    assert diag.code.value == "E-api-argument" and diag.message == message
    assert diag.expected and message in render_all(caught.value.diagnostics, {})


# ------------------------------------------------------------------ the other results
def _checks_views(obj, html_has, repr_has, columns, axes, tmp_path):
    """The views every result offers: short repr, HTML table, DataFrame, Figure."""
    text = repr(obj)
    assert "\n" not in text and len(text) < 240 and repr_has in text
    html = obj._repr_html_()
    assert html.startswith("<table>") and all(h in html for h in html_has)
    if columns is not None and _has_pandas():
        assert list(obj.to_pandas().columns)[:len(columns)] == columns
    fig = obj.plot(path=tmp_path / "view.png")
    assert isinstance(fig, Figure) and len(fig.axes) == axes
    assert (tmp_path / "view.png").read_bytes()[:4] == b"\x89PNG"
    mine = Figure().subplots(axes, 1, squeeze=False)[:, 0]
    assert obj.plot(ax=mine) is mine[0].figure
    return fig


def _has_pandas() -> bool:
    try:
        import pandas  # noqa: F401
    except ImportError:
        return False
    return True


def test_sweep_result_views(svg_backend, tmp_path):
    from pzc.study import sweep

    study = sweep(EXAMPLES / "table21.pzs", ["task.strict.final.theta.tolerance=0.03rad,0.01rad"], workers=1)
    _checks_views(study, ["0.03rad", "800.1 nJ", "400 µW", "2/2 points solved"], "2/2 points solved",
                  ["point", "task.strict.final.theta.tolerance"], 2, tmp_path)  # energy, power
    assert np.allclose(study.column("energy_J"), [r["energy_J"] for r in study.rows])
    assert matplotlib.get_backend() == "svg"


def test_receding_result_views(svg_backend, tmp_path):
    from pzc.analysis.receding import Disturbance, run_receding

    r = run_receding(pzc.build(pzc.load(EXAMPLES / "receding.pzs")), Disturbance(offset_V=2.0))
    assert r.t.shape == (r.steps + 1,) and np.allclose(np.diff(r.t), r.sample_s)
    _checks_views(r, ["open loop", "closed loop", "offset +2 V"], "closed loop inside",
                  ["open_y", "open_ydot", "open_mode", "open_input_V", "closed_y"], 3, tmp_path)
    if _has_pandas():
        df = r.to_pandas()
        assert np.array_equal(df["closed_y"].to_numpy(), r.closed.signals[:, 0]) and np.allclose(df.index, r.t)


def test_robust_outcome_views(svg_backend, tmp_path):
    from pzc.analysis.robust_compile import compile_robust

    text = (EXAMPLES / "brief.pzs").read_text()
    text = text.replace("stiffness   3.2e-6 N*m/rad", "stiffness   3.2e-6 N*m/rad +- 2 %").replace(
        "    minimize energy             #", "    robust   samples 40\n    minimize energy             #")
    result, out = compile_robust(pzc.loads(text, "brief_robust.pzs"), "step")
    assert out.status == "robust" and result.robust["status"] == "robust"
    _checks_views(out, ["robust after", " nJ", "40/40 inside"], f"robust after {len(out.rounds)} round(s)",
                  ["systems", "status", "objective", "worst_violation", "added"], 3, tmp_path)  # theta, omega, input
    if _has_pandas():
        assert out.to_pandas()["systems"].tolist() == [r.systems for r in out.rounds]


def test_schedule_views(svg_backend, tmp_path):
    """A Schedule of the thesis case 4.4.2.1 from its parts (the Monte Carlo kept small)."""
    from pzc.analysis.sensing import section_4_4
    from pzc.analysis.sensing.onoff import onoff_closed_loop, open_loop
    from pzc.analysis.sensing.reduced import scan
    from pzc.analysis.sensing.schedule import Schedule
    from pzc.analysis.sensing_solve import Resolver

    p = section_4_4("check")
    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    found = scan(p, 1)
    mc = onoff_closed_loop(p, [16], nominal, 200, rng=2, update_times=[16])
    schedule = Schedule(p, nominal, found, (16,), (16,), found.value(16), mc,
                        float(open_loop(p, nominal, 200, rng=2).mean()), 200, 2)
    _checks_views(schedule, ["measurement times (steps)", "<td>16</td>", "eq 4.12", "200 samples"],
                  "measure at 16, update at 16", ["T_l1", "objective"], 1, tmp_path)
    if _has_pandas():
        assert np.array_equal(schedule.to_pandas()["objective"].to_numpy(), found.objective)


def test_power_report_views(svg_backend, tmp_path):
    import json

    from pzc.analysis.power.from_spec import report
    from pzc.report.strict_json import dumps

    rep = report(pzc.load(EXAMPLES / "power.pzs").powers["thesis"])
    assert isinstance(rep, dict) and json.loads(dumps(rep))["storage"]["chargings"] == 27
    _checks_views(rep, ["chargings", "27"], "27 chargings per window", ["section", "quantity", "value"], 2, tmp_path)


def test_an_infeasible_result_has_empty_arrays_and_still_shows(svg_backend):
    r = pzc.compile(EXAMPLES / "table21.pzs", "too_short", backend="enumerate", diagnose=False)
    assert r.status == "infeasible" and r.sequence == []
    assert r.t.shape == (r.steps + 1,) and r.states.shape == (0, 2) and r.input_V.shape == (0,)
    assert "infeasible" in repr(r) and "infeasible" in r._repr_html_()
    assert len(r.plot().axes) == 3
    if _has_pandas():
        df = r.to_pandas()
        assert len(df) == r.steps + 1 and df["theta"].isna().all()
