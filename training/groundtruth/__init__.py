"""Ground truth: the Pontryagin two-point BVP, its banded Newton system, and the datasets it writes."""
