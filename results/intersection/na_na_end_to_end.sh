#!/bin/bash
# The (na,na) recipe end to end, timed (the wall times are in results/intersection/README.md): BVP data (1,000 X_GT
# + 2 x 1,000 near-tie states, 2 workers) -> SL 100k (the shipped SL) -> HL 10k (2 torch threads; the shipped HL is
# the same on an SL of 70k iterations) -> evaluation on the v4 test sets (not timed in the budget). Each step prints
# the seconds since the start.
#   bash results/intersection/na_na_end_to_end.sh      (DATA=..., RUNS=..., HJGAMES=..., PYTHON=... to relocate)
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
P=${PYTHON:-python}
D=${DATA:-data/na_na_end_to_end}
R=${RUNS:-runs/na_na_end_to_end}
DATASETS="$D/nana_gt $D/nana_near1 $D/nana_near2"
mkdir -p "$R"
T0=$(date +%s)
stamp() { echo "$1 $(( $(date +%s) - T0 )) s"; }

$H data --game intersection --types na,na --n 1000 --domain gt --seed 0 --out $D/nana_gt --workers 2 --quiet
stamp data_gt
$P -m training.experiments.near_ties --states $D/nana_near1.npy --types na,na --count 1000 --gap 0.05 --seed 2
$H data --game intersection --types na,na --states $D/nana_near1.npy --out $D/nana_near1 --workers 2 --quiet
stamp data_near1
$P -m training.experiments.near_ties --states $D/nana_near2.npy --types na,na --count 1000 --gap 0.02 --seed 3
$H data --game intersection --types na,na --states $D/nana_near2.npy --out $D/nana_near2 --workers 2 --quiet
stamp data_near2
$H train --game intersection --types na,na --method sl --data $DATASETS --collision-free-only --out $R/sl_nana.pt \
    --seed 0 --minutes 40 --iterations 100000 --learning-rate 2e-3 --activation tanh --threads 2 --quiet > $R/sl_nana.log
stamp sl
$H train --game intersection --types na,na --method hl --data $DATASETS --collision-free-only --init $R/sl_nana.pt \
    --out $R/hl_nana.pt --seed 0 --minutes 30 --pretrain-iterations 0 --iterations 10000 --learning-rate 5e-4 \
    --residual-weight 0.01 --activation tanh --threads 2 --quiet > $R/hl_nana.log
stamp hl
for method in sl hl; do
    for test in gt xp; do
        $H evaluate --checkpoint $R/${method}_nana.pt --test-set data/intersection_na_na_test_${test}_v4 \
            --out $R/eval_${method}_$test > /dev/null
    done
done
stamp evaluated
