#!/usr/bin/env bash
# Beyond the paper (issue 16): on the paper scenario, the impulse floor and
# every preset's share of the achievable reduction; the impulse–peak-torque
# plane of a sweep over the presets' parameters with one Pareto front per
# preset, and the best impulse within 300 and 500 N·m; 1,000 Monte Carlo
# trials per preset; and the qp preset with τL = 300 N·m on every joint.
# In-process (impactctl --local), on every core; a few seconds.
#   FIGURES=docs/figures bash scripts/trade-off.sh   # also refreshes the README's figure
set -euo pipefail
cd "$(dirname "$0")/.."
ctl="${BUILD_DIR:-build}/client/impactctl"
out=${OUT:-out/trade-off}
mkdir -p "$out"
paper=examples/paper-proposed.yaml
perturb=(--perturb 'initial.theta_deg=±0.01' --perturb 'walls[0].point[0]=±0.005'
         --perturb 'walls[0].restitution=±0.05' --perturb 'arm.links[*].mass=±2%')

echo "== The impulse floor and the share of the achievable reduction (docs/impulse-floor.md)"
$ctl compare --local "$paper" --variants baseline,min_norm,proposed,robust,qp --csv "$out/compare.csv" | cut -c1-150
echo
echo "== The plane: proposed and robust over kappa x kappa fraction x null damping (336 runs),"
echo "   qp over floor gain x null damping (36 runs); the same labels, so that one figure holds both"
$ctl sweep --local "$paper" --axis controller.preset=proposed,robust \
  --axis controller.kappa=1000,3000,10000,30000,100000,300000,1000000 \
  --axis controller.kappa_fraction=0.2,0.5,0.8,0.95 --axis controller.null_damping=0,10,20,50,100,200 \
  --axis controller.floor_gain=0 --csv "$out/plane-kappa.csv" --json > "$out/plane-kappa.json"
$ctl sweep --local "$paper" --axis controller.preset=qp --axis controller.kappa=10000 \
  --axis controller.kappa_fraction=0.95 --axis controller.null_damping=1,2,4,6,10,20 \
  --axis controller.floor_gain=0.25,1,2,4,9,25 --csv "$out/plane-qp.csv" --json > "$out/plane-qp.json"
{ head -n -1 "$out/plane-kappa.json"; echo ","; tail -n +2 "$out/plane-qp.json"; } > "$out/plane.json"
$ctl plot "$out/plane.json" -o "$out" --name trade-off --format svg,png > /dev/null
col() { head -1 "$1" | tr ',' '\n' | grep -nx "$2" | cut -d: -f1; }
printf '| preset | runs | least impulse (its peak |tau_i|) | best with peak |tau_i| <= 300 N*m | <= 500 N*m | runs within every limit |\n|---|---|---|---|---|---|\n'
for preset in proposed robust qp; do
  f="$out/plane-kappa.csv"
  [ "$preset" = qp ] && f="$out/plane-qp.csv"
  awk -F, -v p="\"$preset\"" -v c="$(col "$f" impulse)" -v t1="$(col "$f" peak_abs_tau1)" \
    -v je="$(col "$f" joint_limit_exceedances)" '
    NR > 1 && $1 == p && $c != "" {
      n++; peak = 0; for (i = t1; i < t1 + 3; i++) if ($i + 0 > peak) peak = $i + 0
      if (best == "" || $c + 0 < best) { best = $c + 0; at = peak }
      if (peak <= 300 && (b300 == "" || $c + 0 < b300)) b300 = $c + 0
      if (peak <= 500 && (b500 == "" || $c + 0 < b500)) b500 = $c + 0
      if ($je + 0 == 0) ok++
    }
    END { printf "| %s | %d | %.2f (%.0f N*m) | %s | %s | %d |\n", p, n, best, at,
          b300 == "" ? "-" : sprintf("%.2f", b300), b500 == "" ? "-" : sprintf("%.2f", b500), ok }' "$f"
done
if [ -n "${FIGURES:-}" ]; then
  mkdir -p "$FIGURES"
  cp "$out/trade-off-plane.png" "$FIGURES/trade-off-plane.png"
fi
echo
echo "== 1,000 Monte Carlo trials per preset: theta0 ±0.01°, wall x ±5 mm, e ±0.05, link masses ±2 %"
for preset in baseline proposed robust qp; do
  echo "-- $preset"
  $ctl sweep --local "$paper" --set controller.preset=$preset --random 1000 --seed 1 "${perturb[@]}" \
    --csv "$out/trials-$preset.csv" --plot "$out/trials-$preset" > "$out/trials-$preset.txt" 2> /dev/null
  cat "$out/trials-$preset.txt"
done
echo
echo "== The qp preset with tauL = 300 N*m on every joint (the goal: >= 95 % of the reduction within 300 N*m)"
$ctl compare --local "$paper" --set 'controller.torque_limit=[300, 300, 300]' --variants baseline,robust,qp | cut -c1-150
$ctl sweep --local "$paper" --set controller.preset=qp --set 'controller.torque_limit=[300, 300, 300]' \
  --random 1000 --seed 1 "${perturb[@]}" > "$out/trials-qp-300.txt"
cat "$out/trials-qp-300.txt"
