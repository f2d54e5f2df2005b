#!/bin/bash
# The lane change's branch models: results/branch_seeds.sh for GAME=lane_change (its options and defaults), with the
# runs folder the lane change's rows were recorded from.
RUNS=${RUNS:-runs/${LABEL:-branch-costate-heads-h128-20k-${TRAIN_N:-300}-states-seeds}} \
    exec bash "$(dirname "$0")/../branch_seeds.sh" lane_change
