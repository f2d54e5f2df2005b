"""The benchmark: shipped reference sets of the BVP test sets and one score for any pair of agents on them.

>>> from training.benchmark.score import score
>>> score(make_game("intersection", types=("a", "na")), "pretrained:hl")["avoidable_collision_rate"]
"""
