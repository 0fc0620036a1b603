"""What the project installs: one namespace, valvebench.daq / .controller / .analysis, mapped from
the top-level folders by pyproject's package-dir; nothing called daq, controller or analysis."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("daq", "controller", "analysis")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    """The project's wheel, built from a copy of the tree: setuptools builds in the source's
    own build/ folder, and two test workers building there at once broke one of the builds."""
    out = tmp_path_factory.mktemp("wheel")
    src = out / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", "runs"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(out),
                    str(src)], check=True, capture_output=True, timeout=300)
    (path,) = out.glob("valvebench-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_installs_one_top_level_name(wheel):
    names = wheel.namelist()
    (top_level,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
    assert wheel.read(top_level).decode().split() == ["valvebench"]
    assert {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")} \
        == {"valvebench"}
    assert not any(n.startswith("valvebench/__init__") for n in names)  # a PEP 420 namespace


def test_the_wheel_carries_the_data_files_and_type_markers(wheel):
    names = set(wheel.namelist())
    assert {f"valvebench/{p}/py.typed" for p in PACKAGES} <= names
    assert {"valvebench/daq/default_bench.toml", "valvebench/daq/wire/bench.dbc",
            "valvebench/daq/sim/paper_bench.toml", "valvebench/controller/tuning.toml",
            "valvebench/controller/profiles/paper_sine.toml",
            "valvebench/analysis/acceptance.toml"} <= names
    (entry_points,) = [wheel.read(n).decode() for n in names
                       if n.endswith(".dist-info/entry_points.txt")]
    targets = [line.split("=", 1)[1].strip() for line in entry_points.splitlines() if "=" in line]
    assert targets and all(t.startswith("valvebench.") for t in targets), targets


def test_the_installed_names_import_and_the_folder_names_do_not(tmp_path):
    """From a folder other than the checkout (whose folders Python would find on its own path)."""
    code = ("import importlib.util as u, valvebench.daq, valvebench.controller, valvebench.analysis;"
            "print(valvebench.daq.__version__, *(u.find_spec(p) is None for p in "
            f"{PACKAGES!r}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    version, *absent = out.stdout.split()
    assert version != "0+unknown" and absent == ["True"] * 3, out.stdout


#: every module imported first, each in a fresh set of valvebench modules (third-party ones
#: stay loaded, so this costs one interpreter): an import cycle between two of our modules
#: works from one side only, e.g. controller.profiles ↔ controller.laws.crossing (session 25)
FIRST_IMPORTS = """
import importlib, pkgutil, sys
import valvebench.daq, valvebench.controller, valvebench.analysis
names = sorted(m.name for pkg in ("daq", "controller", "analysis")
               for m in pkgutil.walk_packages(sys.modules["valvebench." + pkg].__path__,
                                              "valvebench." + pkg + "."))
failed = []
for name in names:
    for k in [k for k in sys.modules if k.startswith("valvebench.")]:
        del sys.modules[k]
    try:
        importlib.import_module(name)
    except Exception as err:
        failed.append(f"{name}: {type(err).__name__}: {err}")
print(len(names))
for line in failed:
    print(line)
"""


def test_every_module_imports_first():
    out = subprocess.run([sys.executable, "-c", FIRST_IMPORTS], capture_output=True, text=True,
                         timeout=300, check=True).stdout.splitlines()
    assert int(out[0]) > 100 and out[1:] == [], out[1:]
