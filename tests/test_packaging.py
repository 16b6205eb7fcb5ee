"""The installed package carries what it needs: the grammar, the robot table, the typing mark."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import cosmos

ROOT = Path(__file__).resolve().parents[1]


def test_grammar_and_table_are_package_resources():
    assert "start:" in resources.files("cosmos.grammar").joinpath("cosmos.lark").read_text()
    assert resources.files("cosmos.robot").joinpath("puma560.toml").is_file()
    assert resources.files("cosmos").joinpath("py.typed").is_file()
    assert resources.files("cosmos.programs").joinpath("eedp_tour.cos").is_file()


def test_every_subpackage_is_listed_for_installation():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "cosmos").rglob("__init__.py")}
    assert found | {"cosmos.grammar", "cosmos.programs"} == listed


def test_version_is_the_project_s():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert cosmos.__version__ == project["version"]


def test_checking_a_program_loads_no_dynamics_nor_view() -> None:
    # `cosmos check` must answer within half a second: the language stays clear of Pinocchio
    # (about 0.1 s to load), numba and Meshcat, which only running a program needs.
    code = ("import sys, io; from cosmos.cli import main; "
            "status = main(['check', '-'], stdin=io.StringIO('MOVE TO (0.5, 0.1, 0.4) "
            "ORIENT RPY (180, 0, 90) IN 2 S\\n'), stdout=io.StringIO()); "
            "print(status, sorted(m for m in ('pinocchio', 'numba', 'meshcat') "
            "if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.split(maxsplit=1) == ["0", "[]\n"]
