#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: installs the packages,
# builds, starts impactsim-server on loopback, runs the paper's scenarios
# (Chung et al., Section 5) through it, prints the comparison with the
# paper's figures and the proposed variant's sensitivity, writes the plots
# to out/paper/, and stops the server.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
OUT=${OUT:-out/paper}
mkdir -p "$OUT"
build=${BUILD_DIR:-build}
scenario=examples/paper-proposed.yaml

# The server: loopback, an ephemeral port, a store of its own under $OUT.
rm -f "$OUT/server.port"
"$build/server/impactsim-server" --listen 127.0.0.1:0 --port-file "$OUT/server.port" \
  --store "$OUT/store/jobs.db" --log-level warn 2> "$OUT/server.log" &
server_pid=$!
trap 'kill -TERM $server_pid 2>/dev/null; wait $server_pid 2>/dev/null' EXIT
for _ in $(seq 1 600); do [ -s "$OUT/server.port" ] && break; sleep 0.1; done
[ -s "$OUT/server.port" ] || { echo "impactsim-server did not start:" >&2; cat "$OUT/server.log" >&2; exit 1; }
ctl="$build/client/impactctl --server 127.0.0.1:$(cat "$OUT/server.port")"
echo "impactsim-server is up at 127.0.0.1:$(cat "$OUT/server.port") (log: $OUT/server.log)"

echo
echo "== Section 5: the controller variants (paper: baseline 135.95 N*s, ~210 N*m;"
echo "   proposed 63.95 N*s, ~320 N*m; robust and qp are not the paper's: docs/reproduction.md,"
echo "   docs/impulse-floor.md, which also explains the floor and share columns)"
$ctl compare "$scenario" --variants min_norm,baseline,proposed,robust,qp --csv "$OUT/compare.csv"

echo
echo "== eq. 35: kappa bound at theta = [178, -89, -1] deg, theta_dot = 0, tauL = 1000 N*m each,"
echo "   xdd_d = [3, -2], e = 0 (paper: 18112; docs/paper-notes.md: 10431 as eq. 33 is written)"
echo '{"theta_deg": [178, -89, -1], "xddot_desired": [3, -2]}' |
  $ctl eval "$scenario" --states - | sed 's/^/  /'

echo
echo "== The proposed variant's sensitivity to the discretisation (docs/paper-notes.md)"
$ctl sweep "$scenario" --axis simulation.dt=0.0005,0.001,0.002 \
  --axis simulation.integrator=rk4,semi_implicit_euler --axis simulation.control_hold=zoh,per_stage \
  --csv "$OUT/sensitivity-discretisation.csv" --plot "$OUT"

echo
echo "== ... and to the start pose: theta0[2] within +-1e-4 deg (21 runs)"
$ctl sweep "$scenario" --axis 'initial.theta_deg[2]=-0.0001:0.0001:21' \
  --csv "$OUT/sensitivity-start.csv" --plot "$OUT"

echo
echo "== Plots"
for variant in baseline proposed robust qp; do
  $ctl plot "$scenario" --set controller.preset=$variant \
    --name "$variant" -o "$OUT" --format svg,png
done
echo
echo "Tables (CSV) and figures (SVG, PNG) are in $OUT/"
