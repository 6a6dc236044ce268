#!/bin/bash
# Usage: scripts/outputs-run.sh BIN OUT: runs every command on small inputs into OUT, so that two
# builds can be compared byte for byte with scripts/outputs-compare.py (a refactor must give
# identical outputs).
set -u
R=$1; O=$2; rm -rf "$O"; mkdir -p "$O"
log() { echo "== $*" >>"$O/log.txt"; }
run() { log "$*"; "$@" >>"$O/log.txt" 2>&1; echo "rc=$?" >>"$O/log.txt"; }
run $R commands --seconds 60 --seed 3 --out $O/commands
run $R body --age-months 5 --out $O/body
run $R body --age-months 5 --mjcf $O/body/infant.xml
run $R demo --quick --seconds 400 --shuffled-seconds 100 --out $O/demo
run $R explore --age-months 5 --seconds 500 --seed 2 --commands random-walk --explore-seconds 300 --then-execute longest --out $O/consolidate
run $R analyze $O/consolidate
run $R primitives $O/consolidate --contribution 0.9 --memory online
cp $O/consolidate/primitives.json $O/consolidate/primitives-online.json
run $R primitives $O/consolidate --contribution 0.9
run $R realize $O/consolidate --contribution 0.9,1.0 --sequence longest --starts 3 --random-masks 2
run $R replay $O/consolidate/run.trace
run $R replay $O/demo/explore/run.trace
run $R report $O/demo
run $R sweep --age-months 5 --seeds 2 --jobs 1 --quick --seconds 150 --out $O/sweep
# bad arguments: one line each
run $R explore --seconds -1
run $R analyze /nonexistent
run $R realize $O/consolidate --contribution 2
