"""Estimation: camera model, the paper's geometry (eqs. 2-6, 9-11) and EKF localisation (eqs. 4, 12)."""
