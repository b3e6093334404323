"""`pzc sweep` / pzc.study: variations applied to the AST, checked points, rows equal to
direct compiles of hand-edited specs (inline and on two local Dask workers), zip vs
product, ranges, positioned errors with exit code 2, CSV and PNG output."""
from __future__ import annotations

import csv
import dataclasses
import json

import pytest

import pzc
from conftest import EXAMPLES, run_cli
from pzc.cli import main
from pzc.diagnostics import PzcError
from pzc.grammar.parser import parse
from pzc.grammar.printer import to_text
from pzc.study import plan, sweep
from pzc.study import paths
from pzc.study.run import result_row
from pzc.semantic.values import split_variation

TABLE21 = EXAMPLES / "table21.pzs"

THETA = "task.strict.final.theta.tolerance=0.03rad,0.01rad,5mrad"
OMEGA = "task.strict.final.omega.tolerance=50rad/s,20rad/s,20rad/s"
# (theta tolerance, omega tolerance) -> the optimum of the hand-edited strict task
PAIRS = [("0.03 rad", "50 rad/s"), ("0.01 rad", "20 rad/s"), ("5 mrad", "20 rad/s")]


def hand_edited(theta_tol: str, omega_tol: str) -> pzc.Result:
    text = TABLE21.read_text()
    strict = text.index("task strict {")
    head, tail = text[:strict], text[strict:]
    tail = tail.replace("theta 0.3 rad +- 0.01 rad", f"theta 0.3 rad +- {theta_tol}", 1)
    tail = tail.replace("omega 0 rad/s +- 20 rad/s", f"omega 0 rad/s +- {omega_tol}", 1)
    return pzc.compile(pzc.loads(head + tail, "edited.pzs"), task="strict", backend="highs")


@pytest.fixture(scope="module")
def direct():
    return [hand_edited(*p) for p in PAIRS]


@pytest.fixture(scope="module")
def inline():
    return sweep(TABLE21, [THETA, OMEGA], zipped=True, workers=1)


def _same(row, result):
    assert row["status"] == result.status == "optimal"
    assert row["checked"] and result.checked
    assert row["objective"] == pytest.approx(result.objective, rel=1e-9)
    assert row["energy_J"] == pytest.approx(result.energy_J, rel=1e-9)
    assert row["charges"] == result.charges
    assert row["power_W"] == pytest.approx(result.energy_J / (result.steps * result.sample_s))


def test_inline_rows_equal_direct_compiles_of_hand_edited_specs(inline, direct):
    assert [r["task.strict.final.theta.tolerance"] for r in inline.rows] == pytest.approx([0.03, 0.01, 0.005])
    assert [r["task.strict.final.theta.tolerance.given"] for r in inline.rows] == ["0.03rad", "0.01rad", "5mrad"]
    for row, result in zip(inline.rows, direct):
        _same(row, result)
    # the optima (unique in energy; cross-checked by enumeration in test_crosscheck):
    # the loose box needs one 20 V pulse, the strict boxes two
    assert [r["charges"] for r in inline.rows] == [1, 2, 2]
    assert inline.rows[0]["energy_J"] == pytest.approx(400.0533e-9, rel=1e-5)
    assert inline.rows[1]["energy_J"] == pytest.approx(800.0533e-9, rel=1e-5)
    assert inline.ok and inline.solved == 3


def test_two_local_dask_workers_give_the_same_rows(inline):
    remote = sweep(TABLE21, [THETA, OMEGA], zipped=True, workers=2)
    keys = ("point", "status", "checked", "objective", "energy_J", "charges", "power_W",
            "task.strict.final.theta.tolerance", "task.strict.final.omega.tolerance.given")
    assert [[r[k] for k in keys] for r in remote.rows] == [[r[k] for k in keys] for r in inline.rows]


def test_zip_and_product_counts():
    product = plan(TABLE21, [THETA, "task.strict.horizon=1.5ms,2ms"])
    assert len(product.points) == 6 and not product.zipped
    # the first variation varies slowest
    assert [p.values[1][1] for p in product.points[:2]] == ["1.5ms", "2ms"]
    assert product.points[1].spec.tasks["strict"].steps == 20
    assert product.points[0].spec.tasks["strict"].steps == 15  # derived values follow
    assert len(plan(TABLE21, [THETA, OMEGA], zipped=True).points) == 3
    with pytest.raises(PzcError, match="equal lengths"):
        plan(TABLE21, [THETA, "task.strict.horizon=1.5ms,2ms"], zipped=True)
    # a zip group (the tolerance pairs) times the other variations (Table 3.3's shape)
    pairs = ["task.strict.final.theta.tolerance", "task.strict.final.omega.tolerance"]
    grouped = plan(TABLE21, ["task.strict.horizon=1.5ms,2ms", THETA, OMEGA], zipped=[pairs])
    assert len(grouped.points) == 6 and grouped.combine == "groups"
    assert [(p.values[0][1], p.values[1][1], p.values[2][1]) for p in grouped.points[:4]] == [
        ("1.5ms", "0.03rad", "50rad/s"), ("1.5ms", "0.01rad", "20rad/s"),
        ("1.5ms", "5mrad", "20rad/s"), ("2ms", "0.03rad", "50rad/s")]
    with pytest.raises(PzcError, match="which no variation varies") as err:
        plan(TABLE21, [THETA, OMEGA], zipped=[["task.strict.final.theta.tolerence", pairs[1]]])
    assert "did you mean 'task.strict.final.theta.tolerance'" in err.value.first.help


def test_range_parsing():
    def given(arg):
        return [w.text for w in split_variation(arg).values]

    assert given("task.strict.horizon=1ms:3ms:0.5ms") == ["1ms", "1.5ms", "2ms", "2.5ms", "3ms"]
    assert given("task.strict.sample=0.1ms:0.3ms:0.1ms") == ["0.1ms", "0.2ms", "0.3ms"]  # stop kept
    assert given("task.strict.horizon=1:2:0.3ms") == ["1ms", "1.3ms", "1.6ms", "1.9ms"]
    assert given("task.strict.horizon=3ms:1ms:-1ms") == ["3ms", "2ms", "1ms"]
    assert given("task.strict.horizon=1ms:2000us:500us,4ms") == ["1ms", "1.5ms", "2ms", "4ms"]
    assert given("task.strict.minimize=energy,switches") == ["energy", "switches"]
    with pytest.raises(PzcError, match="step is zero"):
        split_variation("task.strict.horizon=1ms:3ms:0ms")
    with pytest.raises(PzcError, match="away from its stop"):
        split_variation("task.strict.horizon=1ms:3ms:-1ms")


def test_paths_reach_fields_labels_and_parts_and_edit_functionally():
    tree = parse(TABLE21.read_text(), str(TABLE21))
    span = split_variation("x=1V").path_span
    level = paths.resolve(tree, "circuit.onoff.level.on", span)
    assert level.kind == "quantity" and level.si_unit == "V" and level.attrs == ("voltage",)
    tol = paths.resolve(tree, "task.strict.final.theta.tolerance", span)
    edited = paths.apply(tree, tol, split_variation("x=5mrad").values[0])
    assert "theta 0.3 rad +- 0.01 rad" in to_text(tree)  # the original is unchanged
    strict = to_text(edited)[to_text(edited).index("task strict"):]
    assert "theta 0.3 rad +- 5 mrad" in strict
    box = pzc.loads(to_text(edited)).tasks["strict"].final[0]
    assert (box.signal, box.tolerance) == ("theta", pytest.approx(0.005))
    assert paths.resolve(tree, "task.strict.minimize", span).kind == "name"


def test_new_result_fields_are_picked_up(inline, direct):
    # fields Result does not have (yet): a dict of metrics and a scalar
    base = type(direct[0])
    Extended = dataclasses.make_dataclass(
        "Extended", [("probe_metrics", dict, dataclasses.field(default_factory=dict)),
                     ("probe_peak_V", float, 0.0)], bases=(base,))
    result = Extended(**dataclasses.asdict(direct[0]), probe_metrics={"recovered_J": 1.5e-9, "mode": "x"},
                      probe_peak_V=20.0)
    row = result_row(result)
    assert row["probe_metrics.recovered_J"] == 1.5e-9 and row["probe_peak_V"] == 20.0
    assert "probe_metrics.mode" not in row and "sequence" in row


def test_bad_path_exits_2_with_position_and_suggestion(tmp_path, capsys):
    out = tmp_path / "rows.csv"
    code = main(["sweep", str(TABLE21), "task.strict.final.theta.tolerence=0.01rad", "--workers", "1",
                 "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "<sweep argument>:1:25: error[E-path]" in err and "did you mean 'tolerance'?" in err
    assert "^^^^^^^^^" in err and not out.exists()
    assert main(["sweep", str(TABLE21), "circuit.onof.supply=10V", "--quiet", "--out", str(out)]) == 2
    assert "did you mean 'onoff'?" in capsys.readouterr().err


def test_wrong_unit_and_bad_point_exit_2(tmp_path, capsys):
    out = tmp_path / "rows.csv"
    code = main(["sweep", str(TABLE21), "task.strict.final.theta.tolerance=0.01rad,2nH", "--quiet",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "<sweep argument>:1:44: error[E-dimension]" in err
    assert "'nH' cannot be converted to rad" in err and not out.exists()
    # a value the language rejects at one point: positioned at the varied line of the file
    code = main(["sweep", str(TABLE21), "task.strict.horizon=1ms,1.25ms", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and f"{TABLE21}:38:14: error[E-horizon]" in err
    assert "sweep point task.strict.horizon=1.25ms" in err and not out.exists()
    # varying a block the solved task does not use would give identical rows
    assert main(["sweep", str(TABLE21), "--task", "strict", "task.loose.horizon=1ms", "--quiet",
                 "--out", str(out)]) == 2
    assert "solves task 'strict', not task 'loose'" in capsys.readouterr().err


def test_cli_writes_csv_png_and_json_only_stdout(tmp_path):
    out, png = tmp_path / "rows.csv", tmp_path / "plot.png"
    code, stdout, stderr = run_cli("sweep", TABLE21, THETA, "--workers", "1",
                                   "--vary", "task.strict.horizon=1ms,2ms", "--json",
                                   "--out", out, "--plot", png)
    assert code == 1, stderr  # 1 ms is infeasible for every box: exit 1
    doc = json.loads(stdout)  # fails if the progress bar (or a print) reached stdout
    assert doc["points"] == 6 and doc["combine"] == "product" and doc["zip_groups"] == []
    assert doc["statuses"] == {"infeasible": 3, "optimal": 3}
    assert doc["best"]["charges"] == 2 and doc["variations"][1]["si"] == [0.001, 0.002]
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and rows[1]["task.strict.horizon.given"] == "2ms"
    assert float(rows[1]["energy_J"]) == pytest.approx(800.0533e-9, rel=1e-5)  # omega +- 20 rad/s
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_existing_scheduler_address_runs_the_points(inline):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        remote = sweep(TABLE21, [THETA, OMEGA], zipped=True, scheduler=cluster.scheduler_address)
    assert [r["energy_J"] for r in remote.rows] == [r["energy_J"] for r in inline.rows]


def test_a_varied_reference_brings_its_block_into_the_study(tmp_path):
    spec = tmp_path / "two.pzs"
    spec.write_text(TABLE21.read_text() + "\ncircuit half {\n supply 20 V\n level off 0 V\n level on 10 V\n"
                    " off -> on charge\n on -> off drain\n}\n")
    study = plan(spec, ["task.strict.circuit=onoff,half", "circuit.half.supply=20V,30V"])
    assert [p.spec.tasks["strict"].circuit for p in study.points] == ["onoff", "onoff", "half", "half"]
    assert study.points[3].spec.circuits["half"].supply == 30.0
    with pytest.raises(PzcError, match="does not use circuit 'half'"):
        plan(spec, ["task.strict.horizon=2ms", "circuit.half.supply=20V,30V"])
