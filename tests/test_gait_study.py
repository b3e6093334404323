"""`python examples/gait_study.py --quick` (thesis Figs 5.4, 5.5) through the sweep."""
import csv
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_quick_study_writes_the_figures_and_shows_the_trends(tmp_path):
    spec = importlib.util.spec_from_file_location("gait_study_example", ROOT / "examples" / "gait_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "gait_study.csv")))
    assert (tmp_path / "fig5_4.png").stat().st_size > 5000 and (tmp_path / "fig5_5.png").stat().st_size > 5000
    sw = {(r["task"], r["samples"], float(r["angle_rad"])): r["switches"] for r in rows if r["figure"] == "5.5"}
    # Fig 5.5: the higher sample rate needs no more switches, the tighter box more
    assert int(sw[("loose", "40", 0.12)]) == 2 and int(sw[("loose", "20", 0.12)]) == 4
    assert int(sw[("tight", "40", 0.12)]) == 3 > int(sw[("loose", "40", 0.12)]) - 1
    # Fig 5.4: one charging at N = 40 reaches 0.06 rad within 0.01; at N = 10 not within 0.02
    feas = {(r["samples"], float(r["angle_rad"]), float(r["eps"])): r["status"] for r in rows if r["figure"] == "5.4"}
    assert feas[("40", 0.06, 0.01)] == "optimal" and feas[("40", 0.06, 0.005)] == "infeasible"
    assert all(feas[("10", a, e)] == "infeasible" for a in (0.06, 0.12, 0.18) for e in (0.005, 0.01, 0.02))
