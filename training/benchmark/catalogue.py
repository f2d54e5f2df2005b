"""The shipped reference sets: one ``.npz`` per game, type pair and domain, and a manifest checked on every load.

:data:`FOLDER` (package data) holds ``<name>.npz`` files and ``manifest.json``::

    {"version": "1", "sets": {"intersection_a_na_gt": {"file", "sha256", "game", "domain", "states", "converged",
     "collision_free", "interaction_classes", "source": {"path", "swapped_players", "metadata"}}, ...}}

``hjgames benchmark-sets`` builds them from BVP test sets (:func:`build`); :func:`load` refuses a file whose
sha256 is not the manifest's.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from hjgames_env.games import Game, canonical_parameters, game_from_parameters, game_parameters
from training.benchmark.reference import ReferenceSet
from training.groundtruth.dataset import Dataset
from training.runtime.atomic import write_bytes, write_json

FOLDER = Path(__file__).resolve().parent / "sets"
MANIFEST = "manifest.json"
#: Version of the shipped reference sets (raise it when their sources change).
VERSION = "1"


class ReferenceSetError(ValueError):
    """A reference set is missing, or its file does not match the manifest."""


def set_name(game: Game, domain: str) -> str:
    """``<game>[_<type 1>_<type 2>]_<domain>``, e.g. ``intersection_a_na_gt``, ``lane_change_gt``."""
    types = getattr(game, "types", None)
    return "_".join([game.name, *(types or ()), domain])


def sha256(content: bytes) -> str:
    """Hex SHA-256 of ``content``."""
    return hashlib.sha256(content).hexdigest()


def read_manifest(folder: str | os.PathLike = FOLDER) -> dict:
    """The manifest of ``folder`` (an empty one where there is none)."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return {"version": VERSION, "sets": {}}
    return json.loads(path.read_text())


def load(game: Game, domain: str = "gt", folder: str | os.PathLike = FOLDER) -> tuple[ReferenceSet, dict]:
    """The reference set of ``game`` and ``domain`` with its manifest entry (plus ``name`` and ``version``),
    after checking the file's sha256 against the manifest."""
    manifest = read_manifest(folder)
    name = set_name(game, domain)
    entry = manifest["sets"].get(name)
    if entry is None:
        shipped = ", ".join(sorted(manifest["sets"])) or "none"
        raise ReferenceSetError(f"no reference set {name!r} in {folder}; shipped: {shipped}")
    if canonical_parameters(entry["game"]) != game_parameters(game):
        raise ReferenceSetError(f"the reference set {name!r} is for {entry['game']}, not for {game}")
    path = Path(folder) / entry["file"]
    content = path.read_bytes()
    found = sha256(content)
    if found != entry["sha256"]:
        raise ReferenceSetError(f"the reference set {path} does not match its manifest: sha256 {found}, manifest "
                                f"{entry['sha256']}; the file was changed or damaged: reinstall hjgames or rebuild "
                                "it with `hjgames benchmark-sets`")
    return ReferenceSet.from_bytes(content, game, domain), {**entry, "name": name, "version": manifest["version"]}


def available(folder: str | os.PathLike = FOLDER) -> list[tuple[Game, str]]:
    """(game, domain) of every set in the manifest of ``folder``."""
    return [(game_from_parameters(entry["game"]), entry["domain"]) for entry in read_manifest(folder)["sets"].values()]


def build(path: str | os.PathLike, folder: str | os.PathLike = FOLDER, swap_players: bool = False,
          version: str | None = None) -> str:
    """Write the reference set of the BVP test set at ``path`` (its players exchanged with ``swap_players``:
    the (a,na) set gives (na,a)) into ``folder`` and its entry into the manifest; returns its name."""
    source = Dataset.load(path)
    dataset = source.swapped() if swap_players else source
    metadata = dict(dataset.metadata)
    if "game" not in metadata or "domain" not in metadata:
        raise ValueError(f"{path} names no game or domain in its metadata: not a test set of `hjgames data`")
    game = game_from_parameters(metadata["game"])
    reference = ReferenceSet.from_dataset(dataset, game, metadata["domain"])
    name = set_name(game, reference.domain)
    content = reference.to_bytes()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_bytes(folder / f"{name}.npz", content)
    manifest = read_manifest(folder)
    manifest["version"] = version or manifest.get("version", VERSION)
    manifest["sets"][name] = {
        "file": f"{name}.npz", "sha256": sha256(content), "game": game_parameters(game), "domain": reference.domain,
        "states": len(reference), "converged": int(reference.converged.sum()),
        "collision_free": int(reference.collision_free.sum()), "interaction_classes": list(reference.class_names),
        "source": {"path": str(path), "swapped_players": swap_players, "metadata": dict(source.metadata)},
    }
    manifest["sets"] = dict(sorted(manifest["sets"].items()))
    write_json(folder / MANIFEST, manifest)
    return name
