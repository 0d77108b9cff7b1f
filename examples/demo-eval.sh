#!/usr/bin/env bash
# Runs the built-in demo model on its training shapes and on shapes it never saw, with random and
# auto segmentation, scores every output against its input with meshmosaic-eval, and writes the
# table of docs/demo-model.md plus one picture per shape (input | output, same frame).
#
#   examples/demo-eval.sh [BUILD_DIR [OUT_DIR]]     (defaults: build/release, out/demo-eval)
#   DEMO_EVAL_TEMPERATURE=0.5 examples/demo-eval.sh ...   (sampled instead of greedy)
set -u -o pipefail
export LC_ALL=C

readonly ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
readonly BUILD="${1:-$ROOT/build/release}"
readonly OUT="${2:-$ROOT/out/demo-eval}"
readonly MODEL="${MESHMOSAIC_MODEL:-$ROOT/models/demo.mmw}"
readonly SEED=1
# The demo model's default when it runs as the built-in model (greedy decoding; docs/demo-model.md).
readonly TEMPERATURE="${DEMO_EVAL_TEMPERATURE:-0}"
readonly TRAIN="spot spot_quads teapot boat"
readonly HELDOUT="bunny suzanne"

for tool in meshmosaic meshmosaic-eval meshmosaic-render; do
  [[ -x "$BUILD/$tool" ]] || { echo "demo-eval.sh: error: $BUILD/$tool: not built (cmake --build --preset release)" >&2; exit 2; }
done
[[ -f "$MODEL" ]] || { echo "demo-eval.sh: error: $MODEL: no such model" >&2; exit 2; }
mkdir -p "$OUT/meshes" "$OUT/images" || exit 2

table="$OUT/table.md"
{
  echo "| shape | role | segment | patches | input faces | output faces | boundary edges in / out | HD ↓ | CD-L1 ↓ | NC ↑ | F1 ↑ | seconds |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
} > "$table"

boundary_edges() {  # boundary edges of a mesh, as the pipeline counts them (oracle, no segmentation)
  "$BUILD/meshmosaic" --oracle --segment none --quiet "$1" "$OUT/meshes/.copy.obj" --report "$OUT/meshes/.copy.json" &&
    python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["output"]["boundary_edges"])' "$OUT/meshes/.copy.json"
}

status=0
for shape in $TRAIN $HELDOUT; do
  role=training; [[ " $HELDOUT " == *" $shape "* ]] && role=held-out
  input="$ROOT/tests/data/$shape.obj"
  in_boundary="$(boundary_edges "$input")"
  outputs=()
  for segment in random auto; do
    mesh="$OUT/meshes/$shape-$segment.obj" report="$OUT/meshes/$shape-$segment.json"
    if ! "$BUILD/meshmosaic" "$input" "$mesh" --model "$MODEL" --segment "$segment" --seed "$SEED" \
        --temperature "$TEMPERATURE" --quiet \
        --report "$report" 2> "$OUT/meshes/$shape-$segment.log"; then
      echo "| $shape | $role | $segment | failed: $(tail -1 "$OUT/meshes/$shape-$segment.log") | | | | | | | | |" >> "$table"
      status=1
      continue
    fi
    outputs+=("$mesh")
    metrics="$("$BUILD/meshmosaic-eval" "$input" "$mesh" --seed "$SEED" --csv | tail -1)" || { status=1; continue; }
    python3 - "$report" "$metrics" "$shape" "$role" "$segment" "$in_boundary" >> "$table" <<'PY'
import json, sys
report, metrics, shape, role, segment, in_boundary = sys.argv[1:]
r = json.load(open(report))
ref_faces, gen_faces, hd, cd_l1, cd_l2, nc, f1, ecd, ef1, watertight = metrics.split(",")
print("| %s | %s | %s | %d | %d | %d | %s / %d | %.3f | %.4f | %.3f | %.3f | %.1f |" % (
    shape, role, segment, r["patches_total"], r["input"]["faces"], r["output"]["faces"], in_boundary,
    r["output"]["boundary_edges"], float(hd), float(cd_l1), float(nc), float(f1), r["seconds"]["total"]))
PY
  done
  if [[ ${#outputs[@]} -gt 0 ]]; then
    "$BUILD/meshmosaic-render" "$input" "${outputs[@]}" --same-frame --size 240 --out "$OUT/images/$shape.png" || status=1
  fi
done
rm -f "$OUT/meshes/.copy.obj" "$OUT/meshes/.copy.json"
cat "$table"
exit $status
