"""The stored plans' packing (emit_c.pack_plans) and the C that reads them (PLAN_DECODE)
agree for every action width, also where 32 is not a multiple of the width (3 bits: 5 to
8 modes), which once split an action across two words."""
import shutil
import subprocess

import numpy as np
import pytest

from pzc.codegen.emit_c import PLAN_DECODE, pack_plans

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="host gcc not found")

PROGRAM = """#include <stdint.h>
#include <stdio.h>
#define PZC_STEPS {steps}
#define PZC_PLAN_BITS {bits}
#define PZC_PLAN_WORDS {words}
static const uint32_t pzc_plan[] = {{{table}}};
{decode}
int main(void)
{{
    int c, j;
    int8_t plan[PZC_STEPS];
    for (c = 0; c < {count}; ++c) {{
        for (j = 0; j < PZC_STEPS; ++j) printf("%d ", pzc_plan_action(c, j));
        pzc_write_plan(c, 1, 1, plan);  /* the remainder after step 0, as a law writes it */
        for (j = 0; j < PZC_STEPS - 1; ++j) printf("%d ", plan[j]);
        printf("\\n");
    }}
    return 0;
}}
"""


@pytest.mark.parametrize("bits,steps", [(1, 20), (2, 20), (3, 11), (3, 20), (3, 33), (4, 20), (5, 13)])
def test_c_reads_every_action_the_packer_stored(tmp_path, bits, steps):
    plans = np.random.default_rng(bits * 100 + steps).integers(0, 2 ** bits, size=(6, steps))
    table, words = pack_plans(plans.tolist(), steps, bits)
    assert words == -(-steps // (32 // bits)) and all(0 <= w < 2 ** 32 for w in table)
    source = tmp_path / "plans.c"
    source.write_text(PROGRAM.format(steps=steps, bits=bits, words=words, count=len(plans),
                                     table=", ".join(f"0x{w:08x}u" for w in table), decode=PLAN_DECODE))
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(tmp_path / "plans"), str(source)], check=True)
    out = subprocess.run([str(tmp_path / "plans")], capture_output=True, text=True, check=True).stdout
    decoded = np.array([[int(v) for v in line.split()] for line in out.splitlines()])
    assert (decoded[:, :steps] == plans).all()
    assert (decoded[:, steps:] == plans[:, 1:]).all()
