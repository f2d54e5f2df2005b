"""Value-network policy agents: networks, checkpoints, the fast costate path and ValuePolicy."""

from .checkpoint import Checkpoint, load, save
from .fast import FastValueFunction
from .network import MLP, ValueNetwork
from .policy import AutogradValueFunction, ValueFunction, ValuePolicy
from .belief import BeliefAgents, BeliefSettings
from .value_predictor import ValuePredictor

__all__ = ["AutogradValueFunction", "BeliefAgents", "BeliefSettings", "Checkpoint", "FastValueFunction", "MLP",
           "ValueFunction", "ValueNetwork", "ValuePolicy", "ValuePredictor", "load", "save"]
