#!/bin/bash
# Branch value model of a game without type pairs (lane_change, narrow_road, two_drones) over three training seeds,
# chosen on the validation set and reported on the test set beside the shipped smooth HL and SL (rows *-seeds of
# results/<game>/seeds.sh, the same test set):
#   data:   TRAIN_N (300) X_GT states with every class's equilibrium (--branches: the game's interaction classes),
#           the validation set (VALIDATION_N states; empty: the full 600; in VALIDATION, by default
#           DATA/GAME_validation_gt) and the test set where missing
#   branch: a value head and a costate head per class (3 x 128 tanh, controls from the costate heads), feasibility
#           (32 x 32), SL 20k iterations, batch 512, C2 = 0.3, and OPTIONS (more `hjgames train` flags) under LABEL
#   FROM:   a label whose trained seeds (in RUNS's parent folder) are copied in and resumed with OPTIONS, which then
#           may change only what a resume may (the selection: --feasibility-threshold, --colliding-margin,
#           --clean-controls, --hysteresis): a finished run is exported again with them, at no training cost
#   TRAIN_DATA_OPTIONS: more `hjgames data` flags for the branch states (e.g. "--skip-within-class no"), which then go
#           to TRAIN_DATA (a folder name under DATA; by default GAME_branches_TRAIN_N)
#   bash results/branch_seeds.sh GAME   (DATA=..., RUNS=..., HJGAMES=..., SEEDS="0 1 2", TRAIN_N=300, VALIDATION_N=,
#                                        VALIDATION=, OPTIONS=, LABEL=, SHIP=--ship or empty, FROM=,
#                                        TRAIN_DATA_OPTIONS=, TRAIN_DATA=)
set -e
GAME=${1:?usage: bash results/branch_seeds.sh GAME (a game without type pairs: lane_change, narrow_road or two_drones)}
cd "$(dirname "$0")/.."
[ -d results/$GAME ] || { echo "no results/$GAME: GAME is a game's name (hjgames_env.games.GAMES)" >&2; exit 2; }
TRAIN_N=${TRAIN_N:-300}
VALIDATION_N=${VALIDATION_N:-}
OPTIONS=${OPTIONS:-}
LABEL=${LABEL:-branch-costate-heads-h128-20k-$TRAIN_N-states-seeds}
SHIP=${SHIP---ship}  # empty: record without shipping
R=${RUNS:-runs/$GAME/$LABEL}
FROM=${FROM:-}
source results/seeds_common.sh
VALIDATION=${VALIDATION:-$D/${GAME}_validation_gt}
TRAIN_DATA_OPTIONS=${TRAIN_DATA_OPTIONS:-}
TRAIN=$D/${TRAIN_DATA:-${GAME}_branches_$TRAIN_N}
for seed in ${FROM:+$SEEDS}; do
    [ -f $R/branch_s$seed.pt.train.pt ] || cp "$(dirname $R)/$FROM/branch_s$seed".{pt,pt.train.pt,csv} $R/
done
data() { $H data --game $GAME "$@" --workers 2 --quiet; }
data --n $TRAIN_N --domain gt --seed 0 --branches $TRAIN_DATA_OPTIONS --out $TRAIN
data --validation-set ${VALIDATION_N:+--n $VALIDATION_N} --domain gt --out $VALIDATION
data --test-set --domain gt --out $D/${GAME}_test_gt
BRANCH="--game $GAME --method branch --data $TRAIN --iterations 20000
    --learning-rate 2e-3 --activation tanh --control costate --costate-weight 0.3 --hidden 128,128,128 $OPTIONS
    --threads 1 --quiet"
for seed in $SEEDS; do
    $H train $BRANCH --seed $seed --out $R/branch_s$seed.pt $(again $R/branch_s$seed.pt) &
done
wait
$H record --checkpoint $(for s in $SEEDS; do echo $R/branch_s$s.pt; done) --label $LABEL \
    --results results/$GAME --test gt=$D/${GAME}_test_gt --validation gt=$VALIDATION $SHIP \
    --command "TRAIN_N=$TRAIN_N VALIDATION_N=$VALIDATION_N VALIDATION=$VALIDATION OPTIONS='$OPTIONS' \
${TRAIN_DATA_OPTIONS:+TRAIN_DATA_OPTIONS='$TRAIN_DATA_OPTIONS' TRAIN_DATA=${TRAIN#$D/} }\
${FROM:+FROM=$FROM }bash \
results/branch_seeds.sh $GAME \
(branch: $BRANCH)"
$H record --summary --results results --readme README.md
