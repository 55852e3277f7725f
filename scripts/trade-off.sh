#!/usr/bin/env bash
# Beyond the paper (issue 16): on the paper scenario, the impulse floor and
# every preset's share of the achievable reduction; the impulse–peak-torque
# plane of a sweep over the presets' parameters with one Pareto front per
# preset, and the best impulse within 300 and 500 N·m; and 1,000 Monte
# Carlo trials per preset. In-process (impactctl --local), on every core.
#   FIGURES=docs/figures bash scripts/trade-off.sh   # also refreshes the README's figure
set -euo pipefail
cd "$(dirname "$0")/.."
ctl="${BUILD_DIR:-build}/client/impactctl"
out=${OUT:-out/trade-off}
mkdir -p "$out"
paper=examples/paper-proposed.yaml

echo "== The impulse floor and the share of the achievable reduction (docs/impulse-floor.md)"
$ctl compare --local "$paper" --variants baseline,min_norm,proposed,robust --csv "$out/compare.csv" | cut -c1-80
echo
echo "== The plane: κ x κ fraction x null damping for proposed and robust (336 runs)"
$ctl sweep --local "$paper" --axis controller.preset=proposed,robust \
  --axis controller.kappa=1000,3000,10000,30000,100000,300000,1000000 \
  --axis controller.kappa_fraction=0.2,0.5,0.8,0.95 --axis controller.null_damping=0,10,20,50,100,200 \
  --csv "$out/plane.csv" --plot "$out" --format svg,png > /dev/null
col() { head -1 "$1" | tr ',' '\n' | grep -nx "$2" | cut -d: -f1; }
imp=$(col "$out/plane.csv" impulse)
printf '| preset | runs | least impulse (its peak |tau_i|) | best with peak |tau_i| <= 300 N*m | <= 500 N*m | runs within every limit |\n|---|---|---|---|---|---|\n'
for preset in proposed robust; do
  awk -F, -v p="\"$preset\"" -v c="$imp" -v t1="$(col "$out/plane.csv" peak_abs_tau1)" \
    -v je="$(col "$out/plane.csv" joint_limit_exceedances)" '
    NR > 1 && $1 == p && $c != "" {
      n++; peak = 0; for (i = t1; i < t1 + 3; i++) if ($i + 0 > peak) peak = $i + 0
      if (best == "" || $c + 0 < best) { best = $c + 0; at = peak }
      if (peak <= 300 && (b300 == "" || $c + 0 < b300)) b300 = $c + 0
      if (peak <= 500 && (b500 == "" || $c + 0 < b500)) b500 = $c + 0
      if ($je + 0 == 0) ok++
    }
    END { printf "| %s | %d | %.2f (%.0f N*m) | %s | %s | %d |\n", p, n, best, at,
          b300 == "" ? "-" : sprintf("%.2f", b300), b500 == "" ? "-" : sprintf("%.2f", b500), ok }' "$out/plane.csv"
done
if [ -n "${FIGURES:-}" ]; then
  mkdir -p "$FIGURES"
  cp "$out/paper-proposed-sweep-controller-preset-plane.png" "$FIGURES/trade-off-plane.png"
fi
echo
echo "== 1,000 Monte Carlo trials per preset: θ0 ±0.01°, wall x ±5 mm, e ±0.05, link masses ±2 %"
for preset in baseline proposed robust; do
  echo "-- $preset"
  $ctl sweep --local "$paper" --set controller.preset=$preset --random 1000 --seed 1 \
    --perturb 'initial.theta_deg=±0.01' --perturb 'walls[0].point[0]=±0.005' \
    --perturb 'walls[0].restitution=±0.05' --perturb 'arm.links[*].mass=±2%' \
    --csv "$out/trials-$preset.csv" --plot "$out/trials-$preset" > "$out/trials-$preset.txt"
  cat "$out/trials-$preset.txt"
done
