#!/bin/bash
# The shipped (na,na) recipes over three training seeds, chosen on the validation sets and reported on the test sets:
#   data: 1,000 X_GT states, 1,000 near-tie states (arrival gap < 0.05 s) and 1,000 more (< 0.02 s)
#   SL:   SL 100k on the collision-free equilibria
#   HL:   HL 10k from that SL (costate weight 1, residual weight 0.01)
# The seeds side by side, one torch thread each; the BVP data is made (or completed) where missing.
#   bash results/intersection/seeds_na_na.sh   (DATA=..., RUNS=..., HJGAMES=..., PYTHON=..., SEEDS="0 1 2")
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_na_na}
P=${PYTHON:-python}
source results/seeds_common.sh
data() { $H data --game intersection --types na,na "$@" --workers 2 --quiet; }
near_ties() {  # near_ties NAME COUNT GAP SEED: BVP data on states whose arrival times differ by less than GAP
    [ -f $D/$1.npy ] || $P -m training.experiments.near_ties --states $D/$1.npy --types na,na --count $2 --gap $3 --seed $4
    data --states $D/$1.npy --out $D/$1
}
data --n 1000 --domain gt --seed 0 --out $D/intersection_na_na_train
near_ties intersection_na_na_train_near_ties_1 1000 0.05 2
near_ties intersection_na_na_train_near_ties_2 1000 0.02 3
data --validation-set --domain gt --out $D/intersection_na_na_validation_gt
data --validation-set --domain xp --out $D/intersection_na_na_validation_xp
data --test-set --domain gt --out $D/intersection_na_na_test_gt_v4
data --test-set --domain xp --out $D/intersection_na_na_test_xp_v4
TRAIN="$D/intersection_na_na_train $D/intersection_na_na_train_near_ties_1 $D/intersection_na_na_train_near_ties_2"
COMMON="--game intersection --types na,na --data $TRAIN --collision-free-only --activation tanh --threads 1 --quiet"
SL="--method sl --iterations 100000 --learning-rate 2e-3"
HL="--method hl --pretrain-iterations 0 --iterations 10000 --learning-rate 5e-4 --residual-weight 0.01"
for seed in $SEEDS; do
    $H train $COMMON $SL --seed $seed --out $R/sl_s$seed.pt $(again $R/sl_s$seed.pt) &
done
wait
for seed in $SEEDS; do
    $H train $COMMON $HL --init $R/sl_s$seed.pt --seed $seed --out $R/hl_s$seed.pt $(again $R/hl_s$seed.pt) &
done
wait
SETS="--test gt=$D/intersection_na_na_test_gt_v4 --test xp=$D/intersection_na_na_test_xp_v4
      --validation gt=$D/intersection_na_na_validation_gt --validation xp=$D/intersection_na_na_validation_xp"
$H record --checkpoint $(for s in $SEEDS; do echo $R/sl_s$s.pt; done) --label sl-tanh-100k-near-ties-seeds \
    --results results/intersection $SETS --ship --command "bash results/intersection/seeds_na_na.sh (SL: $COMMON $SL)"
$H record --checkpoint $(for s in $SEEDS; do echo $R/hl_s$s.pt; done) --label hl-tanh-100k-near-ties-from-sl-seeds \
    --results results/intersection $SETS --ship \
    --command "bash results/intersection/seeds_na_na.sh (HL: $COMMON $HL from the SL seed)"
$H record --summary --results results --readme README.md
