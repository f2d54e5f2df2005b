"""The grid dynamic-programming solver for the intersection, its schemes and the saved grid value."""
