"""The command line: exit codes, JSON-only stdout, diagnostics without tracebacks, files,
and the conventions of issue 16 (--version, `-` for stdin, completion, help with defaults
and an example, exit 3 for a crash, Ctrl-C); in process, the real-process checks are in
test_cli_smoke.py."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil
import subprocess

import pytest

from conftest import EXAMPLES, ROOT, run_cli
from pzc.cli import main

BRIEF = EXAMPLES / "brief.pzs"


def test_bad_unit_exits_2_with_position_and_no_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.pzs"
    bad.write_text(BRIEF.read_text().replace("3.2e-6 N*m/rad", "3.2e-6 N*m/s"))
    assert main(["compile", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:5:24:" in err and "Traceback" not in err
    assert "N*m/rad" in err


def test_unknown_task_and_backend_are_usage_errors(capsys):
    assert main(["compile", str(BRIEF), "--task", "stpe"]) == 2
    assert "did you mean 'step'" in capsys.readouterr().err
    assert main(["compile", str(BRIEF), "--backend", "gurobi-direct"]) == 2


def test_missing_file_is_bad_input(capsys):
    assert main(["check", "no/such/file.pzs"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_infeasible_task_exits_1_with_a_diagnosis(tmp_path, capsys):
    spec = tmp_path / "far.pzs"
    spec.write_text(BRIEF.read_text().replace("theta 0.3 rad +- 0.03 rad", "theta 1.5 rad +- 0.03 rad"))
    assert main(["compile", str(spec), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == "infeasible"
    theta = next(r for r in doc["diagnosis"]["signals"] if r["signal"] == "theta")
    assert theta["reach_max"] < 1.47  # the box [1.47, 1.53] lies beyond the reachable range
    assert "theta" in doc["diagnosis"]["summary"]


def test_smallest_tolerance_factor_makes_the_task_feasible(tmp_path, capsys):
    text = BRIEF.read_text().replace("+- 0.03 rad", "+- 0.00001 rad").replace("+- 50 rad/s", "+- 0.01 rad/s")
    spec = tmp_path / "tight.pzs"
    spec.write_text(text)
    assert main(["compile", str(spec), "--json", "--backend", "enumerate"]) == 1
    factor = json.loads(capsys.readouterr().out)["diagnosis"]["tolerance_factor"]
    assert factor > 1
    widened = text.replace("+- 0.00001 rad", f"+- {0.00001 * factor * 1.001} rad").replace(
        "+- 0.01 rad/s", f"+- {0.01 * factor * 1.001} rad/s")
    spec.write_text(widened)
    assert main(["compile", str(spec), "--json", "--backend", "enumerate"]) == 0


def test_check_graph_emit_and_plot(tmp_path, capsys):
    assert main(["check", str(BRIEF)]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["graph", str(BRIEF)]) == 0
    dot = capsys.readouterr().out
    assert dot.startswith('digraph "onoff"') and '"off" -> "on" [label="charge\\n400 nJ"' in dot
    lp, png, ir = tmp_path / "m.lp", tmp_path / "p.png", tmp_path / "m.ir"
    assert main(["compile", str(BRIEF), "--emit", str(lp), "--plot", str(png)]) == 0
    assert lp.stat().st_size > 0 and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["compile", str(BRIEF), "--emit", str(ir)]) == 0
    assert ir.read_text().startswith("# pzc model of task 'step'") and "\nmodel step:" in ir.read_text()


def test_graph_labels_an_edge_energy_in_its_own_prefix(tmp_path, capsys):
    """400 nJ at 1 nF; the same edge at 2.5 uF draws 1 mJ and is labelled so, not in nJ."""
    spec = tmp_path / "big.pzs"
    spec.write_text((ROOT / "examples" / "table21.pzs").read_text().replace("capacitance 1 nF", "capacitance 2.5 uF"))
    assert main(["graph", str(spec)]) == 0
    assert '"off" -> "on" [label="charge\\n1 mJ"' in capsys.readouterr().out


@pytest.mark.parametrize("option", [["--transitions", "edgeflow"], ["--dynamics", "sparse"],
                                    ["--backend", "cvxpy"]])
def test_formulation_options_give_the_same_optimum(option, capsys):
    assert main(["compile", str(BRIEF), "--json", *option]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["charges"] == 1 and doc["energy_J"] == pytest.approx(4.000533333e-7, rel=1e-8)


def test_lqr_command_reports_both_controllers(capsys):
    assert main(["lqr", str(BRIEF), "--json", "--r", "1,100,10000"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 4 and any("on-off" in str(r.get("controller")) for r in rows)


def test_unscaled_model_is_still_verified_but_never_better(capsys):
    """Raw SI costs (4e-7 J) sit inside HiGHS's tolerances, so the unscaled model can
    return a worse sequence (docs/performance.md); it is still re-verified."""
    assert main(["compile", str(BRIEF), "--json"]) == 0
    scaled = json.loads(capsys.readouterr().out)
    main(["compile", str(BRIEF), "--json", "--no-scaling"])
    raw = json.loads(capsys.readouterr().out)
    if raw["status"] in ("optimal", "feasible"):
        assert raw["checked"] is True
        assert raw["energy_J"] >= scaled["energy_J"] * (1 - 1e-12)


# --------------------------------------------------------------- conventions (issue 16)

def test_version_is_the_installed_distributions():
    from importlib.metadata import version

    assert run_cli("--version") == (0, f"pzc {version('pzc')}\n", "")


def test_a_dash_reads_the_spec_from_standard_input(monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(BRIEF.read_text()))
    assert run_cli("check", "-") == (0, "<stdin>: ok — 3 actuator(s), 1 circuit(s), 1 task(s): step\n", "")
    monkeypatch.setattr("sys.stdin", io.StringIO(BRIEF.read_text()))
    code, dot, _ = run_cli("graph", "-")
    assert code == 0 and dot.startswith('digraph "onoff"')


@pytest.mark.parametrize("command", ["compile", "check", "graph", "lqr", "sweep", "power", "gait",
                                     "schedule", "simulate"])
def test_every_command_that_reads_a_spec_reads_standard_input(monkeypatch, command):
    monkeypatch.setattr("sys.stdin", io.StringIO("task t {\n    horizon 2 ms\n"))  # unfinished
    extra = ["task.t.horizon=1ms", "--quiet"] if command == "sweep" else []
    code, out, err = run_cli(command, "-", *extra)
    assert (code, out) == (2, "")
    assert err.startswith("<stdin>:2:17: error[E-syntax]: unexpected end of file\n"
                          "  |\n2 |     horizon 2 ms\n"), err


def test_diagnostics_of_standard_input_point_into_it(monkeypatch):
    bad = BRIEF.read_text().replace("3.2e-6 N*m/rad", "3.2e-6 N*m/s")
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(bad.encode())))  # with .buffer
    code, out, err = run_cli("compile", "-", "--json")
    assert (code, out) == (2, "")
    assert err.startswith("<stdin>:5:24: error[E-dimension]: wrong unit for stiffness")
    assert "5 |     stiffness   3.2e-6 N*m/s" in err  # the line, read from stdin, with carets


def test_a_sweep_reads_its_spec_from_standard_input(monkeypatch, tmp_path):
    monkeypatch.setattr("sys.stdin", io.StringIO((EXAMPLES / "table21.pzs").read_text()))
    out = tmp_path / "rows.csv"
    code, text, _ = run_cli("sweep", "-", "task.strict.horizon=2ms", "--workers", "1", "--quiet",
                            "--out", out)
    assert code == 0 and "1/1 points solved and verified" in text
    assert len(out.read_text().splitlines()) == 2


def test_an_error_outside_a_file_has_no_made_up_location():
    code, out, err = run_cli("check", "no/such/file.pzs")
    assert (code, out) == (2, "")
    assert err.startswith("pzc: error[E-io]: cannot read no/such/file.pzs: No such file")
    assert "<input>" not in err and ":0:0" not in err


@pytest.mark.parametrize("shell", ["bash", "zsh", "tcsh"])
def test_shell_completion_scripts_name_every_command(shell):
    from pzc.cli.parser import COMMANDS

    code, script, err = run_cli("completion", shell)
    assert code == 0 and err == ""
    assert all(name in script for name in COMMANDS) and "--backend" in script
    if shell == "bash":  # the spec arguments complete file names
        assert "_shtab_compgen_files" in script and "complete" in script


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_bash_completes_commands_options_choices_and_spec_files(tmp_path):
    script = tmp_path / "pzc.bash"
    script.write_text(run_cli("completion", "bash")[1])

    def complete(*words: str) -> list[str]:  # what bash offers for the last word
        previous = words[-2] if len(words) > 1 else "pzc"
        line = (f"source {script}; COMP_WORDS=(pzc {' '.join(repr(w) for w in words)}); "
                f"COMP_CWORD={len(words)}; _shtab_pzc pzc {words[-1]!r} {previous!r}; "
                'printf "%s\\n" "${COMPREPLY[@]}"')
        return subprocess.run(["bash", "-c", line], capture_output=True, text=True, cwd=ROOT).stdout.split()

    assert complete("com") == ["compile", "completion"]
    assert complete("compile", "--back") == ["--backend"]
    assert complete("compile", "--backend", "") == ["auto", "highs", "pyomo", "cvxpy", "enumerate", "osqp"]
    assert complete("check", "examples/bri") == ["examples/brief.pzs"]


def _subcommands():
    from pzc.cli.parser import make_parser

    return make_parser()._subparsers._group_actions[0].choices


def test_every_option_has_help_that_shows_its_default():
    for name, parser in _subcommands().items():
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if action.dest == "help":
                continue
            assert action.help, (name, action.dest)
            if action.option_strings and action.nargs != 0:  # flags are off unless given
                shown = " ".join(parser.formatter_class("pzc")._get_help_string(action).split())
                assert "default" in shown, (name, action.dest)
                assert shown.replace("%(default)s", str(action.default)) in text, (name, action.dest)


def test_every_command_shows_one_example_that_parses():
    from pzc.cli.parser import make_parser

    for name, parser in _subcommands().items():
        example = parser.format_help().split("example:\n")[1].strip()
        words = example.split("|")[-1 if example.startswith("cat ") else 0].split(">")[0].split()
        assert words[:2] == ["pzc", name], example
        assert make_parser([name]).parse_args(words[1:]).command == name


def _crash(*args, **kwargs):
    raise ZeroDivisionError("float division by zero")


@pytest.mark.parametrize("traceback", [[], ["--debug"], ["--verbose"], "PZC_TRACEBACK"])
def test_an_internal_error_is_one_line_and_exit_3(monkeypatch, traceback):
    import pzc.pipeline

    monkeypatch.setattr(pzc.pipeline, "build", _crash)
    if traceback == "PZC_TRACEBACK":
        monkeypatch.setenv("PZC_TRACEBACK", "1")
    else:
        monkeypatch.delenv("PZC_TRACEBACK", raising=False)
    code, out, err = run_cli("compile", BRIEF, *(traceback if isinstance(traceback, list) else []))
    assert (code, out) == (3, "")
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"pzc: internal error: ZeroDivisionError: float division by zero (spec {BRIEF})")
    assert "please report it" in last
    assert ("Traceback" in err) == bool(traceback)
    assert len(err.strip().splitlines()) == 1 or traceback


def test_ctrl_c_during_a_sweep_writes_exactly_the_finished_points(tmp_path, monkeypatch):
    import pzc.study

    @contextlib.contextmanager
    def interrupted_after_three(enabled=True, label="sweep"):
        def on_done(done, total, row):
            if done == 3:
                raise KeyboardInterrupt
        yield on_done

    monkeypatch.setattr(pzc.study, "progress_bar", interrupted_after_three)
    out = tmp_path / "rows.csv"
    code, text, err = run_cli("sweep", EXAMPLES / "table21.pzs", "task.strict.horizon=1.5ms:2.4ms:0.1ms",
                              "--workers", "1", "--out", out)
    assert code == 130
    assert err == f"pzc: interrupted: 3 of 10 points had finished; their rows are in {out}\n"
    rows = list(csv.DictReader(out.open()))
    assert [r["point"] for r in rows] == ["0", "1", "2"]
    assert [r["task.strict.horizon.given"] for r in rows] == ["1.5ms", "1.6ms", "1.7ms"]
    assert text.count("\n") == 4  # the table of the three finished points under its head


def test_ctrl_c_elsewhere_is_one_line_and_exit_130(monkeypatch):
    import pzc.semantic.load

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pzc.semantic.load, "loads", interrupted)  # what `pzc check` runs
    assert run_cli("check", BRIEF) == (130, "", "pzc: interrupted\n")
