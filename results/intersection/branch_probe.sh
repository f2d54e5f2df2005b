#!/bin/bash
# Validation probes of the intersection (na,na) branch recipe: seed 0 of the 80-wide recipe (20k iterations, C2 = 0.1)
# with more `hjgames train` flags, scored on the X_GT and X_XP validation sets (the test sets are not touched):
#   bash results/intersection/branch_probe.sh NAME [FLAGS...]    -> RUNS/NAME/branch.pt, RUNS/NAME/s0_gt, s0_xp
#   CHECKPOINT=branch.pt bash results/intersection/branch_probe.sh NAME    (score a trained model instead)
#   bash results/intersection/branch_probe.sh --table    -> results/intersection/branch_training_na_na_validation.md
# (RUNS=runs/probe_nana, DATA=data, HJGAMES=hjgames, PYTHON=python; the validation sets as branch_seeds.sh makes them)
# The table's probes, NAME FLAGS (RECIPE_20K and RECIPE_80K: seed 0 of the rows of those recipes in tables.md):
#   CHECKPOINT=RECIPE_20K baseline20k | it40k --iterations 40000 | it40k-nocostate --iterations 40000
#   --costate-loss false | near0.5-0.2 --near-share 0.5 --near-fraction 0.2 | relu --activation relu | gelu
#   --activation gelu | CHECKPOINT=RECIPE_80K 80k-recipe; the 80k recipe's flags, "--costate-loss false
#   --initial-batch-size 128 --iterations 80000", and: lr3e-3-80k-no-value-costate-ib128 --learning-rate 3e-3 |
#   b256-110k-no-value-costate-ib128 --batch-size 256 --iterations 110000 | control10-80k-no-value-costate-ib128
#   --control-head-weight 10
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
D=${DATA:-data}
R=${RUNS:-runs/probe_nana}
if [ "$1" = --table ]; then
    rows=()
    while IFS='|' read -r name label; do
        for set in gt xp; do rows+=("$label=$R/$name/s0_$set"); done
    done <<'ROWS'
baseline20k|(na,na) 20k iterations (the 80-wide recipe), seed 0
it40k|(na,na) 40k iterations, seed 0
it40k-nocostate|(na,na) 40k iterations, no costate term on the value heads (--costate-loss false), seed 0
near0.5-0.2|(na,na) 20k, near share 0.5 of the nearest 0.2, seed 0
relu|(na,na) 20k, relu, seed 0
gelu|(na,na) 20k, gelu, seed 0
80k-recipe|(na,na) 80k, --costate-loss false --initial-batch-size 128 (the 80k recipe), seed 0
lr3e-3-80k-no-value-costate-ib128|(na,na) the 80k recipe, learning rate 3e-3 (2e-3), seed 0
b256-110k-no-value-costate-ib128|(na,na) the 80k recipe, batch 256 (512) for 110k iterations, seed 0
control10-80k-no-value-costate-ib128|(na,na) the 80k recipe, --control-head-weight 10 (0), seed 0
ROWS
    exec ${PYTHON:-python} -m training.experiments.metrics_table "${rows[@]}" \
        --out results/intersection/branch_training_na_na_validation.md
fi
if [ $# -lt 1 ]; then
    echo "usage: bash results/intersection/branch_probe.sh NAME [hjgames train flags...] | --table" >&2
    exit 2
fi
name=$1; shift
out=$R/$name
mkdir -p "$out"
checkpoint=${CHECKPOINT:-$out/branch.pt}
if [ -z "$CHECKPOINT" ]; then
    $H train --game intersection --types na,na --method branch --data $D/intersection_na_na_branches \
        --iterations 20000 --learning-rate 2e-3 --activation tanh --control costate --costate-weight 0.1 \
        --hidden 80,80,80 --initial-weight 0.3 --initial-costate-head-weight 0 --threads 1 --quiet --seed 0 "$@" \
        --out "$checkpoint" $([ -f "$checkpoint.train.pt" ] && echo --resume || echo --overwrite) \
        > "$out/train.log" 2>&1  # a rerun continues an interrupted probe
fi
for set in gt xp; do
    $H evaluate --checkpoint "$checkpoint" --test-set $D/intersection_na_na_validation_$set --out "$out/s0_$set" \
        --no-plots > "$out/eval_$set.log" 2>&1
done
