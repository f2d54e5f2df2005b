"""A game's numerical preset for the BVP multi-start (:mod:`training.groundtruth.bvp`), declared with the game.

A game declares ``bvp_preset: ClassVar[SolverPreset]``; a game that declares none gets ``SolverPreset()``, which
works for any game (only slower or less thorough than a tuned preset).
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class SolverPreset:
    """Per-game defaults of the BVP settings left None, and how the multi-start groups its guesses."""

    guess_levels: tuple[int, ...] | None = None  # constant-control guesses per control dimension (None: 3 each)
    initial_nodes: int = 16  # uniform mesh of the guesses (and rollout grid)
    coarse_max_nodes: int | None = None  # screening mesh cap (None: the settings' max_nodes)
    class_tries: int = 5  # most guesses tried per interaction class
    search_colliding: bool = False  # colliding rollouts stay in the search once a collision-free one converged
    skip_within_class: bool = False  # ... or stay until a collision-free one of their own interaction class converged
    pattern_classes: bool = False  # classes by the passing pattern alone, without the rollout's collision flag
    every_guess: bool = False  # every guess its own class (the interaction classes are too coarse to screen by)


def solver_preset(game) -> SolverPreset:
    """The game's declared ``bvp_preset``, else the defaults."""
    return getattr(type(game), "bvp_preset", None) or SolverPreset()
