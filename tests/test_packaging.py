"""Packaging: the wheel holds every subpackage and every package-data file, and installs working imports.

The four top-level folders are installed as pedcert.corridors, pedcert.posture, pedcert.impact and
pedcert.procedure; no generic top-level name (corridors, posture, impact, procedure) may be installed.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from importlib.resources import files
from pathlib import Path

import pytest

from conftest import REPO, SHARED_REFERENCE

SUBPACKAGES = {
    "pedcert.corridors": "corridors",
    "pedcert.posture": "posture",
    "pedcert.impact": "impact",
    "pedcert.procedure": "procedure",
}
REFERENCE_DATA = {
    "pedcert.posture": "postures.csv",
    "pedcert.corridors": "gv_foam_parameters.csv",
    "pedcert.impact": "gv_profiles.toml",
}


def _source_files(folder: str) -> list[str]:
    """Every Python module and data file of a source folder, as its path inside the wheel."""
    root = REPO / folder
    wheel_root = "pedcert" if folder == "pedcert" else f"pedcert/{folder}"
    found = []
    for path in sorted(root.rglob("*")):
        if path.is_dir() or "__pycache__" in path.parts or path.suffix == ".pyc":
            continue
        found.append(f"{wheel_root}/{path.relative_to(root).as_posix()}")
    return found


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(REPO)],
        check=True,
        capture_output=True,
    )
    (built,) = out.glob("pedcert-*.whl")
    return built


def test_wheel_holds_every_module_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("pedcert", *SUBPACKAGES.values()):
        expected = _source_files(folder)
        assert expected, f"{folder=} has no files"
        missing = [name for name in expected if name not in names]
        assert not missing, f"missing from {wheel.name}: {missing}"


def test_wheel_installs_no_generic_top_level_name(wheel):
    tops = {name.split("/", 1)[0] for name in zipfile.ZipFile(wheel).namelist()}
    tops = {top for top in tops if not top.endswith((".dist-info", ".data"))}
    assert tops == {"pedcert"}, f"top-level names in the wheel: {sorted(tops)}"


def test_installed_wheel_imports_and_reads_its_data(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    code = (
        "import importlib, importlib.resources as r, pedcert\n"
        f"for pkg, name in {REFERENCE_DATA!r}.items():\n"
        "    mod = importlib.import_module(pkg)\n"
        f"    assert mod.__file__.startswith({str(target)!r}), mod.__file__\n"
        "    assert r.files(pkg).joinpath('data', name).read_text().startswith('#')\n"
        "print('ok')\n"
    )
    # Run from an empty folder so the source tree's folders cannot be imported by accident.
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


@pytest.mark.parametrize("package", sorted(REFERENCE_DATA))
def test_package_data_is_the_reference_with_its_provenance(package):
    name = REFERENCE_DATA[package]
    text = files(package).joinpath("data", name).read_text(encoding="utf-8")
    assert text.lstrip().startswith("#"), f"{package}/data/{name} lost its provenance comments"
    reference = SHARED_REFERENCE / name
    if reference.exists():
        assert text == reference.read_text(encoding="utf-8"), (
            f"{package}/data/{name} differs from {reference}"
        )
