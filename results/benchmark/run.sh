#!/bin/bash
# The shipped HL and SL checkpoints in self-play on every shipped reference set, one JSON each, then README.md:
#   bash results/benchmark/run.sh   (HJGAMES=..., METHODS="hl sl")
set -e
cd "$(dirname "$0")/../.."
H=${HJGAMES:-hjgames}
OUT=results/benchmark
METHODS=${METHODS:-hl sl}
run() {  # game, types ("" for none), set, method
  local name=$1${2:+_${2/,/_}}_$3
  grep -q "\"$name\": {" training/benchmark/sets/manifest.json || { echo "$name: no reference set shipped"; return; }
  $H benchmark --game "$1" ${2:+--types $2} --set "$3" --agent "pretrained:$4" --quiet --out "$OUT/${name}_$4.json"
}
for method in $METHODS; do
  for types in a,a a,na na,a na,na; do
    for set in gt xp; do run intersection $types $set $method; done
  done
  for game in lane_change narrow_road two_drones; do run $game "" gt $method; done
done
$H benchmark --table "$OUT"
