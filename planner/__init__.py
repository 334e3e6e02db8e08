"""Planner: the fish-aware MPC, its vehicle model, standoff constraints, missions and fallbacks."""
