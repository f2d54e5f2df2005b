#!/bin/bash
# Branch value model of the (na,na) intersection over three training seeds, chosen on the validation sets and
# reported on the test sets, beside the shipped smooth SL and HL on the same test sets:
#   data:   1,000 X_GT states with every class's equilibrium (--branches); validation 200 X_GT + 200 X_XP states
#   branch: a head per passing order (joint 64x64x64 tanh) + feasibility (32x32), SL 20k iterations, batch 512
#   bash results/intersection/branch_na_na.sh   (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", TRAJECTORIES=1000)
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
D=${DATA:-data}
R=${RUNS:-runs/branch_na_na}
SEEDS=${SEEDS:-0 1 2}
TRAJECTORIES=${TRAJECTORIES:-1000}
mkdir -p "$R"
again() { [ -f "$1.train.pt" ] && echo --resume || echo --overwrite; }  # a rerun continues an interrupted run
data() { $H data --game intersection --types na,na "$@" --workers 2 --quiet; }
data --n 1000 --domain gt --seed 0 --branches --out $D/intersection_na_na_branches
BRANCH="--game intersection --types na,na --method branch --data $D/intersection_na_na_branches
    --trajectories $TRAJECTORIES --iterations 20000 --learning-rate 2e-3 --activation tanh --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $BRANCH --seed $seed --out $R/branch_s$seed.pt $(again $R/branch_s$seed.pt) &
done
wait
data --validation-set --n 200 --domain gt --out $D/intersection_na_na_validation_gt
data --validation-set --n 200 --domain xp --out $D/intersection_na_na_validation_xp
data --test-set --domain gt --out $D/intersection_na_na_test_gt
data --test-set --domain xp --out $D/intersection_na_na_test_xp
TESTS="--test gt=$D/intersection_na_na_test_gt --test xp=$D/intersection_na_na_test_xp"
VALIDATION="--validation gt=$D/intersection_na_na_validation_gt --validation xp=$D/intersection_na_na_validation_xp"
$H record --checkpoint $(for s in $SEEDS; do echo $R/branch_s$s.pt; done) --label branch-tanh-20k-seeds \
    --results results/intersection $TESTS $VALIDATION --ship \
    --command "bash results/intersection/branch_na_na.sh (branch: $BRANCH)"
for method in sl hl; do  # the shipped smooth models on the same test sets
    $H record --checkpoint controllers/pretrained/intersection_na_na_$method.pt --label shipped-$method-current-tests \
        --results results/intersection $TESTS --command "the shipped checkpoint, rescored"
done
$H record --summary --results results --readme README.md
