"""Packaging: every package folder is installed, `monodetr` comes from models/, nothing called `models`."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib  # Python >= 3.11
except ModuleNotFoundError:  # pyproject.toml allows 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]


def _listed_packages() -> list[str]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]


def test_every_package_folder_is_listed_in_pyproject():
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "plot_train").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    found |= {"monodetr"} if (ROOT / "models" / "monodetr" / "__init__.py").exists() else set()
    assert found <= set(_listed_packages()), f"missing from pyproject packages: {sorted(found - set(_listed_packages()))}"


def test_no_top_level_models_package_is_installed():
    assert "models" not in _listed_packages()
    assert not (ROOT / "models" / "__init__.py").exists()


def test_help_lists_exactly_the_subcommands_that_exist():
    from plot_train import cli

    out = subprocess.run([sys.executable, "-m", "plot_train.cli", "--help"], capture_output=True, text=True, check=True).stdout
    for name, module, _ in cli.SUBCOMMANDS:
        exists = importlib.util.find_spec(module.rsplit(".", 1)[0]) is not None and (
            ROOT / Path(*module.split("."))
        ).with_suffix(".py").exists()
        assert (f"    {name} " in out or f"    {name}\n" in out) == exists, (name, out)
