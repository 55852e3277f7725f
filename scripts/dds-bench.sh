#!/usr/bin/env bash
# Live-state figures (a benchmark, not a test), all on loopback:
#  1. impactsim's joint-state topic: samples/s to a subscriber process and
#     publish→receive latency (build/tests/dds_bench), with the ROS 2 mirror
#     (not written while no ROS 2 reader listens), without it, and with a
#     ROS 2 reader too (both topics carry every sample);
#  2. ddsperf (cyclonedds-tools) with the same payload size in the same run,
#     and the ratio;
#  3. real-time pacing: the wall-clock span of a job streamed with
#     realtime_factor 1 against its simulated span.
# Needs a build (scripts/build.sh). Bounded: stops by itself in ~30 s.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD_DIR:-build}
domain=${DDS_DOMAIN:-77}
samples=${SAMPLES:-200000}
out=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT

echo "== impactsim joint states ($samples samples, 3 joints, ~190 bytes each; three rounds, interleaved)"
# Mirror on (written only while a ROS 2 reader listens: none here), off,
# and read too (both topics carry every sample). The runs swing ±20 % on
# this shared machine, so each mode runs three times and its median counts.
modes=("" "--no-ros" "--ros-reader")
names=("with the ROS 2 mirror (no ROS 2 reader)" "without the ROS 2 mirror" "with the ROS 2 mirror read too (per topic)")
declare -A rates
for round in 1 2 3; do
  for m in 0 1 2; do
    line=$("$build/tests/dds_bench" --samples "$samples" --domain "$domain" ${modes[$m]})
    echo "$line"
    rates[$m]+="$(echo "$line" | grep -o '[0-9.]* kS/s' | head -1 | awk '{print $1}') "
  done
done

echo "== ddsperf, 200-byte samples, same loopback configuration, 5 s"
export CYCLONEDDS_URI="file://$PWD/deploy/dds/cyclonedds-loopback.xml"
timeout 8 ddsperf -D 5 -i "$domain" sub > "$out/sub.txt" 2>&1 &
sleep 0.5
timeout 8 ddsperf -D 5 -i "$domain" pub size 200 > /dev/null 2>&1 || true
wait || true
unset CYCLONEDDS_URI
perf_rate=$(grep -o 'rate [0-9.]* kS/s' "$out/sub.txt" | awk '{print $2}' | sort -n | tail -1)
echo "ddsperf: best one-second rate ${perf_rate} kS/s"
for m in 0 1 2; do
  med=$(echo "${rates[$m]}" | tr ' ' '\n' | grep . | sort -n | sed -n 2p)
  awk -v a="$med" -v b="$perf_rate" -v l="${names[$m]}" -v all="${rates[$m]}" \
    'BEGIN { printf "ratio to ddsperf: %.0f %%  %s: median %s kS/s of %s\n", 100 * a / b, l, a, all }'
done

echo "== real-time pacing (realtime_factor 1, 3 s of simulated time)"
"$build/server/impactsim-server" --listen 127.0.0.1:0 --port-file "$out/port" --store :memory: \
  --dds-domain "$domain" --log-level warn 2> "$out/server.log" &
for _ in $(seq 1 100); do [ -s "$out/port" ] && break; sleep 0.1; done
"$build/client/impactctl" watch --all --jobs 1 --dds-domain "$domain" --timeout 30 --csv "$out/paced.csv" \
  > /dev/null 2> "$out/watch.log" &
watcher=$!
for _ in $(seq 1 100); do grep -q matched "$out/watch.log" 2>/dev/null && break; sleep 0.1; done
sleep 0.3
printf 'trajectory: {bang_bang: {acceleration: [1, -1], duration: 3}}\ncontroller: {preset: baseline}\nstream: {publish_every: 10, realtime_factor: 1}\n' |
  "$build/client/impactctl" --server "127.0.0.1:$(cat "$out/port")" submit - > /dev/null
wait "$watcher" || true
awk -F, 'NR == 2 { t0 = $3; w0 = $4 } NR > 1 { t = $3; w = $4 } END {
  printf "streamed %d samples: sim span %.3f s, wall span %.3f s, ratio %.3f\n", NR - 1, t - t0, (w - w0) / 1e9, (w - w0) / 1e9 / (t - t0) }' \
  "$out/paced.csv"
