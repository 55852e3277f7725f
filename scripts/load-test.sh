#!/usr/bin/env bash
# The bounded reliability load test (issue 7): 10,000 jobs from 16 concurrent
# clients against a server spawned on loopback, with an `impactctl watch
# --all` DDS subscriber attached. Job i runs one of the four presets from a
# start pose perturbed by i (1e-9 rad steps), stores every 10th sample, and
# its result is compared with the same scenario run in-process (summary bit
# for bit, row count, last row). Fails if a job is lost or differs, if the
# subscriber misses a job's end, or if the server's RSS grows by more than
# MAX_RSS_GROWTH KiB per job after the first 10 % (each job's record, Job and
# scenario, stays in memory by design; finished results stay in the result
# cache up to its budget, here 16 MiB so that it is full after the warm-up,
# and are read back from the store beyond it: with the default 256 MiB the
# cache's filling up read as 33 KiB per job of growth). Stops by itself: `timeout` bounds it at
# LOAD_TIMEOUT seconds (default 1200; it takes about a minute here).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
build=${BUILD_DIR:-build}
timeout "${LOAD_TIMEOUT:-1200}" "$build/tests/load_bench" --clients "${CLIENTS:-16}" --jobs "${JOBS_TOTAL:-10000}" \
  --verify --sample-every 10 --watch --dds-domain "${DDS_DOMAIN:-77}" --max-rss-growth "${MAX_RSS_GROWTH:-16}" \
  --server-arg=--result-cache-bytes=16777216
