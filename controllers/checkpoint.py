"""Value-network checkpoints: weights plus metadata, written atomically, validated on load.

A checkpoint is a ``torch.save`` of a plain dict (loadable with ``weights_only=True``)::

    {"format": FORMAT, "game": game_parameters(game), "architecture": {...}, "normalisation": {...},
     "state_dict": {...}, "metadata": {training method, settings, data used, wall time, metrics, ...}}

>>> save("model.pt", network, {"method": "sl", "wall_s": 12.0})
>>> network, metadata = load("model.pt", game=make_game("intersection", types=("a", "a")))
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from hjgames_env.games import Game, canonical_parameters, game_from_parameters, game_parameters

from .network import ValueNetwork

FORMAT = "hjgames-value-network/1"
REQUIRED_KEYS = ("format", "game", "architecture", "normalisation", "state_dict", "metadata")


class Checkpoint(NamedTuple):
    """A loaded checkpoint: the network (eval mode, on CPU) and its metadata dict."""

    network: ValueNetwork
    metadata: dict


def plain(value):
    """Metadata as plain Python (dict/list/str/int/float/bool/None) so ``weights_only`` loading accepts it."""
    if isinstance(value, dict):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, (np.generic, np.ndarray)):
        return plain(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    raise ValueError(f"metadata value {value!r} of type {type(value).__name__} is not plain data")


def save(path: str | os.PathLike, network: ValueNetwork, metadata: dict | None = None) -> Path:
    """Write ``network`` and ``metadata`` to ``path`` atomically (temporary file + rename); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "game": game_parameters(network.game),
        "architecture": dict(network.architecture),
        "normalisation": network.normalisation,
        "dtype": str(network.center_first.dtype).removeprefix("torch."),
        "state_dict": {key: value.detach().cpu().clone() for key, value in network.state_dict().items()},
        "metadata": plain(dict(metadata or {})),
    }
    return write_atomically(payload, path)


def write_atomically(payload: dict, path: str | os.PathLike) -> Path:
    """torch.save ``payload`` to a temporary file beside ``path``, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            torch.save(payload, stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)  # mkstemp makes 0600; checkpoints are shared and shipped as package data
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def read(path: str | os.PathLike) -> dict:
    """The raw checkpoint dict, after checking it is a readable checkpoint with every required key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... on bad files
        raise ValueError(f"{path} is not a readable checkpoint (corrupted or truncated?): {error}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ValueError(f"{path} is not an hjgames value-network checkpoint (format {found!r}, want {FORMAT!r})")
    missing = [key for key in REQUIRED_KEYS if key not in payload]
    if missing:
        raise ValueError(f"checkpoint {path} lacks the keys {missing}")
    return payload


def load(path: str | os.PathLike, game: Game | None = None) -> Checkpoint:
    """Rebuild the network of a checkpoint; if ``game`` is given it must equal the checkpoint's game exactly."""
    payload = read(path)
    stored = payload["game"]
    try:  # parameters added since a checkpoint was written take their defaults
        stored = canonical_parameters(stored)
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"checkpoint {path} has an unusable game: {error}") from None
    if game is not None and game_parameters(game) != stored:
        wanted = game_parameters(game)
        differences = sorted(key for key in set(stored) | set(wanted) if stored.get(key) != wanted.get(key))
        details = ", ".join(f"{key}: checkpoint {stored.get(key)!r} vs requested {wanted.get(key)!r}"
                            for key in differences)
        raise ValueError(f"checkpoint {path} is for another game ({details})")
    try:
        checkpoint_game = game_from_parameters(stored)
        network = ValueNetwork(checkpoint_game, **payload["architecture"])
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"checkpoint {path} has an unusable game or architecture: {error}") from None
    if network.normalisation != payload["normalisation"]:
        raise ValueError(f"checkpoint {path} was normalised differently from its game's current hj box: "
                         f"{payload['normalisation']} vs {network.normalisation}")
    dtype = payload.get("dtype", "float32")
    if dtype not in ("float32", "float64"):
        raise ValueError(f"checkpoint {path} has unsupported dtype {dtype!r}")
    network = network.to(getattr(torch, dtype))
    try:
        network.load_state_dict(payload["state_dict"])
    except RuntimeError as error:
        raise ValueError(f"checkpoint {path} weights do not fit its architecture: {error}") from None
    return Checkpoint(network.eval(), payload["metadata"])
