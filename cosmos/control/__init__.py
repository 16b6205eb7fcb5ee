"""The operational-space controller: reads the arm's state, returns joint torques.

The names below are imported on first use, so that ``cosmos.control.orientation`` and
``cosmos.control.setpoint`` can be used (by the compiler, say) without loading the compiled
servo kernels.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["ExactEEDP", "Gains", "OperationalSpaceController", "SetPoint", "TaskMode"]

_WHERE = {
    "ExactEEDP": "cosmos.control.eedp",
    "Gains": "cosmos.control.setpoint",
    "OperationalSpaceController": "cosmos.control.controller",
    "SetPoint": "cosmos.control.setpoint",
    "TaskMode": "cosmos.control.setpoint",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'cosmos.control' has no attribute {name!r}")
