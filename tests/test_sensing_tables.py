"""On-board update tables (thesis 4.4.2.4, Figs 4.9-4.11): exact intervals, JSON, C header."""
import itertools
import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import run_cli
from pzc.analysis.sensing import section_4_4
from pzc.analysis.sensing.onoff import onoff_closed_loop
from pzc.analysis.sensing.tables import (_affine_estimate, c_header, interval_table, sampled_table,
                                         table_json)
from pzc.analysis.sensing_solve import Resolver


@pytest.fixture(scope="module")
def case():
    p = section_4_4("check")
    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    return p, nominal


def _brute(p, xhat, m):
    Ak = [np.linalg.matrix_power(p.A, k) for k in range(m + 1)]
    gamma = np.stack([Ak[m - 1 - i] @ p.B for i in range(m)], axis=1) * p.u_on
    seqs = np.array(list(itertools.product((0, 1), repeat=m)))
    finals = xhat @ Ak[m].T + seqs @ gamma.T - p.x_d
    return seqs[np.argmin(np.einsum("si,ij,sj->s", finals, p.W, finals))]


def test_intervals_partition_the_axis_and_hold_the_brute_force_optimum(case):
    p, nominal = case
    table = interval_table(p, 16, 19, nominal)
    order = np.argsort(table.lower)
    lo, hi = table.lower[order], table.upper[order]
    assert lo[0] == -np.inf and hi[-1] == np.inf and np.all(lo[1:] == hi[:-1])
    assert table.probability.sum() == pytest.approx(1.0, abs=1e-12)
    base, slope, mean, sd = _affine_estimate(p, 16, 19, nominal)
    first, last = table.exact_range
    assert first < lo[1] and hi[-2] < last
    for a, b, seq in zip(lo, hi, table.sequences[order]):
        a, b = max(a, first), min(b, last)  # the partition is exact on the scanned range
        for y in (a + 1e-6 * (b - a), (a + b) / 2, b - 1e-6 * (b - a)):
            assert np.array_equal(_brute(p, base + y * slope, 6), seq)


def test_exact_probabilities_match_the_monte_carlo(case):
    """The sampled frequencies of the Monte Carlo's updates agree with the intervals'
    Gaussian probabilities within sampling error (Fig 4.10)."""
    p, nominal = case
    exact = interval_table(p, 16, 19, nominal)
    sampled = sampled_table(onoff_closed_loop(p, [16], nominal, 20000, rng=2, update_times=[19]))
    freq = {tuple(s): q for s, q in zip(*sampled.by_sequence())}
    for seq, prob in zip(*exact.by_sequence()):
        assert abs(freq.get(tuple(seq), 0.0) - prob) < 5 * np.sqrt(prob * (1 - prob) / 20000) + 1e-4


def test_table_sizes_for_the_thesis_case(case):
    """Check reading: 80 intervals at (16, 16) and 28 at (16, 19); 99 % coverage needs 40
    and 12 of them (the thesis counted 56 and 31 in a 1000-sample Monte Carlo)."""
    p, nominal = case
    t16, t19 = interval_table(p, 16, 16, nominal), interval_table(p, 16, 19, nominal)
    assert (t16.distinct, t19.distinct) == (80, 28)
    assert (t16.stored_for(0.99), t19.stored_for(0.99)) == (40, 12)
    data = table_json(t19, "single", "theta")
    assert data["rows_stored"] == 28 and data["bits"] == 6
    assert data["cumulative_probability"][-1] == pytest.approx(1.0)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")
def test_c_header_lookup_gives_the_same_update(case, tmp_path):
    p, nominal = case
    table = interval_table(p, 16, 19, nominal)
    (tmp_path / "t.h").write_text(c_header(table, "single", "theta", "rad"))
    base, slope, mean, sd = _affine_estimate(p, 16, 19, nominal)
    ys = mean + sd * np.linspace(-3, 3, 41)
    (tmp_path / "main.c").write_text("""#include <stdio.h>
#include <stdlib.h>
#include "t.h"
int main(int argc, char **argv) {
    for (int a = 1; a < argc; a++) {
        float y = strtof(argv[a], 0); int i = 0;
        while (i < PZC_SINGLE_COUNT - 1 && !(y < PZC_SINGLE_UPPER[i])) i++;
        printf("%u\\n", PZC_SINGLE_PATTERN[i]);
    }
    return 0;
}
""")
    subprocess.run(["gcc", "-O1", "-o", str(tmp_path / "lookup"), str(tmp_path / "main.c")], check=True)
    out = subprocess.run([str(tmp_path / "lookup"), *[f"{y:.9g}" for y in ys]], capture_output=True,
                         text=True, check=True).stdout.split()
    solver = Resolver(p.A, p.B, p.u_on, p.W, 6, p.x_d)
    want = solver.solve(base + np.outer(ys, slope)).sequences
    codes = want.astype(np.int64) @ (1 << np.arange(6))
    # float32 thresholds: a measurement within 1e-6 of an interval end may fall either side
    agree = [int(o) == int(c) for o, c in zip(out, codes)]
    assert sum(agree) >= len(agree) - 1


def test_cli_writes_table_header_and_plot(tmp_path):
    code, _, err = run_cli("schedule", "examples/sensing.pzs", "--task", "single", "--table",
                           tmp_path / "t.json", "--header", tmp_path / "t.h", "--table-plot",
                           tmp_path / "t.png")
    assert code == 0, err
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["measurement_step"] == 16 and data["rows_stored"] == 80
    assert "PZC_SINGLE_PATTERN[80]" in (tmp_path / "t.h").read_text()
    assert (tmp_path / "t.png").stat().st_size > 5000
