#!/bin/bash
# Branch value model of the lane change over three training seeds, chosen on the validation set and reported on the
# test set beside the shipped smooth HL and SL (rows *-seeds of seeds.sh, the same test set):
#   data:   TRAIN_N (300) X_GT states with every class's equilibrium (--branches: who ends ahead)
#   branch: a value head and a costate head per class (3 x 128 tanh, controls from the costate heads), feasibility
#           (32 x 32), SL 20k iterations, batch 512, C2 = 0.3, and OPTIONS (more `hjgames train` flags) under LABEL
#   bash results/lane_change/branch_seeds.sh   (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", TRAIN_N=300,
#                                               OPTIONS=, LABEL=, SHIP=--ship or empty)
set -e
cd "$(dirname "$0")/../.."
TRAIN_N=${TRAIN_N:-300}
OPTIONS=${OPTIONS:-}
LABEL=${LABEL:-branch-costate-heads-h128-20k-$TRAIN_N-states-seeds}
SHIP=${SHIP---ship}  # empty: record without shipping
R=${RUNS:-runs/$LABEL}
source results/seeds_common.sh
data() { $H data --game lane_change "$@" --workers 2 --quiet; }
data --n $TRAIN_N --domain gt --seed 0 --branches --out $D/lane_change_branches_$TRAIN_N
data --validation-set --domain gt --out $D/lane_change_validation_gt
data --test-set --domain gt --out $D/lane_change_test_gt
BRANCH="--game lane_change --method branch --data $D/lane_change_branches_$TRAIN_N --iterations 20000
    --learning-rate 2e-3 --activation tanh --control costate --costate-weight 0.3 --hidden 128,128,128 $OPTIONS
    --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $BRANCH --seed $seed --out $R/branch_s$seed.pt $(again $R/branch_s$seed.pt) &
done
wait
$H record --checkpoint $(for s in $SEEDS; do echo $R/branch_s$s.pt; done) --label $LABEL \
    --results results/lane_change --test gt=$D/lane_change_test_gt --validation gt=$D/lane_change_validation_gt $SHIP \
    --command "TRAIN_N=$TRAIN_N OPTIONS='$OPTIONS' bash results/lane_change/branch_seeds.sh (branch: $BRANCH)"
$H record --summary --results results --readme README.md
