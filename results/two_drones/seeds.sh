#!/bin/bash
# The shipped two-drone recipes over three training seeds, chosen on the validation set and reported on the test set:
#   SL:  SL 100k (tanh) on 1,000 X_GT states (400 from seed 0, 600 from seed 1)
#   HL:  HL 10k from that SL (residual weight 0.01)
# Two jobs at a time, one torch thread each; the BVP data is made (or completed) where missing.
#   bash results/two_drones/seeds.sh      (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", RECIPES="sl hl",
#                                         VALIDATION_N=200: fewer validation states; empty = the full 600)
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_two_drones}
VALIDATION_N=${VALIDATION_N:-}
source results/seeds_common.sh
data() { $H data --game two_drones "$@" --workers 2 --quiet; }
data --n 400 --domain gt --seed 0 --out $D/two_drones_train
data --n 600 --domain gt --seed 1 --out $D/two_drones_train_s1
data --validation-set ${VALIDATION_N:+--n $VALIDATION_N} --domain gt --out $D/two_drones_validation_gt
data --test-set --domain gt --out $D/two_drones_test_gt
TRAIN="$D/two_drones_train $D/two_drones_train_s1"
SL="--game two_drones --method sl --data $TRAIN --iterations 100000 --learning-rate 2e-3 --activation tanh
    --threads 1 --quiet"
HL="--game two_drones --method hl --data $TRAIN --pretrain-iterations 0 --iterations 10000 --learning-rate 5e-4
    --residual-weight 0.01 --activation tanh --threads 1 --quiet"
set -- $SEEDS
while [ $# -gt 0 ]; do  # two seeds at a time
    $H train $SL --seed $1 --out $R/sl_s$1.pt $(again $R/sl_s$1.pt) &
    [ $# -gt 1 ] && $H train $SL --seed $2 --out $R/sl_s$2.pt $(again $R/sl_s$2.pt) &
    wait; shift; [ $# -gt 0 ] && shift
done
if has hl; then
    for seed in $SEEDS; do
        $H train $HL --init $R/sl_s$seed.pt --seed $seed --out $R/hl_s$seed.pt $(again $R/hl_s$seed.pt) &
    done
    wait
fi
SETS="--test gt=$D/two_drones_test_gt --validation gt=$D/two_drones_validation_gt"
has hl && $H record --checkpoint $(for s in $SEEDS; do echo $R/hl_s$s.pt; done) --label hl-tanh-100k-from-sl-seeds \
    --results results/two_drones $SETS --ship --command "bash results/two_drones/seeds.sh (HL: $HL from SL: $SL)"
has sl && $H record --checkpoint $(for s in $SEEDS; do echo $R/sl_s$s.pt; done) --label sl-tanh-100k-seeds \
    --results results/two_drones $SETS --ship --command "bash results/two_drones/seeds.sh (SL: $SL)"
$H record --summary --results results --readme README.md
