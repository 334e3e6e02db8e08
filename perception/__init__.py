"""Perception: stereo calibration, detection, 2D tracking, stereo matching, depth, triangulation."""
