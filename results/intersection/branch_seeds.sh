#!/bin/bash
# Branch value model of an intersection type pair over three training seeds, chosen on the validation sets and
# reported on the test sets, beside the shipped smooth SL and HL on the same test sets:
#   data:   1,000 X_GT states with every class's equilibrium (--branches); validation sets of VALIDATION_N states
#   branch: a head per passing order (joint 64x64x64 tanh) + feasibility (32x32), SL 20k iterations, batch 512
#   bash results/intersection/branch_seeds.sh   (TYPES=na,na, DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2",
#                                                VALIDATION_N=200, TEST_SUFFIX=; (a,a): TYPES=a,a VALIDATION_N= TEST_SUFFIX=_v4)
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
D=${DATA:-data}
TYPES=${TYPES:-na,na}
PAIR=${TYPES/,/_}
R=${RUNS:-runs/branch_$PAIR}
SEEDS=${SEEDS:-0 1 2}
VALIDATION_N=${VALIDATION_N-200}  # empty: the full 600 + 500 validation states
SIZE=${VALIDATION_N:+--n $VALIDATION_N}
TEST_SUFFIX=${TEST_SUFFIX:-}
mkdir -p "$R"
again() { [ -f "$1.train.pt" ] && echo --resume || echo --overwrite; }  # a rerun continues an interrupted run
data() { $H data --game intersection --types $TYPES "$@" --workers 2 --quiet; }
data --n 1000 --domain gt --seed 0 --branches --out $D/intersection_${PAIR}_branches
BRANCH="--game intersection --types $TYPES --method branch --data $D/intersection_${PAIR}_branches
    --iterations 20000 --learning-rate 2e-3 --activation tanh --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $BRANCH --seed $seed --out $R/branch_s$seed.pt $(again $R/branch_s$seed.pt) &
done
wait
data --validation-set $SIZE --domain gt --out $D/intersection_${PAIR}_validation_gt
data --validation-set $SIZE --domain xp --out $D/intersection_${PAIR}_validation_xp
data --test-set --domain gt --out $D/intersection_${PAIR}_test_gt$TEST_SUFFIX
data --test-set --domain xp --out $D/intersection_${PAIR}_test_xp$TEST_SUFFIX
TESTS="--test gt=$D/intersection_${PAIR}_test_gt$TEST_SUFFIX --test xp=$D/intersection_${PAIR}_test_xp$TEST_SUFFIX"
VALIDATION="--validation gt=$D/intersection_${PAIR}_validation_gt --validation xp=$D/intersection_${PAIR}_validation_xp"
$H record --checkpoint $(for s in $SEEDS; do echo $R/branch_s$s.pt; done) --label branch-tanh-20k-seeds \
    --results results/intersection $TESTS $VALIDATION --ship \
    --command "TYPES=$TYPES bash results/intersection/branch_seeds.sh (branch: $BRANCH)"
for method in sl hl; do  # the shipped smooth models on the same test sets
    $H record --checkpoint controllers/pretrained/intersection_${PAIR}_$method.pt --label shipped-$method-current-tests \
        --results results/intersection $TESTS --command "the shipped checkpoint, rescored on the current test sets"
done
$H record --summary --results results --readme README.md
