"""The operational-space controller: reads the arm's state, returns joint torques."""

from cosmos.control.controller import OperationalSpaceController
from cosmos.control.eedp import ExactEEDP
from cosmos.control.setpoint import Gains, SetPoint, TaskMode

__all__ = ["ExactEEDP", "Gains", "OperationalSpaceController", "SetPoint", "TaskMode"]
