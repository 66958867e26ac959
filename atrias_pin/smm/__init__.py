"""Layer 1: the spring-mass model (numpy/scipy only)."""
