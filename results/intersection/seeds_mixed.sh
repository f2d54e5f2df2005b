#!/bin/bash
# The shipped mixed-pair recipes, (a,na) and (na,a), over three training seeds, chosen on the validation sets and
# reported on the test sets. Both pairs train on the same (a,na) trajectories ((na,a) with the players swapped, which
# is exact) and are scored on the same sets swapped:
#   SL:  SL 100k on the collision-free equilibria
#   HL:  HL 10k from that SL (costate weight 1, residual weight 0.01)
# Two jobs at a time, one torch thread each; the BVP data is made (or completed) where missing.
#   bash results/intersection/seeds_mixed.sh   (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", PAIRS="a,na na,a")
set -e
cd "$(dirname "$0")/../.."
R=${RUNS:-runs/seeds_mixed}
PAIRS=${PAIRS:-a,na na,a}
source results/seeds_common.sh
swap() { [ "$1" = "na,a" ] && echo --swap-players || true; }
data() { $H data --game intersection --types a,na "$@" --workers 2 --quiet; }
data --n 1000 --domain gt --seed 0 --out $D/intersection_a_na_train
data --validation-set --domain gt --out $D/intersection_a_na_validation_gt
data --validation-set --domain xp --out $D/intersection_a_na_validation_xp
data --test-set --domain gt --out $D/intersection_a_na_test_gt_v4
data --test-set --domain xp --out $D/intersection_a_na_test_xp_v4
COMMON="--game intersection --data $D/intersection_a_na_train --collision-free-only --activation tanh --threads 1 --quiet"
SL="--method sl --iterations 100000 --learning-rate 2e-3"
HL="--method hl --pretrain-iterations 0 --iterations 10000 --learning-rate 5e-4 --residual-weight 0.01"
jobs=()
for pair in $PAIRS; do for seed in $SEEDS; do jobs+=("$pair $seed"); done; done
run_two() {  # run "$@" for each job, two at a time
    local step=$1 i
    for ((i = 0; i < ${#jobs[@]}; i += 2)); do
        $step ${jobs[i]} &
        [ -n "${jobs[i + 1]:-}" ] && $step ${jobs[i + 1]} &
        wait
    done
}
sl() { local name=${1/,/_}; $H train $COMMON --types $1 $(swap $1) $SL --seed $2 --out $R/sl_${name}_s$2.pt \
    $(again $R/sl_${name}_s$2.pt); }
hl() { local name=${1/,/_}; $H train $COMMON --types $1 $(swap $1) $HL --init $R/sl_${name}_s$2.pt --seed $2 \
    --out $R/hl_${name}_s$2.pt $(again $R/hl_${name}_s$2.pt); }
run_two sl
run_two hl
SETS="--test gt=$D/intersection_a_na_test_gt_v4 --test xp=$D/intersection_a_na_test_xp_v4
      --validation gt=$D/intersection_a_na_validation_gt --validation xp=$D/intersection_a_na_validation_xp"
for pair in $PAIRS; do
    name=${pair/,/_}
    $H record --checkpoint $(for s in $SEEDS; do echo $R/sl_${name}_s$s.pt; done) --label sl-tanh-100k-seeds \
        --results results/intersection $SETS $(swap $pair) --ship \
        --command "bash results/intersection/seeds_mixed.sh (SL: $COMMON --types $pair $(swap $pair) $SL)"
    $H record --checkpoint $(for s in $SEEDS; do echo $R/hl_${name}_s$s.pt; done) --label hl-tanh-100k-from-sl-seeds \
        --results results/intersection $SETS $(swap $pair) --ship \
        --command "bash results/intersection/seeds_mixed.sh (HL: $COMMON --types $pair $(swap $pair) $HL from the SL seed)"
done
$H record --summary --results results --readme README.md
