#!/usr/bin/env bash
# SVG figures of one run from `impactctl simulate --csv` output (with joint
# positions): the arm's motion as a stick diagram with the wall and the
# impact pose (the paper's Fig. 1a/2a), the joint torques with the limit
# lines (Fig. 1b/2b), and H(t) with the periods in which the impact term was
# added. Needs gnuplot (scripts/install-deps.sh --with-plots).
#   plot-run.sh CSV OUT_PREFIX TITLE DOF WALL_X TORQUE_LIMIT
set -euo pipefail
csv=$1 out=$2 title=$3 n=$4 wall_x=$5 tau_limit=$6
command -v gnuplot > /dev/null || { echo "plot-run: gnuplot is not installed (scripts/install-deps.sh --with-plots)" >&2; exit 2; }

# Column numbers of the CSV written by impactctl (see client/src/report.cpp).
tau0=$((2 + 3 * n))   # first tau column
h_col=$((8 + 4 * n))
impact_col=$((12 + 4 * n))
px0=$((14 + 4 * n))

# Every 100th sample and the last one (the impact pose) as polylines.
sticks=$(mktemp)
last=$(mktemp)
awk -F, -v n="$n" -v px0="$px0" 'NR > 1 { rows[NR] = $0 } END {
  for (r = 2; r <= NR; r++) if ((r - 2) % 100 == 0 || r == NR) {
    split(rows[r], f, ",");
    for (i = 0; i <= n; i++) print f[px0 + 2 * i] "," f[px0 + 2 * i + 1];
    print "";
  }
}' "$csv" > "$sticks"
awk -F, -v n="$n" -v px0="$px0" 'NR > 1 { line = $0 } END {
  split(line, f, ",");
  for (i = 0; i <= n; i++) print f[px0 + 2 * i] "," f[px0 + 2 * i + 1];
}' "$csv" > "$last"

gnuplot <<GP
set terminal svg size 860,600 dynamic enhanced font "sans,12" background rgb "white"
set datafile separator ","

set output "${out}-arm.svg"
set title "${title}: arm motion (every 0.1 s) and the pose at impact"
set xlabel "x [m]"; set ylabel "y [m]"
set size ratio -1
set offsets 0.1, 0.3, 0.1, 0.1
set key outside right top
set arrow 1 from ${wall_x}, graph 0 to ${wall_x}, graph 1 nohead lw 3 lc rgb "#444444"
set label 1 "wall" at ${wall_x}, graph 0.95 offset 0.5,0
plot "${sticks}" using 1:2 with linespoints lw 1 pt 7 ps 0.4 lc rgb "#9bb7d4" title "arm every 0.1 s", \
     "${last}" using 1:2 with linespoints lw 3 pt 7 ps 0.8 lc rgb "#c0392b" title "at impact", \
     "${csv}" using $((2 + 4 * n)):$((3 + 4 * n)) every ::1 with lines lw 1 lc rgb "#27ae60" title "tip path"
unset arrow 1; unset label 1; set size noratio

set output "${out}-torque.svg"
set title "${title}: joint torques"
set xlabel "t [s]"; set ylabel "torque [N m]"
set key outside right top
plot for [i=0:${n}-1] "${csv}" using 1:(column(${tau0}+i)) every ::1 with lines lw 2 title sprintf("tau%d", i+1), \
     ${tau_limit} with lines dt 2 lw 1 lc rgb "#888888" title "+-tauL", \
     -${tau_limit} with lines dt 2 lw 1 lc rgb "#888888" notitle

set output "${out}-h.svg"
set title "${title}: H(t) = n^T J M^{-1} J^T n and the impact term"
set xlabel "t [s]"; set ylabel "H [1/kg]"
set key outside right top
set y2label "impact term added"; set y2range [-0.1:1.1]; set y2tics (0, 1)
plot "${csv}" using 1:${h_col} every ::1 with lines lw 2 title "H", \
     "${csv}" using 1:${impact_col} every ::1 axes x1y2 with steps lw 1 lc rgb "#c0392b" title "impact term added"
GP
rm -f "$sticks" "$last"
echo "  ${out}-arm.svg ${out}-torque.svg ${out}-h.svg"
