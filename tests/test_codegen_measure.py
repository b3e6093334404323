"""The measuring side of on-board laws (docs/onboard.md): the host build loaded with
ctypes, the cross-compilation for Cortex-M0+/M4 and its sections, the instruction
counts of the emulator, the certificate's figures and their null + reason when a tool is
missing. They run on the hand-written law of tests/codegen_fixture.py; the cross and
emulator tests are skipped, with the reason, where arm-none-eabi-gcc or unicorn is not
installed (README.md says how to install them)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import codegen_fixture as fx
from pzc.codegen import certificate, emulate, toolchain

CROSS_MISSING = toolchain.cross_missing_reason()
EMULATOR_MISSING = CROSS_MISSING or emulate.missing_reason()
needs_cross = pytest.mark.skipif(CROSS_MISSING is not None, reason=CROSS_MISSING or "")
needs_emulator = pytest.mark.skipif(EMULATOR_MISSING is not None, reason=EMULATOR_MISSING or "")
FORMATS = ("double", "float32", "q15")


def points(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n (k, x) points over the fixture's box |theta| < 1, |omega| < 2, some infeasible."""
    rng = np.random.default_rng(seed)
    return rng.integers(0, fx.STEPS, n), rng.uniform(-0.99, 0.99, (n, fx.NX)) * fx.SCALE


@pytest.fixture(params=FORMATS)
def law_dir(request, tmp_path):
    return fx.write_law(tmp_path / f"law-{request.param}", request.param)


def test_host_build_decides_as_the_law_in_numpy(law_dir):
    host = toolchain.HostLaw(law_dir)
    assert host.state_names == ("m.theta", "m.omega") and host.steps == fx.STEPS
    steps, states = points(400)
    decisions = [host.decide(int(k), x) for k, x in zip(steps, states)]
    expected = [fx.reference_decision(int(k), x) for k, x in zip(steps, states)]
    # q15 rounds the state to 1/32768 of its scale: compare away from the switching surfaces
    same = [d[0] == e[0] and (d[0] < 0 or d[1] == e[1]) for d, e in zip(decisions, expected)]
    assert sum(same) >= (400 if host.header.fmt != "q15" else 396)
    assert any(a == -1 for a, _ in decisions) and any(a >= 0 for a, _ in decisions)
    assert all(len(plan) == fx.STEPS - k for (a, plan), k in zip(decisions, steps))
    host.close()


def test_q15_states_are_scaled_and_saturated(tmp_path):
    host = toolchain.HostLaw(fx.write_law(tmp_path / "q", "q15"))
    assert host.header.fmt == "q15" and host.scale == (1, 2)
    assert host.encode([0.5, -1.0]) == [16384, -16384]
    assert host.encode([3.0, -9.0]) == [32767, -32768]


def test_a_missing_host_compiler_is_a_clear_usage_error(tmp_path, monkeypatch):
    law = fx.write_law(tmp_path / "law")
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(toolchain.ToolchainMissing, match="no host C compiler found .*no-such-cc"):
        toolchain.HostLaw(law)


def test_a_missing_cross_compiler_is_a_reason_and_nulls(tmp_path, monkeypatch):
    law = fx.write_law(tmp_path / "law")
    monkeypatch.setattr(toolchain, "CROSS_PREFIX", "no-such-arm-")  # as if not installed
    reason = toolchain.cross_missing_reason()
    assert reason.startswith("no-such-arm-gcc and no-such-arm-size not found on PATH")
    assert "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi" in reason
    with pytest.raises(toolchain.ToolchainMissing, match="no-such-arm-gcc"):
        toolchain.cross_compile(law, "cortex-m4", tmp_path)
    steps, states = points(5)
    measured = certificate.measure(law, steps, states)
    for figures in measured["targets"].values():
        assert figures == {**{k: None for k in ("text", "data", "bss", "instructions_worst",
                                                "instructions_mean")}, "reason": reason}
    assert measured["measured_with"]["arm-none-eabi-gcc"] is None
    assert measured["measured_with"]["reason"]["arm-none-eabi-gcc"] == reason


def test_a_directory_without_a_law_is_a_usage_error(tmp_path):
    with pytest.raises(toolchain.UsageError, match="pzc_law.h, pzc_law.c not found"):
        toolchain.HostLaw(tmp_path)
    with pytest.raises(toolchain.UsageError, match="not a directory"):
        toolchain.law_files(tmp_path / "nowhere")


def test_a_law_that_does_not_compile_shows_the_compiler_output(tmp_path):
    law = fx.write_law(tmp_path / "law")
    (law / "pzc_law.c").write_text("int pzc_law_decide(int k) { return k }\n")
    with pytest.raises(toolchain.BuildFailed, match="(?s)the host build of .*error: expected"):
        toolchain.HostLaw(law)


def test_thumb_instruction_lengths():
    # movs r0, #1 (16-bit); bl (32-bit, 0b11110 / 0b11111); vadd.f32 (32-bit, 0b11101); bx lr
    code = bytes.fromhex("0120" "00f000f8" "77ee877a" "7047")
    assert emulate.thumb_instructions(code) == 4


@needs_cross
def test_cross_sections_of_both_targets(tmp_path):
    law = fx.write_law(tmp_path / "law", "float32")
    builds = {t: toolchain.cross_compile(law, t, tmp_path) for t in toolchain.TARGETS}
    for b in builds.values():
        assert b.object_sections.text > 0 and b.object_sections.data == b.object_sections.bss == 0
        # the image adds the libgcc routines the law calls (soft double on both targets)
        assert b.image_sections.text > b.object_sections.text
    # the M0+ has no FPU: its image carries soft-float routines the M4F does not need
    assert builds["cortex-m0plus"].image_sections.text > builds["cortex-m4"].image_sections.text


@needs_emulator
@pytest.mark.parametrize("target", tuple(toolchain.TARGETS))
def test_emulated_decisions_equal_the_host_build(law_dir, tmp_path, target):
    host = toolchain.HostLaw(law_dir)
    emu = emulate.EmulatedLaw(toolchain.cross_compile(law_dir, target, tmp_path), host.header, host.scale)
    steps, states = points(60, seed=3)
    for k, x in zip(steps, states):
        d = emu.decide(int(k), x)
        action, plan = host.decide(int(k), x)
        assert d.action == action
        if action >= 0:
            assert list(d.plan) == plan
        assert 50 < d.instructions < 20_000 and 0 < d.stack_bytes < 1024
    host.close()


@needs_emulator
def test_block_counts_equal_a_per_instruction_hook_on_the_m0plus(tmp_path):
    """The block hook's count is the number of instructions a UC_HOOK_CODE hook sees
    (ARMv6-M has no IT block, so every issued instruction executes)."""
    from unicorn import UC_HOOK_CODE

    law = fx.write_law(tmp_path / "law", "double")
    host = toolchain.HostLaw(law)
    emu = emulate.EmulatedLaw(toolchain.cross_compile(law, "cortex-m0plus", tmp_path),
                              host.header, host.scale)
    seen = []
    emu.uc.hook_add(UC_HOOK_CODE, lambda uc, addr, size, user: seen.append(addr),
                    begin=toolchain.FLASH_BASE, end=toolchain.FLASH_BASE + toolchain.FLASH_SIZE - 1)
    for k, x in zip(*points(5, seed=4)):
        seen.clear()
        assert emu.decide(int(k), x).instructions == len(seen)


@needs_emulator
def test_certificate_figures_of_the_fixture_law(tmp_path):
    law = fx.write_law(tmp_path / "law", "float32")
    steps, states = points(50, seed=5)
    measured = certificate.measure(law, steps, states)
    part = {"spec": "fixture", "task": "t", "law": "receding", "format": "float32",
            "state": ["m.theta", "m.omega"], "box": {"m.theta": [-1, 1], "m.omega": [-2, 2]},
            "actions": ["off", "on"], "sequences": 4, "table_bytes": 4 * 3 + 8 * 4 * 6}
    cert = certificate.assemble(part, None, measured, exactness_reason="fixture law")
    path = certificate.write(tmp_path, cert)
    back = json.loads(path.read_text())
    assert list(back)[:9] == list(certificate.LAW_KEYS)
    assert back["exactness"] == {"points": None, "reason": "fixture law"}
    for name, fig in back["targets"].items():
        assert fig["points"] == 50 and fig["host_mismatches"] == 0
        assert fig["instructions_worst"] >= fig["instructions_mean"] > 0
        assert fig["ram"] == fig["data"] + fig["bss"] + fig["stack_bytes_worst"]
        assert fig["flash"] == fig["text"] + fig["data"]
    assert back["targets"]["cortex-m4"]["float_abi"].startswith("hard, fpv4-sp-d16")
    assert back["measured_with"]["arm-none-eabi-gcc"].startswith("arm-none-eabi-gcc")
    assert "reason" not in back["measured_with"]


@needs_cross
def test_without_the_emulator_the_sizes_stay_and_the_counts_are_null(tmp_path, monkeypatch):
    import sys

    law = fx.write_law(tmp_path / "law", "float32")
    monkeypatch.setitem(sys.modules, "unicorn", None)  # as if not installed
    reason = emulate.missing_reason()
    assert reason == ("the Python package unicorn is not installed; install the emulator with "
                      "pip install 'pzc[embedded]'")
    measured = certificate.measure(law, *points(5))
    for fig in measured["targets"].values():
        assert fig["text"] > 0 and fig["flash"] == fig["text"] + fig["data"]
        assert fig["instructions_worst"] is None and fig["instructions_mean"] is None
        assert fig["ram"] is None and fig["reason"] == reason
    assert measured["measured_with"]["unicorn"] is None
    assert measured["measured_with"]["reason"] == {"unicorn": reason}


@needs_emulator
def test_stack_window_gives_the_depth_of_the_whole_painted_stack(law_dir, tmp_path, monkeypatch):
    """Repainting and reading only the top of the stack (emulate.STACK_WINDOW) measures
    the depth the whole painted stack gives; a window smaller than the depth falls back
    to the whole stack and repaints it before the next call."""
    build = toolchain.cross_compile(law_dir, "cortex-m0plus", tmp_path)
    host = toolchain.HostLaw(law_dir)
    steps, states = points(20, seed=5)
    depths = {}
    for window in (emulate.STACK_WINDOW, emulate.STACK_GUARD + 8, 0x10000):
        monkeypatch.setattr(emulate, "STACK_WINDOW", window)
        emu = emulate.EmulatedLaw(build, host.header, host.scale)
        depths[window] = [emu.decide(int(k), x).stack_bytes for k, x in zip(steps, states)]
    host.close()
    assert len(set(map(tuple, depths.values()))) == 1 and max(depths[0x10000]) > emulate.STACK_GUARD + 8
