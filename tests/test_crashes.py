"""Issue 11 item 2: inputs that used to end in a Python traceback. Each gives a clear
message and the documented exit code (0 answered, 2 bad usage, 130 interrupted) and
loses no finished work: output paths are checked before any solve and written
atomically; Ctrl-C during a sweep keeps the finished points."""
from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pzc.pipeline
from pzc.cli import main

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
TABLE21 = EXAMPLES / "table21.pzs"

POWER_ZERO_LOSS = """power zero {
    storage   1 uF
    window    18 V .. 19 V
    loss      0 J
    load      1 nF
    light     200 lux
}
"""

POWER_ABOVE_VOC = """power above {
    storage   1 uF
    window    25 V .. 30 V
    loss      600 nJ
    load      1 nF
    light     200 lux
}
"""


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def run_json(capsys, argv) -> tuple[int, dict]:
    code = main(argv + ["--json"])
    return code, json.loads(capsys.readouterr().out)


# --- pzc power / pzc gait ---------------------------------------------------------------

def test_power_with_zero_loss_and_light_gives_finite_rates(tmp_path, capsys):
    """Zero switching loss is physical: a charging then costs the charge sharing alone."""
    spec = write(tmp_path, "zero.pzs", POWER_ZERO_LOSS)
    code, rep = run_json(capsys, ["power", spec])
    assert code == 0
    assert rep["storage"]["chargings"] == 54 == rep["storage"]["ideal_chargings"]  # 1 uF, 19 -> 18 V, 1 nF
    solar = rep["solar"]
    assert solar["recharges_window"] and solar["chargings"] == 54
    assert solar["recharge_s"] == pytest.approx(1.2245, rel=1e-3)
    assert solar["frequency_per_s"] == pytest.approx(54 / solar["recharge_s"])  # about 44.1 per s
    assert solar["frequency_if_loss_is_the_whole_cost_per_s"] is None  # that reading needs a loss
    assert main(["power", spec]) == 0
    out = capsys.readouterr().out
    assert "54 chargings: 44.1 chargings/s (no switching loss" in out


def test_power_window_above_the_open_circuit_voltage_says_solar_cannot_recharge_it(tmp_path, capsys):
    spec = write(tmp_path, "above.pzs", POWER_ABOVE_VOC)
    code, rep = run_json(capsys, ["power", spec])
    assert code == 0
    solar = rep["solar"]
    assert solar["recharges_window"] is False and solar["recharge_s"] is None
    assert solar["frequency_per_s"] == 0.0
    assert solar["open_circuit_V"] == pytest.approx(21.79, abs=0.01)
    assert solar["note"].startswith("solar cannot recharge this window: the array's open-circuit "
                                    "voltage at 200 lux is 21.79 V, not above the window's top 30 V")
    assert rep["storage"]["chargings"] == 101  # the storage side is answered as usual
    assert main(["power", spec]) == 0
    assert "solar alone: 0 chargings/s - solar cannot recharge this window" in capsys.readouterr().out


def test_gait_with_a_window_above_the_open_circuit_voltage_falls_back_to_the_battery(tmp_path, capsys):
    text = (EXAMPLES / "tripod.pzs").read_text()
    text = text.replace("window    18.2 V .. 19.6 V", "window    25 V .. 30 V")
    spec = write(tmp_path, "tripod_above.pzs", text)
    code, rep = run_json(capsys, ["gait", spec, "--name", "slow"])
    assert code == 0
    assert rep["solar_chargings_per_s"] == 0.0 and rep["source"] == "battery"
    assert rep["solar_note"].startswith("solar cannot recharge this window")
    assert main(["gait", spec, "--name", "slow"]) == 0
    assert "solar 0/s (cannot recharge the storage window)" in capsys.readouterr().out


@pytest.mark.parametrize("name, hint", [("foo", "known back ends: highs, pyomo"),
                                        ("higs", "did you mean 'highs'?")])
def test_gait_unknown_backend_is_a_usage_error_with_close_matches(monkeypatch, capsys, name, hint):
    monkeypatch.setattr(pzc, "compile", _no_work)
    assert main(["gait", str(EXAMPLES / "tripod.pzs"), "--backend", name]) == 2
    err = capsys.readouterr().err
    assert f"--backend: unknown back end '{name}'; {hint}" in err and "Traceback" not in err


# --- pzc lqr --r -------------------------------------------------------------------------

def _no_work(*args, **kwargs):
    raise AssertionError("a bad argument must be refused before any work")


@pytest.mark.parametrize("r, bad", [("0", "0"), ("-1", "-1"), ("1,0", "0"), ("10,-2.5", "-2.5"),
                                    ("nan", "nan"), ("inf", "inf")])
def test_lqr_nonpositive_r_is_a_usage_error_before_the_solve(monkeypatch, capsys, r, bad):
    monkeypatch.setattr(pzc.pipeline, "solve", _no_work)
    assert main(["lqr", str(TABLE21), "--r", r]) == 2
    err = capsys.readouterr().err
    assert f"--r '{r}': the LQR weight '{bad}' is not allowed; expected a finite number r > 0" in err


# --- output paths: checked before any work -----------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["compile", TABLE21, "--plot", "x.jpgx"],
     "--plot 'x.jpgx': '.jpgx' is not a supported format (did you mean '.jpg'"),
    (["compile", TABLE21, "--plot", "nodir/x.png"], "--plot 'nodir/x.png': the directory "),
    (["compile", TABLE21, "--plot", "x"], "--plot 'x': the file name has no extension"),
    (["compile", TABLE21, "--emit", "model.xyz"], "--emit 'model.xyz': '.xyz' is not a supported "
     "format; expected a model file ending in .lp, .mps, .ir"),
    (["compile", TABLE21, "--emit", "nodir/model.lp"], "--emit 'nodir/model.lp': the directory "),
    (["simulate", EXAMPLES / "receding.pzs", "--plot", "nodir/sim.png"], "--plot 'nodir/sim.png'"),
    (["sweep", TABLE21, "task.strict.horizon=2ms,3ms", "--out", "rows.txt"],
     "--out 'rows.txt': '.txt' is not a supported format; expected a CSV table file ending in .csv"),
    (["sweep", TABLE21, "task.strict.horizon=2ms,3ms", "--plot", "nodir/s.png"], "--plot 'nodir/s.png'"),
    (["schedule", EXAMPLES / "sensing.pzs", "--table", "table.txt"], "expected a JSON file ending in .json"),
    (["schedule", EXAMPLES / "sensing.pzs", "--header", "t.c"], "expected a C header file ending in .h"),
    (["schedule", EXAMPLES / "sensing.pzs", "--responses", "r.pnj"], "--responses 'r.pnj'"),
    (["schedule", EXAMPLES / "sensing.pzs", "--full-measurement", "nodir/f.png"], "--full-measurement"),
    (["schedule", EXAMPLES / "sensing.pzs", "--table-plot", "p.png.bak"], "--table-plot 'p.png.bak'"),
    (["schedule", EXAMPLES / "sensing.pzs", "--plot", "nodir/p.svg"], "--plot 'nodir/p.svg'"),
    (["power", EXAMPLES / "power.pzs", "--plot", "afile.txt"], "exists and is not a directory"),
])
def test_bad_output_paths_are_usage_errors_before_any_work(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile.txt").write_text("not a directory")
    for name in ("load", "build", "solve", "compile"):
        monkeypatch.setattr(pzc.pipeline, name, _no_work)
    monkeypatch.setattr(pzc, "compile", _no_work)
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]  # nothing written


def test_plot_formats_follow_matplotlib(tmp_path, capsys):
    from pzc.outputs import plot_formats

    formats = plot_formats()
    assert {".png", ".svg", ".pdf", ".jpg"} <= set(formats) and ".pgf" not in formats  # pgf needs TeX
    assert main(["compile", str(TABLE21), "--plot", str(tmp_path / "run.svg")]) == 0
    assert (tmp_path / "run.svg").read_text().lstrip().startswith("<?xml")
    assert [p.name for p in tmp_path.iterdir()] == ["run.svg"]  # no temporary file left


def test_power_plot_directory_may_be_created(tmp_path, capsys):
    target = tmp_path / "figs"
    assert main(["power", str(EXAMPLES / "power.pzs"), "--plot", str(target)]) == 0
    assert sorted(p.name for p in target.iterdir()) == ["fig5_3.png", "fig5_6.png", "fig5_7.png"]


def test_a_failed_write_leaves_neither_the_file_nor_a_temporary(tmp_path):
    from pzc.outputs import atomic_path, save_figure, write_text

    class Broken:
        def savefig(self, path, **kw):
            Path(path).write_bytes(b"half a plot")
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        save_figure(Broken(), tmp_path / "plot.png")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "table.json") as tmp:
            tmp.write_text("{")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    write_text(tmp_path / "old.csv", "a\n1\n")
    with pytest.raises(RuntimeError):
        save_figure(Broken(), tmp_path / "old.csv")  # an existing file is kept whole
    assert [p.name for p in tmp_path.iterdir()] == ["old.csv"]
    assert (tmp_path / "old.csv").read_text() == "a\n1\n"
    assert (tmp_path / "old.csv").stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# --- Ctrl-C --------------------------------------------------------------------------------

SWEEP = ["sweep", str(TABLE21), "task.strict.horizon=1.5ms:2.4ms:0.1ms"]  # 10 points


def _interrupt_after(monkeypatch, points: int) -> None:
    """Ctrl-C (a KeyboardInterrupt in the main thread) as the given point completes."""
    import pzc.study

    @contextlib.contextmanager
    def progress_bar(enabled=True, label="sweep"):
        def on_done(done, total, row):
            if done == points:
                raise KeyboardInterrupt

        yield on_done

    monkeypatch.setattr(pzc.study, "progress_bar", progress_bar)


def _csv_rows(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_during_a_sweep_keeps_the_finished_points(tmp_path, monkeypatch, capsys, workers):
    _interrupt_after(monkeypatch, 2)
    out, plot = tmp_path / "rows.csv", tmp_path / "rows.png"
    code = main(SWEEP + ["--workers", workers, "--out", str(out), "--plot", str(plot), "--json"])
    captured = capsys.readouterr()
    assert code == 130
    assert captured.err.strip() == (f"pzc: interrupted: 2 of 10 points had finished; their rows are in "
                                    f"{out}, the plot in {plot}")
    summary = json.loads(captured.out)
    assert summary["interrupted"] is True and summary["points"] == 2
    rows = _csv_rows(out)
    assert len(rows) == 2 and all(r["status"] == "optimal" for r in rows)
    assert [r["point"] for r in rows] == [str(r["point"]) for r in summary["rows"]]
    assert plot.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.csv", "rows.png"]


def test_ctrl_c_elsewhere_is_one_line_and_exit_130(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pzc.pipeline, "solve", interrupted)
    assert main(["compile", str(TABLE21)]) == 130
    captured = capsys.readouterr()
    assert captured.err == "pzc: interrupted\n" and captured.out == ""


def _spawned_mask() -> None:
    print([line for line in Path("/proc/self/status").read_text().splitlines()
           if line.startswith("SigBlk")][0], flush=True)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the signal mask from /proc")
def test_local_workers_are_spawned_with_sigint_blocked(capfd):
    """So a terminal's Ctrl-C, sent to the whole process group, gives them no traceback."""
    import multiprocessing
    import threading

    from pzc.util.parallel import _spawned_without_sigint

    before = signal.getsignal(signal.SIGINT)  # default_int_handler; SIG_IGN under `nohup ... &`

    def spawn():  # Dask spawns its workers from a thread of its own
        proc = multiprocessing.get_context("spawn").Process(target=_spawned_mask)
        proc.start()
        proc.join()

    with _spawned_without_sigint():
        thread = threading.Thread(target=spawn)
        thread.start()
        thread.join()
    mask = int(capfd.readouterr().out.split()[-1], 16)
    assert mask & (1 << (signal.SIGINT - 1))
    assert signal.getsignal(signal.SIGINT) is before  # ours unchanged


@pytest.mark.slow
def test_sigint_to_the_process_group_of_a_two_worker_sweep(tmp_path):
    """The real thing: Ctrl-C as a terminal sends it, to pzc and its Dask workers at once.
    Whatever the number of points finished by then, the one stderr line says it and the
    CSV holds exactly those rows."""
    out = tmp_path / "rows.csv"
    argv = [sys.executable, "-m", "pzc.cli", "sweep", str(TABLE21), "task.strict.horizon=1.5ms:6ms:0.1ms",
            "--workers", "2", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                            start_new_session=True)
    try:
        _wait_for_workers(proc.pid, 2)
        time.sleep(3)  # let them solve some points; the assertions hold for any number
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    err = stderr.decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pzc: interrupted"), err
    if "nothing written" in lines[0] or lines[0] == "pzc: interrupted":
        assert not out.exists()
    else:
        assert len(_csv_rows(out)) == int(lines[0].split()[2])


def _wait_for_workers(pid: int, count: int, timeout: float = 240) -> None:
    """Until ``count`` Dask worker processes (multiprocessing spawns) run under ``pid``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = subprocess.run(["pgrep", "-P", str(pid), "-f", "spawn_main"], capture_output=True,
                               text=True).stdout.split()
        if len(found) >= count:
            return
        time.sleep(0.2)
    raise AssertionError("the local Dask workers did not start")
