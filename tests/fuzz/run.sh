#!/usr/bin/env bash
# Runs every libFuzzer target of an IMPACTSIM_FUZZ=ON build for a bounded
# time: tests/fuzz/run.sh BUILD_DIR [SECONDS] (default IMPACTSIM_FUZZ_SECONDS,
# else 60 per target). Each starts from a copy of its seed corpus and its
# committed reproducers in a temporary directory (the repository is never
# written). A crash, leak, timeout or out-of-memory fails the script; the
# reproducer's path is printed and the temporary directory is kept.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=$(cd "${1:?usage: tests/fuzz/run.sh BUILD_DIR [SECONDS]}" && pwd)
seconds=${2:-${IMPACTSIM_FUZZ_SECONDS:-60}}
work=$(mktemp -d "${TMPDIR:-/tmp}/impactsim-fuzz-XXXXXX")
failed=()
for name in scenario request; do
  bin="$build/tests/fuzz/${name}_fuzz"
  dir="$work/$name"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  cp "$here/corpus/$name/"* "$dir/corpus/"
  if [ -d "$here/regressions/$name" ]; then cp "$here/regressions/$name/"* "$dir/corpus/"; fi
  echo "== fuzz $name for ${seconds} s"
  rc=0
  (cd "$dir" && "$bin" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -max_len=16384 -jobs=1 \
     -dict="$here/$name.dict" -artifact_prefix="$dir/artifacts/" -print_final_stats=1 \
     corpus > /dev/null 2>&1) || rc=$?
  log="$dir/fuzz-0.log"
  grep -E "^#[0-9]+ +DONE|^stat::number_of_executed_units|^stat::average_exec_per_sec|^stat::peak_rss_mb" "$log" || true
  artifacts=$(ls "$dir/artifacts")
  if [ "$rc" -ne 0 ] || [ -n "$artifacts" ]; then
    failed+=("$name")
    echo "fuzz $name FAILED (exit $rc); the log ends:"
    tail -n 60 "$log"
    for a in $artifacts; do echo "reproducer: $dir/artifacts/$a"; done
    echo "replay it: $bin $dir/artifacts/<file>; fix the code, then commit the file to tests/fuzz/regressions/$name/"
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: ${failed[*]} failed; inputs and logs kept in $work"
  exit 1
fi
rm -rf "$work"
echo "fuzz: no crash in ${seconds} s per target"
