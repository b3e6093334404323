"""A clean install (issue 16, item 6): the license pyproject names is shipped, the
metadata says which Pythons are supported, every dependency is pinned in constraints.txt
for each of them, and .ci/run-latest is the scheduled-style run against the newest releases."""
from __future__ import annotations

import re
import sys

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement

from conftest import ROOT

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]


def pins(python: str) -> dict[str, str]:
    """constraints.txt as {normalised name: version} on Python ``python`` (markers evaluated)."""
    env = {**default_environment(), "python_version": python, "python_full_version": python + ".0"}
    out = {}
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            req = Requirement(line)
            if req.marker is None or req.marker.evaluate(env):
                assert req.name.lower() not in out, f"two pins of {req.name} on Python {python}"
                out[_normal(req.name)] = str(req.specifier)
    return out


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_the_mit_license_is_shipped():
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License")
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]


def test_classifiers_name_every_supported_python_from_requires_python():
    oldest = PROJECT["requires-python"].removeprefix(">=")
    versions = [c.rsplit(" :: ", 1)[1] for c in PROJECT["classifiers"]
                if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)]
    assert versions[0] == oldest and versions == [f"3.{m}" for m in range(10, 10 + len(versions))]


def test_no_redundant_extra():
    """dask[distributed] is a core dependency: no `[dask]` extra repeats it."""
    assert "dask" not in PROJECT["optional-dependencies"]
    assert any(Requirement(d).name == "dask" and "distributed" in Requirement(d).extras
               for d in PROJECT["dependencies"])


@pytest.mark.parametrize("python", ["3.10", "3.11", "3.13"])
def test_every_dependency_is_pinned_for_every_supported_python(python):
    pinned = pins(python)
    wanted = PROJECT["dependencies"] + PROJECT["optional-dependencies"]["test"]
    for dep in map(Requirement, wanted):
        assert _normal(dep.name) in pinned, f"{dep.name} has no pin for Python {python}"
        version = pinned[_normal(dep.name)].removeprefix("==")
        assert dep.specifier.contains(version), f"{dep.name}=={version} outside {dep.specifier}"


def test_the_schemas_are_package_data():
    patterns = PYPROJECT["tool"]["setuptools"]["package-data"]["pzc.report"]
    assert patterns == ["schema/*.json"] and list((ROOT / "pzc/report/schema").glob("*.json"))


def test_ci_runs_the_pins_and_run_latest_the_newest_releases():
    run = (ROOT / ".ci/run").read_text(encoding="utf-8")
    latest = (ROOT / ".ci/run-latest").read_text(encoding="utf-8")
    assert "-c constraints.txt" in run and "--upgrade --upgrade-strategy eager" in run
    assert 'PZC_LATEST=1 exec bash "$(dirname "$0")/run" "$@"' in latest
