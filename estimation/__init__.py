"""Estimation: vehicle pose history, camera-to-world transforms, the 3D fish Kalman tracker."""
