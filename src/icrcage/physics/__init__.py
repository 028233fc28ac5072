"""Physics-simulated grasp labels D_P: a pinch, a lift, a shake per trial (docs/physics.md)."""
