"""Time integration: kick-drift-kick leapfrog with hierarchical block time steps."""
