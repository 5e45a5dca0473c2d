"""Vehicle dynamics: the JSBSim quadrotor model generated from ``configs/vehicle/`` and its stepping."""
