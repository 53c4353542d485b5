#!/usr/bin/env bash
# Times the paper's published FORTRAN code on this machine, so that `tissue-ecs bench` can be
# compared with it here (`bench --published RATE`) rather than with the 2.1e6 bead-steps/s it ran
# at on the machine the performance targets were set on.
#
#   tools/published_code.sh FILE [STEPS]
#
# FILE is the published single-file main program, which this project does not ship: from
# https://github.com/PhyBi/Collective-Cell-Dynamics/tree/legacy (the paper's "Code details"),
# main_program/test256cell_code_coords_wrt_Sys_COM.f95. It runs the paper system (256 cells of 50
# beads, box 46) for 10,050,000 steps; this script compiles a copy that runs fewer: 1000 passive
# steps, then active ones (noise, frames every 5000 steps, as in the paper's runs). It times a
# run of 2000 steps and one of 2000 + STEPS (default 10000) and prints the rate of the difference,
# which leaves out the start-up and the first relaxation (the cells start as circles of radius 1
# and the rate drops as they fill the box). Needs gfortran (Debian: apt-get install gfortran).
#
# Each flag set of FFLAGS_LIST (default "-O2" and "-O3 -march=native", separated by commas) is
# compiled and timed; quote the fastest as the published code's rate.
set -euo pipefail
file="${1:?usage: tools/published_code.sh FILE [STEPS]}"
steps="${2:-10000}"
[ -r "$file" ] || { echo "published_code.sh: cannot read $file" >&2; exit 1; }
# The published iteration count and passive length, which the copy replaces.
for pattern in 'jf=10050000' 'j1.gt.50000' 'j1.eq.50000' 'j1-50000'; do
    grep -qF "$pattern" "$file" || {
        echo "published_code.sh: $file has no '$pattern': not the published main program" >&2
        exit 1
    }
done
command -v gfortran >/dev/null || { echo "published_code.sh: gfortran not found (Debian: apt-get install gfortran)" >&2; exit 1; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
IFS=',' read -r -a flag_sets <<<"${FFLAGS_LIST:--O2,-O3 -march=native}"
short=2000
for flags in "${flag_sets[@]}"; do
    declare -A seconds=()
    for total in "$short" "$((short + steps))"; do
        dir="$work/$total"
        mkdir -p "$dir"
        sed -e "s/jf=10050000/jf=$total/" -e 's/j1\.gt\.50000/j1.gt.1000/' \
            -e 's/j1\.eq\.50000/j1.eq.1000/' -e 's/j1-50000/j1-1000/' "$file" >"$dir/published.f95"
        # shellcheck disable=SC2086
        (cd "$dir" && gfortran $flags -o published published.f95 2>/dev/null)
        start="$(date +%s.%N)"
        (cd "$dir" && ./published >/dev/null)
        seconds[$total]="$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN{print b - a}')"
    done
    awk -v s="${seconds[$short]}" -v l="${seconds[$((short + steps))]}" -v n="$steps" -v f="$flags" \
        -v first="$short" \
        'BEGIN{r = n / (l - s); printf "published code (gfortran %s): %.1f steps/s, %.3e bead-steps/s (steps %d to %d; %.1f s and %.1f s runs)\n", f, r, r * 12800, first, first + n, s, l}'
    unset seconds
done
