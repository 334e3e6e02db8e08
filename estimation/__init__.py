"""Estimation: vehicle pose history, camera-to-world transforms, the 3D multi-fish Kalman tracker."""
