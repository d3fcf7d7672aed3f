#!/usr/bin/env bash
# Instructions per controller step, counted by valgrind's callgrind: a measure that does not
# move with the load of a shared VM (the same binary and input give the same count to a few
# instructions per step), for A/B comparisons of the step where the batch medians of
# `benches/step.rs` scatter by 5–10 % (BENCHMARKS.md). It counts instructions, not time: a
# change that trades instructions for memory traffic or dependency chains can count fewer and
# run slower, so a timed run still decides.
#
# Usage (from the repository root; needs valgrind, a Debian package):
#   tools/bench/step_instructions.sh [BENCH_BINARY]
# Without an argument the step benchmark is built (`cargo bench --no-run`) and the newest binary
# taken. For an A/B pair copy the binary of each commit aside and pass each path in turn.
# Prints, per case, the inclusive instruction count of `Controller::step` divided by its number
# of calls from the timing loop (the setup's calls outside it are not counted).
set -euo pipefail
cd "$(dirname "$0")/../.."
command -v valgrind >/dev/null || { echo "step_instructions: valgrind not found (apt-get install valgrind)" >&2; exit 1; }
bin=${1:-}
if [ -z "$bin" ]; then
  cargo bench -p safeteach --bench step --no-run >/dev/null 2>&1
  bin=$(ls -t target/release/deps/step-* | grep -v '\.d$' | head -1)
fi
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for case in panda6/free panda6/constrained panda6/four_shapes panda7/four_by_four panda6/all_limits; do
  valgrind --tool=callgrind --callgrind-out-file="$out" "$bin" --bench "step/$case\$" --profile-time 2 \
    >/dev/null 2>&1
  # The caller tree lists, above `Controller::step`, the calls into it with their count; the
  # one from criterion's `Bencher::iter` is the timing loop.
  # (Run from outside the repository: there callgrind_annotate omits the caller lists.)
  (cd / && callgrind_annotate --tree=caller "$out" 2>/dev/null) |
    grep -B6 '\*  .*Controller<_>::step \[' | grep 'Bencher<M>::iter' | head -1 |
    sed -E 's/^ *([0-9,]+).*\(([0-9,]+)x\).*/\1 \2/' | tr -d , |
    awk -v c="$case" '{ printf "%-22s %8.0f instructions/step (%d steps)\n", c, $1 / $2, $2 }'
done
