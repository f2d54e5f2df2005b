#!/bin/bash
# The mixed pairs (a,na) and (na,a), end to end and timed (the wall times are in results/intersection/README.md):
# BVP data (1,000 X_GT (a,na) states, 2 workers; (na,a) trains on the same trajectories with the players swapped,
# which is exact) -> SL 100k -> HL 10k (2 torch threads) for each pair; `hjgames record` evaluates them afterwards
# (not timed in the budget). Each step prints the seconds since the start.
#   bash results/intersection/mixed_end_to_end.sh      (DATA=..., RUNS=..., HJGAMES=... to relocate)
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
D=${DATA:-data/mixed_end_to_end}
R=${RUNS:-runs/mixed_end_to_end}
mkdir -p "$R"
T0=$(date +%s)
stamp() { echo "$1 $(( $(date +%s) - T0 )) s"; }

$H data --game intersection --types a,na --n 1000 --domain gt --seed 0 --out $D/ana_gt --workers 2 --quiet
stamp data
for pair in a,na na,a; do
    name=${pair/,/_}
    swap=""
    [ "$pair" = "na,a" ] && swap="--swap-players"
    $H train --game intersection --types $pair --method sl --data $D/ana_gt $swap --collision-free-only \
        --out $R/sl_$name.pt --seed 0 --minutes 40 --iterations 100000 --learning-rate 2e-3 --activation tanh \
        --threads 2 --quiet > $R/sl_$name.log
    stamp sl_$name
    $H train --game intersection --types $pair --method hl --data $D/ana_gt $swap --collision-free-only \
        --init $R/sl_$name.pt --out $R/hl_$name.pt --seed 0 --minutes 30 --pretrain-iterations 0 --iterations 10000 \
        --learning-rate 5e-4 --residual-weight 0.01 --activation tanh --threads 2 --quiet > $R/hl_$name.log
    stamp hl_$name
done
