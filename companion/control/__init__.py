"""Path-following control (paper section III.C): geometric SE(3) controller with the position error on the path's
tangent, normal and binormal, the PID hover controller, and the hover-thrust estimate."""
