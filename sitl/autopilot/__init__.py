"""The simulated autopilot: personalities (PX4, ArduPilot Copter), modes, failsafes, control loops, mixer."""
