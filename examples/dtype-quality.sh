#!/usr/bin/env bash
# Quality of each weight dtype against the f32 engine: converts a model to f32, f16, bf16 and
# q8_0; per dtype, compares it with the f32 copy teacher-forced on spot's tokens and points
# (`meshmosaic-bench --quality`: logit difference, KL, greedy agreement, top-5 overlap), runs the
# real tool greedily on spot and scores the output (`meshmosaic-eval`: CD-L1), and writes a
# Markdown table (the one in docs/performance.md, "Quality of each dtype").
#
#   examples/dtype-quality.sh BUILD_DIR OUT_DIR [MODEL.mmw]     (model default: models/demo.mmw)
#   DTYPE_QUALITY_THREADS=1 DTYPE_QUALITY_STEPS=2000 examples/dtype-quality.sh ...
#
# The reference is always the f32 conversion, so a model shipped in f16 (the demo model) is
# compared against exactly its own values widened to f32.
set -u -o pipefail
export LC_ALL=C
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"  # the machine may be shared

readonly ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ $# -ge 2 && $# -le 3 ]] || { echo "usage: examples/dtype-quality.sh BUILD_DIR OUT_DIR [MODEL.mmw]" >&2; exit 1; }
readonly BUILD="$1"
readonly OUT="$2"
readonly MODEL="${3:-$ROOT/models/demo.mmw}"
readonly THREADS="${DTYPE_QUALITY_THREADS:-2}"
readonly STEPS="${DTYPE_QUALITY_STEPS:-}"  # empty: the bench's default, window + 100
readonly SHAPE="$ROOT/examples/spot.obj"
readonly DTYPES="f32 f16 bf16 q8_0"

for tool in meshmosaic meshmosaic-eval meshmosaic-bench meshmosaic-weights; do
  [[ -x "$BUILD/$tool" ]] || { echo "dtype-quality.sh: error: $BUILD/$tool: not built (cmake --build --preset release)" >&2; exit 2; }
done
[[ -f "$MODEL" ]] || { echo "dtype-quality.sh: error: $MODEL: no such model" >&2; exit 2; }
mkdir -p "$OUT/models" "$OUT/runs" || exit 2

fail() { echo "dtype-quality.sh: error: $*" >&2; exit 3; }

# f32 first (from the given file), then every other dtype from the f32 copy.
"$BUILD/meshmosaic-weights" convert "$MODEL" "$OUT/models/f32.mmw" --dtype f32 || fail "$MODEL: conversion to f32 failed"
for dtype in $DTYPES; do
  [[ $dtype == f32 ]] && continue
  "$BUILD/meshmosaic-weights" convert "$OUT/models/f32.mmw" "$OUT/models/$dtype.mmw" --dtype "$dtype" ||
    fail "conversion to $dtype failed"
done

steps_arg=()
[[ -n "$STEPS" ]] && steps_arg=(--steps "$STEPS")
for dtype in $DTYPES; do
  model="$OUT/models/$dtype.mmw" run="$OUT/runs/$dtype"
  "$BUILD/meshmosaic-bench" --quality "$OUT/models/f32.mmw" --model "$model" --mesh "$SHAPE" --threads "$THREADS" \
    "${steps_arg[@]}" --json > "$run-quality.json" || fail "$dtype: meshmosaic-bench --quality failed"
  "$BUILD/meshmosaic" "$SHAPE" "$run.obj" --model "$model" --temperature 0 --threads "$THREADS" --quiet \
    --report "$run-report.json" 2> "$run.log" || fail "$dtype: meshmosaic failed: $(tail -1 "$run.log")"
  "$BUILD/meshmosaic-eval" "$SHAPE" "$run.obj" --csv | tail -1 > "$run-eval.csv" || fail "$dtype: meshmosaic-eval failed"
done

python3 - "$OUT" "$DTYPES" > "$OUT/table.md" <<'PY' || fail "table failed"
import json, os, sys
out, dtypes = sys.argv[1], sys.argv[2].split()
def load(dtype, what):
    return json.load(open(os.path.join(out, "runs", "%s-%s.json" % (dtype, what))))
ref_report = load("f32", "report")
ref_mesh = open(os.path.join(out, "runs", "f32.obj"), "rb").read()
def patch_key(p):  # what the report says of a patch: tokens, faces, stop reason
    return (p["generated_tokens"], p["output_faces"], p["stop_reason"])
ref_patches = {p["id"]: patch_key(p) for p in ref_report["patches"]}
q0 = load("f32", "quality")
print("Teacher-forced over %d steps (window %d, slide %d: %d window rebuild(s)), spot's %d tokens after BOS "
      "with %d points from its surface; reference the f32 copy." %
      (q0["steps"], q0["window"], q0["slide"], q0["rebuilds"], q0["source_tokens"], q0["points"]))
print()
print("| dtype | file MiB | condition max \\|Δ\\| | max \\|Δlogit\\| | mean KL | max KL | greedy agreement | top-5 overlap "
      "| generated tokens | output faces | boundary edges | CD-L1 | patches like f32's | mesh = f32's |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for dtype in dtypes:
    q, r = load(dtype, "quality"), load(dtype, "report")
    metrics = open(os.path.join(out, "runs", dtype + "-eval.csv")).read().strip().split(",")
    cd_l1 = float(metrics[3])
    same = sum(1 for p in r["patches"] if ref_patches.get(p["id"]) == patch_key(p))
    identical = open(os.path.join(out, "runs", dtype + ".obj"), "rb").read() == ref_mesh
    size = os.path.getsize(os.path.join(out, "models", dtype + ".mmw")) / 1048576.0
    print("| %s | %.1f | %.2e | %.2e | %.2e | %.2e | %.4f (%d / %d) | %.4f | %d | %d | %d | %.4f | %d / %d | %s |" % (
        dtype, size, q["condition_max_abs_diff"], q["max_abs_logit_diff"], q["mean_kl"], q["max_kl"],
        q["greedy_agreement"], q["greedy_agree_steps"], q["steps"], q["top5_overlap"], r["generated_tokens"],
        r["output"]["faces"], r["output"]["boundary_edges"], cd_l1, same, len(r["patches"]),
        "yes" if identical else "no"))
PY
cat "$OUT/table.md"
