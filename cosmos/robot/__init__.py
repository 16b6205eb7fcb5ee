"""Robot models: the arm's kinematics, inertias and limits, as data."""

from cosmos.robot.model import Robot, load_robot, puma560

__all__ = ["Robot", "load_robot", "puma560"]
