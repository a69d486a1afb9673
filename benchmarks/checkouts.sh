#!/usr/bin/env bash
# Side by side: the same usmforce command in two checkouts (each built, with its .venv), alternating, N rounds;
# prints the whole command's wall time per round. Example (docs/performance.md, "A suite with every file"):
#   benchmarks/checkouts.sh /tmp/before . 2 suite paper --flavour native --workers 2
set -euo pipefail
before=$1 after=$2 rounds=$3
shift 3
for r in $(seq "$rounds"); do
  for side in before after; do
    dir=${!side}
    out=$(mktemp -d)
    start=$(date +%s.%N)
    (cd "$dir" && .venv/bin/usmforce -q "$@" --out "$out" > /dev/null)
    echo "round $r $side $(echo "$(date +%s.%N) - $start" | bc) s"
    rm -rf "$out"
  done
done
