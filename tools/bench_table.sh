#!/usr/bin/env bash
# The performance table of the README: `tissue-ecs bench` for each size and thread count, printed
# as Markdown. Each run times its steps in 5 segments and reports their median; the table keeps,
# per size and thread count, the run with the best median over ROUNDS runs alternating 1 and 2
# threads (the machines we share are noisy; the best is the least disturbed).
#
#   tools/bench_table.sh [ROUNDS] [CELLS...]      e.g. tools/bench_table.sh 3 64 256 1024 4096 16384
#
# Uses target/release/tissue-ecs (run `cargo build --release` first). Sizes of 4096 cells and more
# time 2000 steps after 3000 passive steps, smaller ones 6000. The last column is the share of the
# machine's CPU time the hypervisor stole during the kept run's timed steps (Linux /proc/stat).
# The memory column gives the peak, per bead, and per bead above what the process holds without
# a tissue (after a 4-cell warm-up run: the program, its threads and buffers, about 8 MiB). The
# "vs" column divides by the published code's rate, PUBLISHED (default 2.1e6, its rate on the
# machine the targets were set on; tools/published_code.sh measures it on this one).
set -euo pipefail
bin="$(dirname "$0")/../target/release/tissue-ecs"
rounds="${1:-3}"
published="${PUBLISHED:-2.1e6}"
shift || true
sizes=("${@:-64 256 1024 4096 16384}")
# shellcheck disable=SC2206
sizes=(${sizes[@]})
echo "| cells | beads | threads | steps/s | bead-steps/s (median segment) | vs $published | peak memory (B per bead; above the program) | host steal |"
echo "|---|---|---|---|---|---|---|---|"
for cells in "${sizes[@]}"; do
    steps=6000
    if [ "$cells" -ge 4096 ]; then steps=2000; fi
    declare -A best=() line=()
    for _ in $(seq "$rounds"); do
        for threads in 1 2; do
            out="$("$bin" bench --cells "$cells" --threads "$threads" --steps "$steps" --relax 3000)"
            rate="$(sed -E 's/.*median ([0-9.e+]+),.*/\1/' <<<"$out")"
            if [ -z "${best[$threads]:-}" ] || awk "BEGIN{exit !($rate > ${best[$threads]})}"; then
                best[$threads]="$rate"
                line[$threads]="$out"
            fi
        done
    done
    for threads in 1 2; do
        o="${line[$threads]}"
        beads="$(sed -E 's/.*beads ([0-9]+) .*/\1/' <<<"$o")"
        sps="$(awk -v r="${best[$threads]}" -v b="$beads" 'BEGIN{printf "%.0f", r / b}')"
        ratio="$(awk -v r="${best[$threads]}" -v p="$published" 'BEGIN{printf "%.1f", r / p}')"
        mem="$(sed -E 's/.*peak memory ([0-9.]+ MiB) \(([0-9]+) B per bead; ([0-9]+) B per bead above .*/\1 (\2; \3)/' <<<"$o")"
        steal="$(sed -E 's/.*host steal ([0-9.]+%|unknown).*/\1/' <<<"$o")"
        echo "| $cells | $beads | $threads | $sps | ${best[$threads]} | ${ratio}x | $mem | $steal |"
    done
    unset best line
done
