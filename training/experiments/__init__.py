"""Experiments: closed-loop evaluation, RL baselines, the belief experiment, result rows and their summaries."""
