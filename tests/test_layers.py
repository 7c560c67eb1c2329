"""The layers of DEVELOPERS.md, as import-linter contracts in pyproject.toml: kept by this tree, and
broken (so the check is not vacuous) by a copy of it with one import across the layers added."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("controller", "plant_fmu", "core", "bridge", "sofntsm")
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    if not LINT_IMPORTS.exists():
        pytest.fail(f"{LINT_IMPORTS} missing: install the test extra (pip install -e '.[test]')")
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=120)


def copy_tree(to: Path) -> None:
    shutil.copy(ROOT / "pyproject.toml", to)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, to / package, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.fmu"))


def test_the_layers_hold():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


@pytest.mark.parametrize("module, line, contract", [
    ("core/loop.py", "import bridge.bus", "application > bridge > core"),  # the core on the bridge
    ("bridge/wire.py", "import sofntsm.run", "application > bridge > core"),  # the bridge on the application
    ("controller/model.py", "import plant_fmu.plant", "application > bridge > core"),  # siblings apart
    ("controller/base.py", "import can", "the controller does no I/O"),
    ("core/trace.py", "import canopen", "the core knows no CAN library"),
])
def test_an_import_across_the_layers_breaks_a_contract(tmp_path, module, line, contract):
    copy_tree(tmp_path)
    path = tmp_path / module
    path.write_text(path.read_text() + f"\n{line}  # added by the test\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    broken = [text for text in result.stdout.splitlines() if text.endswith("BROKEN")]
    assert any(text.startswith(contract) for text in broken), result.stdout
