"""The installed package carries what it needs: the grammar, the robot table, the typing mark."""

from __future__ import annotations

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
