"""The simulated arm: the torque interface the servo loop drives when no real arm is attached."""

from cosmos.sim.simulator import Simulator
from cosmos.sim.surfaces import LinkCollision

__all__ = ["LinkCollision", "Simulator"]
