#!/bin/bash
# Runs every scene of scenes.txt (name, then `asfm run` arguments) with one asfm binary, one
# at a time, into OUT/TAG/NAME; a scene whose evaluation.json exists is skipped.
# usage: tools/scene-compare/run.sh BIN OUT TAG
# then:  python3 tools/scene-compare/compare.py OUT/TAG_A OUT/TAG_B
set -u
BIN=$1; DIR=$2/$3; HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$DIR"
while read -r name args; do
  [ -z "$name" ] && continue
  [ -f "$DIR/$name/evaluation.json" ] && continue
  rm -rf "${DIR:?}/$name"
  # shellcheck disable=SC2086
  "$BIN" -q run --out "$DIR/$name" --no-report $args > "$DIR/$name.log" 2>&1
done < "$HERE/scenes.txt"
