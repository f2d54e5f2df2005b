#!/bin/bash
# The shipped lane-change recipes over three training seeds, chosen on the validation set and reported on the test set:
#   SL:  SL 100k (tanh)
#   HL:  SL 10k (sin), then HL 3k from it (residual weight 0.01)
# One job at a time, one torch thread; the BVP data is made (or completed) where missing.
#   bash results/lane_change/seeds.sh      (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", RECIPES="sl hl")
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_lane_change}
source results/seeds_common.sh
data() { $H data --game lane_change "$@" --workers 2 --quiet; }
data --n 1000 --domain gt --seed 0 --out $D/lane_change_train
data --validation-set --domain gt --out $D/lane_change_validation_gt
data --test-set --domain gt --out $D/lane_change_test_gt
SL="--game lane_change --method sl --data $D/lane_change_train --iterations 100000 --learning-rate 2e-3
    --activation tanh --threads 1 --quiet"
INIT="--game lane_change --method sl --data $D/lane_change_train --iterations 10000 --learning-rate 2e-3
    --activation sin --threads 1 --quiet"
HL="--game lane_change --method hl --data $D/lane_change_train --pretrain-iterations 0 --iterations 3000
    --learning-rate 5e-4 --residual-weight 0.01 --activation sin --threads 1 --quiet"
for seed in $SEEDS; do
    if has hl; then
        $H train $INIT --seed $seed --out $R/sl_sin_s$seed.pt $(again $R/sl_sin_s$seed.pt)
        $H train $HL --init $R/sl_sin_s$seed.pt --seed $seed --out $R/hl_s$seed.pt $(again $R/hl_s$seed.pt)
    fi
    has sl && $H train $SL --seed $seed --out $R/sl_s$seed.pt $(again $R/sl_s$seed.pt)
done
SETS="--test gt=$D/lane_change_test_gt --validation gt=$D/lane_change_validation_gt"
has hl && $H record --checkpoint $(for s in $SEEDS; do echo $R/hl_s$s.pt; done) --label hl-sin-seeds \
    --results results/lane_change $SETS --ship --command "bash results/lane_change/seeds.sh (HL: $HL from SL: $INIT)"
has sl && $H record --checkpoint $(for s in $SEEDS; do echo $R/sl_s$s.pt; done) --label sl-tanh-100k-seeds \
    --results results/lane_change $SETS --ship --command "bash results/lane_change/seeds.sh (SL: $SL)"
$H record --summary --results results --readme README.md
