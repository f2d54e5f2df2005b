"""Value-network policy agents and Bayesian belief-update wrappers."""
