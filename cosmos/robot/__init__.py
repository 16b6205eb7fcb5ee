"""Robot models: the arm's kinematics, inertias and limits as data, and its Pinocchio model.

``Robot``, ``puma560`` and ``load`` (any arm: ``cosmos.robot.urdf``) load Pinocchio on first
use, so that the compiler, which needs only the parameter table (``ArmSpec``), starts without it.
"""

from __future__ import annotations

import importlib
from typing import Any

from cosmos.robot.spec import ArmSpec, load_spec, puma560_spec

__all__ = ["ArmSpec", "Robot", "build_model", "load", "load_spec", "puma560", "puma560_spec"]


def __getattr__(name: str) -> Any:
    if name in ("Robot", "build_model", "puma560"):
        return getattr(importlib.import_module("cosmos.robot.model"), name)
    if name == "load":
        return importlib.import_module("cosmos.robot.urdf").load
    raise AttributeError(f"module 'cosmos.robot' has no attribute {name!r}")
