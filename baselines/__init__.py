"""Reference (robust MPC + Voronoi coverage) and comparison pursuer controllers."""
