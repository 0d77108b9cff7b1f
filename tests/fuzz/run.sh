#!/usr/bin/env bash
# Runs one fuzz target for a fixed time from its seeds and dictionary (docs/fuzzing.md).
#   run.sh FUZZ_BINARY NAME SECONDS WORK_DIR [extra libFuzzer flags]
# New inputs go to WORK_DIR/corpus/NAME (the seeds in tests/fuzz/NAME are only read); a crash,
# leak, timeout or memory excess leaves its input in WORK_DIR/artifacts/ and fails the run.
set -euo pipefail
binary=$1 name=$2 seconds=$3 work=$4
shift 4
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$work/corpus/$name" "$work/artifacts"
flags=(
  -max_total_time="$seconds"
  -timeout=5              # seconds per input
  -rss_limit_mb=2048      # the whole process
  -malloc_limit_mb=1024   # any single allocation
  -print_final_stats=1
  -artifact_prefix="$work/artifacts/$name-"
)
[ -f "$here/$name.dict" ] && flags+=(-dict="$here/$name.dict")
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
exec "$binary" "${flags[@]}" "$@" "$work/corpus/$name" "$here/$name"
