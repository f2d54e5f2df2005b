"""Value-network policy agents: networks, checkpoints, the fast costate path and ValuePolicy."""

from .checkpoint import Checkpoint, load, save
from .fast import FastValueFunction
from .network import MLP, ValueNetwork
from .policy import AutogradValueFunction, ValueFunction, ValuePolicy
from .belief import BeliefAgents, BeliefSettings

__all__ = ["BeliefAgents", "BeliefSettings", "MLP", "AutogradValueFunction", "Checkpoint", "FastValueFunction", "ValueFunction", "ValueNetwork",
           "ValuePolicy", "load", "save"]
