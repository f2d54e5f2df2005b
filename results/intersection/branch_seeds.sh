#!/bin/bash
# Branch value model of an intersection type pair over three training seeds, chosen on the validation sets and
# reported on the test sets, beside the shipped smooth SL and HL on the same test sets:
#   data:   TRAIN_N (1,000) X_GT states with every class's equilibrium (--branches); validation sets of VALIDATION_N
#   branch: a head per passing order (joint 64x64x64 tanh) + feasibility (32x32), SL 20k iterations, batch 512,
#           and OPTIONS (more `hjgames train` flags, e.g. "--control costate --costate-weight 0") under LABEL
#   bash results/intersection/branch_seeds.sh   (TYPES=na,na, DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2",
#                                                VALIDATION_N=200, TEST_SUFFIX=, TRAIN_N=, OPTIONS=, LABEL=,
#                                                SHIP=--ship or empty; (a,a): TYPES=a,a VALIDATION_N= TEST_SUFFIX=_v4;
#                                                (na,a): TYPES=na,a DATA_TYPES=a,na: the (a,na) data and sets,
#                                                players swapped, which is exact; TRAIN_DATA_OPTIONS: more
#                                                `hjgames data` flags for the branch states, e.g. "--time-step
#                                                0.02", which then go to TRAIN_DATA, a folder name under DATA)
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
D=${DATA:-data}
TYPES=${TYPES:-na,na}
PAIR=${TYPES/,/_}
DATA_TYPES=${DATA_TYPES:-$TYPES}  # the pair whose BVP data and sets are used (swapped where it is not TYPES)
DATA_PAIR=${DATA_TYPES/,/_}
SWAP=$([ "$DATA_TYPES" != "$TYPES" ] && echo --swap-players || true)
TRAIN_N=${TRAIN_N:-}  # empty: 1,000 states in intersection_<pair>_branches, else TRAIN_N in ..._branches_<TRAIN_N>
TRAIN_DATA_OPTIONS=${TRAIN_DATA_OPTIONS:-}
TRAIN=$D/${TRAIN_DATA:-intersection_${DATA_PAIR}_branches${TRAIN_N:+_$TRAIN_N}}
OPTIONS=${OPTIONS:-}
LABEL=${LABEL:-branch-tanh-20k-seeds}
SHIP=${SHIP---ship}  # empty: record without shipping
R=${RUNS:-runs/$LABEL/$PAIR}
SEEDS=${SEEDS:-0 1 2}
VALIDATION_N=${VALIDATION_N-200}  # empty: the full 600 + 500 validation states
SIZE=${VALIDATION_N:+--n $VALIDATION_N}
TEST_SUFFIX=${TEST_SUFFIX:-}
mkdir -p "$R"
again() { [ -f "$1.train.pt" ] && echo --resume || echo --overwrite; }  # a rerun continues an interrupted run
data() { $H data --game intersection --types $DATA_TYPES "$@" --workers 2 --quiet; }
data --n ${TRAIN_N:-1000} --domain gt --seed 0 --branches $TRAIN_DATA_OPTIONS --out $TRAIN
BRANCH="--game intersection --types $TYPES $SWAP --method branch --data $TRAIN
    --iterations 20000 --learning-rate 2e-3 --activation tanh $OPTIONS --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $BRANCH --seed $seed --out $R/branch_s$seed.pt $(again $R/branch_s$seed.pt) &
done
wait
data --validation-set $SIZE --domain gt --out $D/intersection_${DATA_PAIR}_validation_gt
data --validation-set $SIZE --domain xp --out $D/intersection_${DATA_PAIR}_validation_xp
data --test-set --domain gt --out $D/intersection_${DATA_PAIR}_test_gt$TEST_SUFFIX
data --test-set --domain xp --out $D/intersection_${DATA_PAIR}_test_xp$TEST_SUFFIX
TESTS="--test gt=$D/intersection_${DATA_PAIR}_test_gt$TEST_SUFFIX --test xp=$D/intersection_${DATA_PAIR}_test_xp$TEST_SUFFIX"
VALIDATION="--validation gt=$D/intersection_${DATA_PAIR}_validation_gt --validation xp=$D/intersection_${DATA_PAIR}_validation_xp"
$H record --checkpoint $(for s in $SEEDS; do echo $R/branch_s$s.pt; done) --label $LABEL \
    --results results/intersection $TESTS $VALIDATION $SWAP $SHIP \
    --command "TYPES=$TYPES DATA_TYPES=$DATA_TYPES TRAIN_N=$TRAIN_N OPTIONS='$OPTIONS' \
${TRAIN_DATA_OPTIONS:+TRAIN_DATA_OPTIONS='$TRAIN_DATA_OPTIONS' TRAIN_DATA=${TRAIN#$D/} }\
bash results/intersection/branch_seeds.sh (branch: $BRANCH)"
for method in sl hl; do  # the shipped smooth models on the same test sets
    $H record --checkpoint controllers/pretrained/intersection_${PAIR}_$method.pt --label shipped-$method-current-tests \
        --results results/intersection $TESTS $SWAP --command "the shipped checkpoint, rescored on the current test sets"
done
$H record --summary --results results --readme README.md
