"""Evaluate a trained checkpoint on the intersection test sets and (re)write ``tables.md`` here.

    python results/intersection/record.py --checkpoint runs/hl_a_a.pt --label hl --command "hjgames train ..." \\
        --test gt=data/intersection_a_a_test_gt --test xp=data/intersection_a_a_test_xp

The same as ``hjgames record --results results/intersection ...`` (see :mod:`training.experiments.record`).
"""

from __future__ import annotations

import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent

if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parents[1]))
    from training.cli import main

    sys.exit(main(["record", "--results", str(HERE), *sys.argv[1:]]))
