# Shared by the seed scripts (results/*/seeds*.sh), sourced from the repository root with R (the runs folder) set:
# the command, data folder, seeds and recipes (HJGAMES, DATA, SEEDS, RECIPES to override) and two helpers.
H=${HJGAMES:-hjgames}
D=${DATA:-data}
SEEDS=${SEEDS:-0 1 2}
RECIPES=${RECIPES:-sl hl}
has() { [[ " $RECIPES " == *" $1 "* ]]; }  # is recipe $1 among RECIPES
again() { [ -f "$1.train.pt" ] && echo --resume || echo --overwrite; }  # a rerun continues an interrupted run
mkdir -p "$R"
