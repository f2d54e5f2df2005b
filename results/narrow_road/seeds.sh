#!/bin/bash
# The shipped narrow-road recipes over three training seeds, chosen on the validation set and reported on the test set:
#   SL:  SL 10k (tanh) on 300 X_GT states
#   HL:  HL 3k from that SL (residual weight 0.01)
# One job at a time, one torch thread; the BVP data is made (or completed) where missing.
#   bash results/narrow_road/seeds.sh      (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", RECIPES="sl hl",
#                                          VALIDATION_N=200: fewer validation states; empty = the full 600)
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_narrow_road}
VALIDATION_N=${VALIDATION_N:-}
source results/seeds_common.sh
data() { $H data --game narrow_road "$@" --workers 2 --quiet; }
data --n 300 --domain gt --seed 0 --out $D/narrow_road_train
data --validation-set ${VALIDATION_N:+--n $VALIDATION_N} --domain gt --out $D/narrow_road_validation_gt
data --test-set --domain gt --out $D/narrow_road_test_gt
SL="--game narrow_road --method sl --data $D/narrow_road_train --iterations 10000 --learning-rate 2e-3
    --activation tanh --threads 1 --quiet"
HL="--game narrow_road --method hl --data $D/narrow_road_train --pretrain-iterations 0 --iterations 3000
    --learning-rate 5e-4 --residual-weight 0.01 --activation tanh --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $SL --seed $seed --out $R/sl_s$seed.pt $(again $R/sl_s$seed.pt)
    has hl && $H train $HL --init $R/sl_s$seed.pt --seed $seed --out $R/hl_s$seed.pt $(again $R/hl_s$seed.pt)
done
SETS="--test gt=$D/narrow_road_test_gt --validation gt=$D/narrow_road_validation_gt"
has hl && $H record --checkpoint $(for s in $SEEDS; do echo $R/hl_s$s.pt; done) --label hl-tanh-from-sl-seeds \
    --results results/narrow_road $SETS --ship --command "bash results/narrow_road/seeds.sh (HL: $HL from SL: $SL)"
has sl && $H record --checkpoint $(for s in $SEEDS; do echo $R/sl_s$s.pt; done) --label sl-tanh-seeds \
    --results results/narrow_road $SETS --ship --command "bash results/narrow_road/seeds.sh (SL: $SL)"
$H record --summary --results results --readme README.md
