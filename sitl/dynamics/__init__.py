"""Vehicle dynamics: the JSBSim quadrotor model generated from ``configs/vehicle/`` and its stepping."""

from sitl.dynamics.loader import ModelLoadError, create_fdm, validate_model, write_root
from sitl.dynamics.quad import QuadDynamics, RigidBodyState

__all__ = ["ModelLoadError", "QuadDynamics", "RigidBodyState", "create_fdm", "validate_model", "write_root"]
