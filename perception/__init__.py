"""Perception: stereo calibration, detection, 2D tracking, stereo association, depth routes, triangulation."""
