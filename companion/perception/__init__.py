"""Perception: detector, ActivePerceptionNet, masked Canny, motion (eq. 7), blade kinematics (eq. 8), tracker."""
