"""Minimum-acceleration trajectory planning (paper section III.C, eqs. 13-17): cubic segments, the QP, timing, sampling."""
