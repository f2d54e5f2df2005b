"""Value policies: both players act by u_i* = argmin_u H_i(x, dV_i/dx, u) (game.optimal_control).

A :class:`ValuePolicy` composes a game with a value function (a :class:`~controllers.network.ValueNetwork`, a
checkpoint, or anything with ``game`` and ``value_and_costate(time_to_go (B,), state (B, n)) -> (values (B, 2),
costate (B, 2, n))`` in numpy float64, e.g. a grid DP solution). It is a PettingZoo-loop agent for either player:

>>> policy = ValuePolicy.load("model.pt")
>>> actions = policy(observations)          # {"player_0": obs, "player_1": obs} -> {"player_0": u, ...}
>>> controls = policy.controls(tau, states)  # (B,), (B, n) -> (B, 2, m), also a simulator.rollout policy
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Protocol

import numpy as np
import torch

from hjgames_env.env import GameEnv
from hjgames_env.games import AGENTS, Game, state_dim, swap_players
from hjgames_env.scaling import FLAGS

from .checkpoint import load as load_checkpoint
from .fast import FastValueFunction
from .network import ValueNetwork

class ValueFunction(Protocol):
    """What drives a ValuePolicy (numpy float64 in and out, physical units)."""

    game: Game

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V (B, 2), p (B, 2, n)) with p[:, i] = dV_i/dx."""


class AutogradValueFunction:
    """A ValueNetwork behind the numpy value-function interface, costates by torch autograd (reference path)."""

    def __init__(self, network: ValueNetwork) -> None:
        self.network = network.eval()
        self.game = network.game

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values, costate = self.network.value_and_costate_torch(torch.as_tensor(np.array(time_to_go).reshape(-1)),
                                                               torch.as_tensor(np.array(state)))
        return values.double().numpy(), costate.double().numpy()


class ValuePolicy:
    """Both players' feedback controls u*(tau, x) = game.optimal_control(x, dV/dx (tau, x)).

    A ValueNetwork is wrapped in a :class:`FastValueFunction` (``fast``, a snapshot of its weights: rebuild the
    policy after further training) or an :class:`AutogradValueFunction` (live weights, torch autograd). A branch
    model's controls remember each row's selected class for its ``hysteresis`` (controllers.branch): a rising time
    to go or another batch size starts a new episode, and :meth:`reset` forgets explicitly.
    """

    def __init__(self, value_function: ValueFunction | ValueNetwork, game: Game | None = None,
                 fast: bool = True) -> None:
        from .branch import BranchValueFunction, BranchValueNetwork, SelectionMemory

        if isinstance(value_function, BranchValueNetwork):
            value_function = BranchValueFunction(value_function)
        if isinstance(value_function, ValueNetwork):
            value_function = FastValueFunction(value_function) if fast else AutogradValueFunction(value_function)
        if not callable(getattr(value_function, "value_and_costate", None)):
            raise ValueError(f"{type(value_function).__name__} has no value_and_costate(time_to_go, state)")
        self.value_function = value_function
        self.selection_memory = SelectionMemory() if isinstance(value_function, BranchValueFunction) else None
        self.game = value_function.game if game is None else game
        if game is not None and getattr(value_function, "game", game) != game:
            raise ValueError(f"the value function is for {value_function.game}, not {game}")
        self.state_dim = state_dim(self.game)
        self.metadata: dict = {}

    @classmethod
    def load(cls, path: str | os.PathLike, game: Game | None = None, fast: bool = True,
             feasibility_threshold: float | None = None, colliding_margin: float | None = None,
             clean_controls: bool | None = None, hysteresis: float | None = None) -> "ValuePolicy":
        """The policy of a checkpoint (validated against ``game`` when given); EL and branch checkpoints load too.
        ``feasibility_threshold``, ``colliding_margin``, ``clean_controls``, ``hysteresis``: a branch model's
        selection settings instead of the stored ones (branch only; controllers.branch)."""
        from . import branch, epigraph

        overrides = (feasibility_threshold, colliding_margin, clean_controls, hysteresis)
        if any(value is not None for value in overrides) and not branch.is_branch(path):
            raise ValueError(f"a feasibility threshold, colliding margin, clean controls or hysteresis applies to "
                             f"branch checkpoints (--method branch); {path} is not one")
        if branch.is_branch(path):
            value_function = branch.load(path, game, *overrides)
            policy = cls(value_function)
            policy.metadata = value_function.metadata
            return policy
        if epigraph.is_epigraph(path):
            value_function = epigraph.load(path, game)
            policy = cls(value_function)
            policy.metadata = value_function.metadata
            return policy
        network, metadata = load_checkpoint(path, game)
        policy = cls(network, fast=fast)
        policy.metadata = metadata
        return policy

    @classmethod
    def pretrained(cls, game: str | Game, types: tuple[str, str] | str | None = None, method: str = "hl",
                   fast: bool = True) -> "ValuePolicy":
        """The shipped checkpoint of ``game`` (name or object), ``types`` (intersection) and ``method``."""
        from . import pretrained

        return cls.load(pretrained.path(game, types, method), None if isinstance(game, str) else game, fast)

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The value function's (V (B, 2), p (B, 2, n))."""
        return self.value_function.value_and_costate(time_to_go, state)

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Both players' optimal controls ``(B,), (B, n) -> (B, 2, m)``."""
        state = np.asarray(state, dtype=np.float64)
        time_to_go = np.asarray(time_to_go, dtype=np.float64)
        if time_to_go.ndim == 0:
            time_to_go = np.full(state.shape[:1], float(time_to_go))
        if isinstance(self.value_function, FastValueFunction):  # its game is self.game (checked in __init__)
            return self.value_function.controls(time_to_go, state)
        if self.selection_memory is not None:
            _, costate = self.value_function.value_and_costate(time_to_go, state, self.selection_memory)
        else:
            _, costate = self.value_function.value_and_costate(time_to_go, state)
        return self.game.optimal_control(state, costate)

    def reset(self) -> "ValuePolicy":
        """Start new episodes: forget a branch model's remembered classes (a no-op otherwise); returns self."""
        if self.selection_memory is not None:
            self.selection_memory.reset()
        return self

    def joint_controls(self, time_to_go: float, state: np.ndarray) -> np.ndarray:
        """Both players' controls (2, m) at one joint state ``(n,)`` (fast path when available)."""
        if isinstance(self.value_function, FastValueFunction):
            return self.value_function.controls_single(time_to_go, state)
        return self.controls(np.array([time_to_go]), np.asarray(state, dtype=np.float64)[None])[0]

    def check_game(self, game: Game) -> "ValuePolicy":
        """ValueError unless ``game`` (with its types and parameters) is this policy's game; returns self."""
        if game != self.game:
            raise ValueError(f"this policy plays {_describe(self.game)}, the env {_describe(game)}: load the policy "
                             f"of the env's game and types (e.g. ValuePolicy.pretrained(game, types))")
        return self

    def check_env(self, env) -> "ValuePolicy":
        """ValueError unless ``env`` (a GameEnv, a Gymnasium view or a wrapper of one) plays this policy's game and,
        for a parallel env, shows physical observations (the units :meth:`act` reads); returns self."""
        from hjgames_env.single_agent import SingleAgentEnv

        base = getattr(env, "unwrapped", env)
        if not isinstance(base, (GameEnv, SingleAgentEnv)):
            raise ValueError(f"{type(env).__name__} is not a hjgames env (GameEnv or SingleAgentEnv)")
        self.check_game(base.game)
        if isinstance(base, GameEnv) and base.normalize:
            raise ValueError("the env is normalize=True: ValuePolicy acts on physical observations; use "
                             "controllers.value_predictor.ValuePredictor.for_env(policy, env) for normalised units")
        return self

    def joint_state(self, agent: str, observation: np.ndarray) -> tuple[float, np.ndarray]:
        """(time_to_go, joint state x) from one agent's ego-first observation [tau, own, other (, player flag)]."""
        observation = np.asarray(observation, dtype=np.float64)
        if agent not in AGENTS:
            raise ValueError(f"unknown agent {agent!r}; agents are {list(AGENTS)}")
        if observation.shape == (2 + self.state_dim,):  # a player flag, -1 player_0 / +1 player_1
            if observation[-1] != FLAGS[AGENTS.index(agent)]:
                raise ValueError(f"the observation's player flag {observation[-1]} is not {agent}'s "
                                 f"{FLAGS[AGENTS.index(agent)]}")
            observation = observation[:-1]
        if observation.shape != (1 + self.state_dim,):
            raise ValueError(f"observation must have shape ({1 + self.state_dim},) or, with a player flag, "
                             f"({2 + self.state_dim},); got {observation.shape}")
        state = observation[1:] if agent == AGENTS[0] else swap_players(observation[1:])
        return float(observation[0]), state

    def act(self, agent: str, observation: np.ndarray) -> np.ndarray:
        """One agent's action (m,) float32 from its own observation."""
        time_to_go, state = self.joint_state(agent, observation)
        return self.joint_controls(time_to_go, state)[AGENTS.index(agent)].astype(np.float32)

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """PettingZoo step: {agent: observation} -> {agent: action}, one decision for all agents present."""
        if not observations:
            return {}
        agent = AGENTS[0] if AGENTS[0] in observations else next(iter(observations))
        time_to_go, state = self.joint_state(agent, observations[agent])
        controls = self.joint_controls(time_to_go, state).astype(np.float32)
        return {name: controls[AGENTS.index(name)] for name in observations}


def _describe(game: Game) -> str:
    """A game's name and, where it has them, its player types."""
    types = getattr(game, "types", None)
    return game.name if types is None else f"{game.name} with types {tuple(types)}"
