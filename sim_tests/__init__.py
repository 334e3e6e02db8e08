"""The kinematic simulator, scenarios, metrics and the closed-loop tests."""
