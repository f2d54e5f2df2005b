"""Hand-made value functions per intersection type pair for the belief tests (no trained checkpoint needed).

V_i(x) = (v_i - s_i)^2 + cross * v_j + lead * d_j with target speeds s_i depending on the pair, so
dV_i/dv_i = 2 (v_i - s_i) and the closed-form control is u_i* = clip(s_i - v_i, -5, 10). The cross and lead terms
put weight on the other player's state (its control must not change player i's Boltzmann model).
"""

from __future__ import annotations

import numpy as np

from hjgames_env.games import TYPE_PAIRS, make_game

#: target speed s_i of player i as a function of (own type, other's type)
TARGETS = {("a", "a"): 20.0, ("a", "na"): 22.0, ("na", "a"): 17.0, ("na", "na"): 19.0}


class QuadraticValues:
    """Analytic value function of one type pair: numpy (B,), (B, 4) -> (B, 2), (B, 2, 4)."""

    def __init__(self, types: tuple[str, str], targets: dict = TARGETS, cross: float = 0.7, lead: float = -0.3):
        self.game = make_game("intersection", types=types)
        self.targets = np.array([targets[(types[0], types[1])], targets[(types[1], types[0])]])
        self.cross, self.lead = cross, lead

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(state, dtype=np.float64)
        speeds, positions = state[:, 1::2], state[:, 0::2]
        values = (speeds - self.targets) ** 2 + self.cross * speeds[:, ::-1] + self.lead * positions[:, ::-1]
        costate = np.zeros((len(state), 2, 4))
        costate[:, 0, 1] = 2 * (speeds[:, 0] - self.targets[0])
        costate[:, 1, 3] = 2 * (speeds[:, 1] - self.targets[1])
        costate[:, 0, 3] = costate[:, 1, 1] = self.cross
        costate[:, 0, 2] = costate[:, 1, 0] = self.lead
        return values, costate


def quadratic_values(targets: dict = TARGETS) -> dict:
    """{type pair: QuadraticValues} for all four pairs."""
    return {pair: QuadraticValues(pair, targets) for pair in TYPE_PAIRS}
