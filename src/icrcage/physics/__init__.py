"""Physics-simulated grasp labels D_P: a pinch, a lift and a shake per trial (see docs/physics.md)."""
