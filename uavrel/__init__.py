"""uavrel: distributed 6-DOF relative state estimation on an emulated UAV swarm."""

__version__ = "0.1.0"
