"""Geometric predicates shared by the stages (force closure in 2D and 3D)."""
