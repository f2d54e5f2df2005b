#!/bin/bash
# The shipped (a,a) recipes over three training seeds, chosen on the validation sets and reported on the test sets:
#   SL:  SL 100k (costate weight 1)
#   HL:  SL 100k with costate weight 0.1, then HL 10k from it (costate weight 1, residual weight 0.01)
# Two jobs at a time, one torch thread each; the BVP data is made (or completed) where missing.
#   bash results/intersection/seeds_a_a.sh      (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", RECIPES="sl hl")
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_a_a}
source results/seeds_common.sh
data() { $H data --game intersection --types a,a "$@" --workers 2 --quiet; }
data --n 1000 --domain gt --seed 0 --out $D/intersection_a_a_train
SL="--game intersection --types a,a --method sl --data $D/intersection_a_a_train --iterations 100000
    --learning-rate 2e-3 --activation tanh --threads 1 --quiet"
HL="--game intersection --types a,a --method hl --data $D/intersection_a_a_train --pretrain-iterations 0
    --iterations 10000 --learning-rate 5e-4 --residual-weight 0.01 --activation tanh --threads 1 --quiet"
for seed in $SEEDS; do
    has sl && $H train $SL --seed $seed --out $R/sl_s$seed.pt $(again $R/sl_s$seed.pt) &
    has hl && $H train $SL --costate-weight 0.1 --seed $seed --out $R/sl_cw0.1_s$seed.pt $(again $R/sl_cw0.1_s$seed.pt) &
    wait
done
for seed in $SEEDS; do
    has hl && $H train $HL --init $R/sl_cw0.1_s$seed.pt --seed $seed --out $R/hl_s$seed.pt $(again $R/hl_s$seed.pt) &
done
wait
data --validation-set --domain gt --out $D/intersection_a_a_validation_gt
data --validation-set --domain xp --out $D/intersection_a_a_validation_xp
data --test-set --domain gt --out $D/intersection_a_a_test_gt_v4
data --test-set --domain xp --out $D/intersection_a_a_test_xp_v4
SETS="--test gt=$D/intersection_a_a_test_gt_v4 --test xp=$D/intersection_a_a_test_xp_v4
      --validation gt=$D/intersection_a_a_validation_gt --validation xp=$D/intersection_a_a_validation_xp"
has sl && $H record --checkpoint $(for s in $SEEDS; do echo $R/sl_s$s.pt; done) --label sl-tanh-100k-seeds \
    --results results/intersection $SETS --ship --command "bash results/intersection/seeds_a_a.sh (SL: $SL)"
has hl && $H record --checkpoint $(for s in $SEEDS; do echo $R/hl_s$s.pt; done) \
    --label hl-tanh-100k-from-costate-weight-0.1-sl-seeds --results results/intersection $SETS --ship \
    --command "bash results/intersection/seeds_a_a.sh (HL: $HL from SL with --costate-weight 0.1)"
$H record --summary --results results --readme README.md
