"""The paper's five training methods, one readable loop each, and :func:`fit` that runs any of them.

Each method module exposes ``networks(game, settings) -> dict[str, Module]``, ``train(game, settings, trainer,
dataset)``, ``NEEDS_DATA`` and ``SETTINGS`` (its settings dataclass, :mod:`training.learning.settings`).
"""

from __future__ import annotations

import os
import pathlib
import time
from types import ModuleType

from hjgames_env.games import Game, game_parameters
from training.groundtruth.dataset import Dataset
from training.learning.methods import branch, el, hl, pinn, sl, vh
from training.learning.trainer import Trainer
from training.runtime.atomic import exclusive_file

#: method name -> its module, in the order of the paper's tables
METHODS: dict[str, ModuleType] = {"hl": hl, "vh": vh, "el": el, "sl": sl, "pinn": pinn, "branch": branch}


def method_module(name: str) -> ModuleType:
    """The module of method ``name``."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; choose one of {list(METHODS)}")
    return METHODS[name]


def exporter(method: str, modules: dict):
    """A function ``(path, metadata)`` writing the model checkpoint of ``modules``."""
    if method == "el":
        from controllers.epigraph import save as save_epigraph

        return lambda path, metadata: save_epigraph(path, modules["a"], modules["b"], metadata)
    if method == "branch":
        from controllers.branch import save as save_branch

        return lambda path, metadata: save_branch(path, modules["value"], metadata)
    from controllers.checkpoint import save

    return lambda path, metadata: save(path, modules["value"], metadata)


def fit(game: Game, method: str, settings, out: str | os.PathLike, dataset: Dataset | None = None, *, seed: int = 0,
        minutes: float | None = None, resume: bool = False, progress: bool = True,
        data_seconds: float | None = None, data_path: str | None = None, init: str | None = None,
        data_cpu_seconds: float | None = None) -> Trainer:
    """Train ``method`` on ``game`` (BVP ``dataset``: needed by sl/hl, optional for el), writing ``out``.

    Returns the trainer.

    ``init``: a value-network checkpoint whose weights start the run (e.g. HL's supervised phase taken from an SL
    run: ``--init sl.pt --pretrain-iterations 0``; for EL it starts the B network, the cost-to-go; for branch a
    branch checkpoint starts every head and the feasibility network); its metadata is kept under ``init``.
    """
    import torch

    module = method_module(method)
    if module.NEEDS_DATA and dataset is None:
        raise ValueError(f"method {method!r} needs a BVP dataset (--data)")
    domain = getattr(settings, "collocation_domain", None)
    if domain is not None:  # fail before any training, not at the first residual step
        from training.learning.methods.common import domain_names

        domain_names(game, domain)
    torch.manual_seed(seed)  # network initialisation
    modules = module.networks(game, settings)
    initial = None
    if init is not None and not resume:
        initial = _start_from(init, method, game, modules)
    metadata = {"method": method, "seed": seed, "game": game_parameters(game), "data_path": data_path,
                "data_seconds": data_seconds, "data_cpu_seconds": data_cpu_seconds,
                "torch_threads": torch.get_num_threads(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    if initial is not None:
        metadata["init"] = {"path": str(init), "method": initial.get("method"), "iteration": initial.get("iteration"),
                            "training_seconds": initial.get("training_seconds"),
                            "training_cpu_seconds": initial.get("training_cpu_seconds")}
    if dataset is not None:
        metadata["data_metadata"] = _data_summary(dataset)
    with exclusive_file(out, "trained"):  # one run per output: a second would mix its checkpoints into this one's
        trainer = Trainer(modules, settings, pathlib.Path(out), export=exporter(method, modules), metadata=metadata,
                          seed=seed, minutes=minutes, resume=resume, progress=progress)
        module.train(game, settings, trainer, dataset)
    return trainer


def _start_from(init: str, method: str, game: Game, modules: dict) -> dict:
    """Load checkpoint ``init``'s weights into the run's network (EL: B; branch: a branch checkpoint, all of it);
    return its metadata. Another architecture, or a branch checkpoint for a smooth run (and back), is refused."""
    from controllers import branch as branch_checkpoint

    if not pathlib.Path(init).is_file():
        raise FileNotFoundError(f"--init {init}: no such checkpoint file")
    if method == "branch":
        if not branch_checkpoint.is_branch(init):
            raise ValueError(f"--init {init} is not a branch value checkpoint ({branch_checkpoint.FORMAT!r}): a "
                             "branch run starts from a branch run's checkpoint")
        loaded = branch_checkpoint.load(init, game=game)
        network, metadata = loaded.network, loaded.metadata
    elif branch_checkpoint.is_branch(init):
        raise ValueError(f"--init {init} is a branch value checkpoint: only --method branch can start from it")
    else:
        from controllers.checkpoint import load

        network, metadata = load(init, game=game)
    target = modules["b" if method == "el" else "value"]
    if network.architecture != target.architecture:
        raise ValueError(f"--init {init} has the architecture {network.architecture}, but this run builds "
                         f"{target.architecture}; pass the same --hidden/--activation/... as that run")
    target.load_state_dict(network.state_dict())
    return metadata


def _data_summary(dataset: Dataset) -> dict:
    keep = {}
    for key, value in dict(dataset.metadata).items():
        if isinstance(value, (str, int, float, bool)) or value is None:
            keep[key] = value
    return keep
