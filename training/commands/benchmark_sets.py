"""``hjgames benchmark-sets --test-set DIR [DIR ...] [--swapped DIR ...] [--out FOLDER]``: build reference sets.

Each BVP test set (``hjgames data --test-set``) gives one reference set (:mod:`training.benchmark.reference`): per
state x0, both equilibrium costs, the collision and converged flags and the equilibrium's interaction class, named
by its game, types and domain. ``--swapped`` builds the set of the players-exchanged game (the (a,na) test set
gives (na,a)). The files and their manifest entries (sha256, source path and metadata) go to FOLDER, by default
the package's own (:data:`training.benchmark.catalogue.FOLDER`); other sets of the manifest are kept.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from training.benchmark import catalogue


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.description = __doc__
    parser.add_argument("--test-set", nargs="+", default=[], metavar="DIR", help="BVP test sets (Dataset.load), one set each")
    parser.add_argument("--swapped", nargs="+", default=[], metavar="DIR",
                        help="BVP test sets to build with the players exchanged (a,na -> na,a)")
    parser.add_argument("--out", type=Path, default=catalogue.FOLDER,
                        help="folder of the .npz files and manifest.json (default: the package's)")
    parser.add_argument("--version", default=None,
                        help=f"version string of the sets (default: the manifest's, else {catalogue.VERSION})")


def run(args: argparse.Namespace) -> int:
    sources = [(path, False) for path in args.test_set] + [(path, True) for path in args.swapped]
    if not sources:
        raise ValueError("name at least one BVP test set: --test-set DIR or --swapped DIR")
    for path, swapped in sources:
        name = catalogue.build(path, args.out, swap_players=swapped, version=args.version)
        entry = catalogue.read_manifest(args.out)["sets"][name]
        print(f"{name}: {entry['states']} states ({entry['converged']} converged, {entry['collision_free']} "
              f"collision-free) from {path}{' (players swapped)' if swapped else ''}, sha256 {entry['sha256'][:12]}")
    print(f"wrote {Path(args.out) / catalogue.MANIFEST}")
    return 0
