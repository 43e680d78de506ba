"""The model-free boundary: only drivers/ may touch MuJoCo or a robot model.

Two checks, because either alone can be fooled: a static scan of every import
statement in the controller packages, and a fresh interpreter that imports the
controller packages (and the CLI module) and must end with no ``mujoco`` in
``sys.modules``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER_PACKAGES = ("behaviours", "sensing", "tasks")
FORBIDDEN_MODULES = ("mujoco", "proprio.drivers.sim", "proprio.drivers.nao")
#: Files a controller package may not read: the simulated robot's facts.
FORBIDDEN_TEXT = ("nao_v6.md", "MjModel", "mjcf")


def _python_files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _imported_modules(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.append(node.module)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", "") == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            names.append(str(node.args[0].value))
    return names


@pytest.mark.parametrize("package", CONTROLLER_PACKAGES)
def test_controller_packages_never_import_the_simulator(package: str) -> None:
    files = _python_files(package)
    assert files, f"{package}/ has no Python files: the scan would pass vacuously"
    offenders = [
        f"{path.relative_to(ROOT)} imports {mod}"
        for path in files
        for mod in _imported_modules(path)
        if any(mod == bad or mod.startswith(bad + ".") for bad in FORBIDDEN_MODULES)
    ]
    assert not offenders, "model-free boundary crossed:\n" + "\n".join(offenders)


@pytest.mark.parametrize("package", CONTROLLER_PACKAGES)
def test_controller_packages_never_read_the_robot_model(package: str) -> None:
    offenders = [
        f"{path.relative_to(ROOT)} mentions {word!r}"
        for path in _python_files(package)
        for word in FORBIDDEN_TEXT
        if word in path.read_text()
    ]
    assert not offenders, "\n".join(offenders)


def test_importing_the_controller_loads_no_mujoco() -> None:
    code = (
        "import sys, importlib, pkgutil\n"
        "for pkg in ('proprio.behaviours', 'proprio.sensing', 'proprio.tasks', 'proprio.drivers',"
        " 'proprio.drivers.registry', 'proprio.cli'):\n"
        "    m = importlib.import_module(pkg)\n"
        "    for info in pkgutil.walk_packages(getattr(m, '__path__', []), pkg + '.'):\n"
        "        if not info.name.startswith(('proprio.drivers.sim', 'proprio.drivers.nao')):\n"
        "            importlib.import_module(info.name)\n"
        "bad = [n for n in sys.modules if n == 'mujoco' or n.startswith('mujoco.')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT.parent, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "", f"mujoco loaded by the controller: {out.stdout}"


def test_the_scan_catches_a_violation(tmp_path: Path) -> None:
    """Guard against a scan that cannot fail."""
    bad = tmp_path / "leak.py"
    bad.write_text("import numpy\nfrom mujoco import MjModel\n")
    assert "mujoco" in _imported_modules(bad)


@pytest.mark.parametrize("name", ("behaviours", "drivers", "sensing", "tasks"))
def test_the_design_card_folders_install_under_proprio_only(name: str, tmp_path: Path) -> None:
    """``import tasks`` finds nothing of ours outside the repository: the
    folders install as ``proprio.<name>``, so they neither shadow a user's own
    ``tasks`` module nor are shadowed by it."""
    code = (
        "import importlib, importlib.util\n"
        f"print(importlib.util.find_spec({name!r}) is None)\n"
        f"print(importlib.import_module('proprio.{name}').__name__)\n"
    )
    out = subprocess.run(
        [sys.executable, "-I", "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["True", f"proprio.{name}"]


#: Words that would mean the controller knows which robot it moves.
ROBOT_WORDS = ("op3", "robotis", "menagerie", "envpool", "robots/")


def _controller_texts() -> list[Path]:
    """The controller's code and the shipped task files (the rig files are the
    sensor layout the controller is given, so they may name their rig)."""
    files = [p for package in (*CONTROLLER_PACKAGES, "proprio") for p in _python_files(package)]
    return files + sorted((ROOT / "tasks").glob("*.yaml"))


def test_the_controller_knows_no_robot_beyond_its_joint_names() -> None:
    texts = _controller_texts()
    assert any(p.suffix == ".yaml" for p in texts) and any(p.suffix == ".py" for p in texts)
    offenders = [
        f"{path.relative_to(ROOT)} mentions {word!r}"
        for path in texts
        for word in ROBOT_WORDS
        if word in path.read_text().lower()
    ]
    assert not offenders, "\n".join(offenders)


def test_robot_descriptions_live_in_the_driver() -> None:
    """The description files are the sim driver's data; nothing else reads them."""
    assert sorted(p.name for p in (ROOT / "drivers" / "sim" / "robots").glob("*.yaml")) == [
        "nao_v6.yaml",
        "op3.yaml",
    ]
    for path in _python_files("behaviours") + _python_files("sensing") + _python_files("tasks"):
        assert "proprio.drivers.sim.robot" not in path.read_text(), path
