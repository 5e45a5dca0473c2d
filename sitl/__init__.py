"""JSBSim-based software-in-the-loop simulator: dynamics, autopilot (PX4 / ArduPilot Copter personalities),
sensors, rendered camera and the MAVLink endpoint. Run it with ``python -m sitl run``."""
