"""The examples ship with the package (issue 15 item 6): `pzc examples` lists every spec and
script with a one-line description and copies them, refusing to overwrite without --force;
pyproject's package data and importlib.resources see the same files as examples/."""
from __future__ import annotations

import sys

from conftest import EXAMPLES, ROOT, run_cli

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib


def test_package_data_holds_every_example():
    from importlib import resources

    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"][
        "package-data"]["pzc"]
    covered = {p.name for pattern in patterns for p in (ROOT / "pzc").glob(pattern)}
    assert covered == {p.name for p in EXAMPLES.iterdir() if p.is_file()}
    shipped = resources.files("pzc") / "examples"
    assert (shipped / "brief.pzs").read_text(encoding="utf-8") == (EXAMPLES / "brief.pzs").read_text(
        encoding="utf-8")


def test_examples_lists_each_file_with_one_line():
    code, out, err = run_cli("examples")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert [line.split()[0] for line in lines] == sorted(p.name for p in EXAMPLES.glob("*.p[zy]*"))
    assert "brief.pzs              Thesis Table 2.1, simulation system" in lines
    assert all(len(line.split(None, 1)) == 2 for line in lines)  # every file has a description


def test_copy_then_refuse_then_force(tmp_path):
    target = tmp_path / "ex"
    code, out, _ = run_cli("examples", "--copy", target)
    assert code == 0 and out.startswith(f"copied {len(list(EXAMPLES.iterdir()))} files to {target}")
    assert (target / "brief.pzs").read_bytes() == (EXAMPLES / "brief.pzs").read_bytes()
    (target / "brief.pzs").write_text("mine", encoding="utf-8")
    code, out, err = run_cli("examples", "--copy", target)
    assert code == 2 and out == ""
    assert "would overwrite README.md, bimorph.pzs, brief.pzs and" in err and "--force" in err
    assert (target / "brief.pzs").read_text(encoding="utf-8") == "mine"  # nothing copied
    assert run_cli("examples", "--copy", target, "--force")[0] == 0
    assert (target / "brief.pzs").read_bytes() == (EXAMPLES / "brief.pzs").read_bytes()


def test_copy_onto_a_file_is_a_usage_error(tmp_path):
    (tmp_path / "f").write_text("", encoding="utf-8")
    code, _, err = run_cli("examples", "--copy", tmp_path / "f")
    assert code == 2 and f"--copy {tmp_path / 'f'}: not a directory" in err and "Traceback" not in err


def test_copied_brief_compiles(tmp_path):
    run_cli("examples", "--copy", tmp_path)
    code, out, _ = run_cli("compile", tmp_path / "brief.pzs", "--json")
    assert code == 0 and '"status": "optimal"' in out
