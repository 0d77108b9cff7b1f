#!/usr/bin/env bash
# Converts every mesh of a folder with meshmosaic, evaluates each against its input with
# meshmosaic-eval, and writes one CSV row per mesh plus a summary table of means (the layout of the
# paper's Table 1) and report.html, a page with a thumbnail and a 3D view of each mesh.
# Restartable, parallel, shardable across machines. Manual: docs/dataset-runs.md.
#
#   examples/run-dataset.sh [options] IN_DIR OUT_DIR [-- MESHMOSAIC_OPTIONS...]
set -u -o pipefail
export LC_ALL=C

readonly SELF="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"
readonly TOOL="run-dataset.sh"
readonly REPORT_SRC="$(dirname "$SELF")/report"  # the page's template, scripts and three.js (npm)
readonly CSV_HEADER="mesh,status,seconds,ref_faces,gen_faces,hd,cd_l1,cd_l2_x1e3,nc,f1,ecd,ef1,watertight,fit,poor_patches,fallback_patches"
readonly EMPTY_METRICS=",,,,,,,,,"  # the 10 columns after seconds, for failure rows

usage() {
  cat <<'EOF'
Usage: run-dataset.sh [options] IN_DIR OUT_DIR [-- MESHMOSAIC_OPTIONS...]

Converts every mesh (every format `meshmosaic --formats` lists, searched recursively) of IN_DIR with meshmosaic,
evaluates each output against its input with meshmosaic-eval, and writes into OUT_DIR:
  results.csv   one row per mesh: mesh,status,seconds,ref_faces,gen_faces,hd,cd_l1,cd_l2_x1e3,
                nc,f1,ecd,ef1,watertight,fit,poor_patches,fallback_patches (meshmosaic's report)
  summary.md    means over the meshes with status ok (the layout of the paper's Table 1)
  summary.csv   the same figures, one row
  meshes/       the generated meshes       rows/  one finished row per mesh
  reports/      meshmosaic's JSON report per mesh
  logs/         stderr of both tools per mesh
  report.html   a page that works opened from disk (no server, no network): the table, sortable,
                with failures' error lines, a thumbnail per mesh (meshmosaic-render) and a 3D
                view of input and output side by side (meshmosaic-convert's GLB, three.js);
                its files are in report/. Without meshmosaic-render or meshmosaic-convert it
                has no thumbnails or no 3D views; it is rewritten at the end of every run.

Meshes that already have a row are skipped, so an interrupted run is resumed by running the same
command again. Failures become rows (status convert_failed, convert_timeout, eval_failed, or
poor_fit when meshmosaic's --require-fit found the output poor: it is still evaluated) and do
not stop the run.

Options:
  --bin-dir DIR      directory holding meshmosaic and meshmosaic-eval (and, for the report's
                     pictures, meshmosaic-render and meshmosaic-convert)
                     (default: PATH, then ./build/release, then the checkout's build/release)
  --jobs N           meshes processed in parallel (default: CPUs / threads)
  --threads T        threads per tool invocation (default 1)
  --shard I/N        process only meshes I, I+N, I+2N, ... of the sorted list (0 <= I < N),
                     e.g. --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT"
  --samples N        meshmosaic-eval --samples (default 100000)
  --seed S           meshmosaic-eval --seed (default 0)
  --normalize MODE   meshmosaic-eval --normalize: box (default), diagonal or none
  --frame MODE       meshmosaic-eval --frame: each (default) or reference
  --ext EXT          format of the generated meshes (default obj)
  --timeout SEC      time limit per conversion (status convert_timeout)
  --retry-failed     run again the meshes whose row is a failure
  --runner R         auto (default: GNU parallel if installed, else xargs -P), parallel or xargs
  --summary-only     only rebuild results.csv, the summary and report.html from the rows present
  --force            accept an OUT_DIR that was started with other protocol settings
  -h, --help         this text
Everything after -- is passed to meshmosaic (e.g. -- --model M.mmw --segment auto).
Exit status: 0 when the run completed (even with failure rows), 1 usage error, 2 bad input folder.
EOF
}

die_usage() {
  echo "$TOOL: error: $1 (see --help)" >&2
  exit 1
}
die_input() {
  echo "$TOOL: error: $1" >&2
  exit 2
}

now() {
  if [[ -n "${EPOCHREALTIME:-}" ]]; then echo "$EPOCHREALTIME"; else date +%s.%N; fi
}

# CSV field: quoted when it holds a comma, a quote or a newline.
csv_field() {
  local s="$1"
  if [[ "$s" == *[,\"$'\n']* ]]; then
    s="${s//\"/\"\"}"
    printf '"%s"' "$s"
  else
    printf '%s' "$s"
  fi
}

row_status() {  # the status column of a row file (the 15th field from the end)
  awk -F, '{ print $(NF-14) }' "$1" 2>/dev/null
}

# "fit,poor_patches,fallback_patches" of a meshmosaic report (empty fields when it has none): the
# top-level keys, which dump(2) indents by two spaces, the fit's own figure by four.
report_fit() {
  awk '
    /^  "fit": \{/ { in_fit = 1; next }
    in_fit && /^    "fit": / { v = $2; sub(/,$/, "", v); fit = v }
    /^  [^ ]/ { in_fit = 0 }
    /^  "poor_patches": / { v = $2; sub(/,$/, "", v); poor = v }
    /^  "fallback_patches": / { v = $2; sub(/,$/, "", v); fell = v }
    END { printf "%s,%s,%s", fit, poor, fell }' "$1" 2>/dev/null || printf ',,'
}

# The error line of a failure: the last line of its log that says "error", not counting the
# script's own "## " lines. summary.md and report.html both show it.
error_line() {
  grep -v '^## ' "$1" 2>/dev/null | grep -i 'error' | tail -n 1
}

# The name of a mesh's files in report/ (thumbs/ID.png, data/ID.js): the first 16 hex digits of the
# SHA-1 of its name, which is safe in a file name and a URL whatever the mesh is called.
# examples/report/make_report.py computes the same.
mesh_id() {
  printf '%s' "$1" | sha1sum | cut -c1-16
}

# Runs a tool for the report (meshmosaic-render, meshmosaic-convert) within --timeout. Its stderr
# goes to the mesh's log as "## " lines, so that error_line still finds meshmosaic's own error.
report_tool() {  # LOG TOOL ARGS...
  local log="$1" err rc
  shift
  local limit=()
  [[ -n "$MMDS_TIMEOUT" ]] && limit=(timeout --kill-after=10 "$MMDS_TIMEOUT")
  echo "## $(basename "$1") ${*:2}" >> "$log"
  err="$("${limit[@]}" "$@" 2>&1 > /dev/null < /dev/null)"
  rc=$?
  [[ -z "$err" ]] || printf '%s\n' "$err" | sed 's/^/## /' >> "$log"
  [[ $rc -eq 0 ]] || echo "## $(basename "$1") exit $rc" >> "$log"
  return $rc
}

# The report's thumbnail (input | output, one PNG) and 3D-view data of one mesh, made once, when its
# row is. Either is left out when its tool is missing or fails; a failed conversion has an input only.
report_pictures() {  # ID IN_MESH OUT_MESH LOG
  local id="$1" in_mesh="$2" out_mesh="$3" log="$4"
  local thumb="$MMDS_OUT/report/thumbs/$id.png" data="$MMDS_OUT/report/data/$id.js"
  local have_out=0
  [[ -f "$out_mesh" ]] && have_out=1
  if [[ -n "$MMDS_RENDER" ]]; then
    # Input | output; when one of them cannot be read, the other alone.
    local render=(--out "$thumb" --size 160 --views iso --same-frame)
    if [[ $have_out -eq 0 ]] || ! report_tool "$log" "$MMDS_RENDER" "$in_mesh" "$out_mesh" "${render[@]}"; then
      { [[ $have_out -eq 1 ]] && report_tool "$log" "$MMDS_RENDER" "$out_mesh" "${render[@]}"; } ||
        report_tool "$log" "$MMDS_RENDER" "$in_mesh" "${render[@]}"
    fi
  fi
  if [[ -n "$MMDS_GLB" ]]; then
    # window.MM_DATA[ID] = {input: base64 GLB or null, output: ...}: a classic script, which a page
    # opened from disk may load (it may not fetch() a file). A point cloud input has no GLB.
    local work
    work="$(mktemp -d "$MMDS_OUT/report/data/.$id.XXXXXX")" || return 0
    report_tool "$log" "$MMDS_GLB" "$in_mesh" "$work/input.glb" || rm -f "$work/input.glb"
    [[ $have_out -eq 1 ]] && { report_tool "$log" "$MMDS_GLB" "$out_mesh" "$work/output.glb" || rm -f "$work/output.glb"; }
    if [[ -s "$work/input.glb" || -s "$work/output.glb" ]]; then
      {
        printf 'window.MM_DATA = window.MM_DATA || {};\nwindow.MM_DATA["%s"] = {\n' "$id"
        local side
        for side in input output; do
          if [[ -s "$work/$side.glb" ]]; then
            printf '  %s: "' "$side"; base64 -w0 "$work/$side.glb"; printf '",\n'
          else
            printf '  %s: null,\n' "$side"
          fi
        done
        printf '};\n'
      } > "$work/data.js" && mv -f "$work/data.js" "$data"
    fi
    rm -rf "$work"
  fi
  return 0
}

# ---- one mesh (run by the parallel runner as `run-dataset.sh __one REL`) ---------------------------
one_mesh() {
  local rel="$1"
  local stem="${rel%.*}"
  local in_mesh="$MMDS_IN/$rel"
  local out_mesh="$MMDS_OUT/meshes/$stem.$MMDS_EXT"
  local row="$MMDS_OUT/rows/$rel.csv"
  local log="$MMDS_OUT/logs/$rel.log"
  local report="$MMDS_OUT/reports/$rel.json"
  if [[ -f "$row" ]]; then
    if [[ "$MMDS_RETRY" != 1 || "$(row_status "$row")" == ok ]]; then return 0; fi
  fi
  mkdir -p "$(dirname "$out_mesh")" "$(dirname "$row")" "$(dirname "$log")" "$(dirname "$report")" || return 1
  local id
  id="$(mesh_id "$rel")"
  rm -f "$out_mesh" "$report" "$MMDS_OUT/report/thumbs/$id.png" "$MMDS_OUT/report/data/$id.js"

  local convert_args=() eval_args=()
  mapfile -d '' convert_args < "$MMDS_CONVERT_ARGS"
  mapfile -d '' eval_args < "$MMDS_EVAL_ARGS"
  local limit=()
  [[ -n "$MMDS_TIMEOUT" ]] && limit=(timeout --kill-after=10 "$MMDS_TIMEOUT")

  local status="ok" metrics="$EMPTY_METRICS" rc t0 t1 seconds
  {
    echo "## $(date -u +%Y-%m-%dT%H:%M:%SZ) $(hostname)"
    echo "## meshmosaic $rel"
  } > "$log"
  t0="$(now)"
  "${limit[@]}" "$MMDS_CONVERT" "$in_mesh" "$out_mesh" --threads "$MMDS_THREADS" --report "$report" \
    "${convert_args[@]}" >> "$log" 2>&1 < /dev/null
  rc=$?
  t1="$(now)"
  seconds="$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f", b - a }')"
  if [[ $rc -eq 5 ]]; then  # --require-fit: written, but poor
    status="poor_fit"
    echo "## meshmosaic exit 5: poor fit" >> "$log"
    rc=0
  fi
  if [[ $rc -ne 0 ]]; then
    if [[ -n "$MMDS_TIMEOUT" && ( $rc -eq 124 || $rc -eq 137 ) ]]; then status="convert_timeout"; else status="convert_failed"; fi
    echo "## meshmosaic exit $rc" >> "$log"
  else
    echo "## meshmosaic-eval $rel" >> "$log"
    local out
    out="$("$MMDS_EVAL" "$in_mesh" "$out_mesh" --csv --samples "$MMDS_SAMPLES" --seed "$MMDS_SEED" \
             --threads "$MMDS_THREADS" "${eval_args[@]}" 2>> "$log" < /dev/null)"
    rc=$?
    local values
    values="$(printf '%s\n' "$out" | sed -n 2p)"
    if [[ $rc -ne 0 || -z "$values" ]]; then
      [[ "$status" == ok ]] && status="eval_failed"
      echo "## meshmosaic-eval exit $rc" >> "$log"
    else
      metrics="$values"
    fi
  fi
  # Before the row: a mesh that has a row has its pictures, a resumed run does not redo them.
  report_pictures "$id" "$in_mesh" "$out_mesh" "$log"
  local tmp="$row.tmp.$$"
  printf '%s,%s,%s,%s,%s\n' "$(csv_field "$rel")" "$status" "$seconds" "$metrics" "$(report_fit "$report")" > "$tmp" &&
    mv -f "$tmp" "$row"
  printf '%s: [%s] %s (%s s)\n' "$TOOL" "$status" "$rel" "$seconds" >&2
  return 0
}

if [[ "${1:-}" == "__one" ]]; then
  one_mesh "$2"
  exit $?
fi

# ---- arguments ---------------------------------------------------------------------------------------
bin_dir="" jobs="" threads=1 shard="" samples=100000 seed=0 normalize="box" frame="each" ext="obj"
timeout_s="" retry=0 runner="auto" summary_only=0 force=0
positional=() convert_args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    --bin-dir|--jobs|--threads|--shard|--samples|--seed|--normalize|--frame|--ext|--timeout|--runner)
      [[ $# -ge 2 ]] || die_usage "$1 needs a value"
      case "$1" in
        --bin-dir) bin_dir="$2" ;; --jobs) jobs="$2" ;; --threads) threads="$2" ;; --shard) shard="$2" ;;
        --samples) samples="$2" ;; --seed) seed="$2" ;; --normalize) normalize="$2" ;; --frame) frame="$2" ;;
        --ext) ext="$2" ;; --timeout) timeout_s="$2" ;; --runner) runner="$2" ;;
      esac
      shift 2 ;;
    --retry-failed) retry=1; shift ;;
    --summary-only) summary_only=1; shift ;;
    --force) force=1; shift ;;
    --) shift; convert_args=("$@"); break ;;
    -*) die_usage "unknown option $1" ;;
    *) positional+=("$1"); shift ;;
  esac
done
[[ ${#positional[@]} -eq 2 ]] || die_usage "expected IN_DIR and OUT_DIR"
is_uint() { [[ "$1" =~ ^[0-9]+$ ]]; }
[[ -z "$jobs" ]] || { is_uint "$jobs" && [[ "$jobs" -ge 1 ]]; } || die_usage "--jobs must be a positive integer"
{ is_uint "$threads" && [[ "$threads" -ge 1 ]]; } || die_usage "--threads must be a positive integer"
{ is_uint "$samples" && [[ "$samples" -ge 1 ]]; } || die_usage "--samples must be a positive integer"
is_uint "$seed" || die_usage "--seed must be a non-negative integer"
[[ -z "$timeout_s" ]] || [[ "$timeout_s" =~ ^[0-9]+(\.[0-9]+)?$ ]] || die_usage "--timeout must be a number of seconds"
case "$normalize" in box|diagonal|none) ;; *) die_usage "--normalize must be box, diagonal or none" ;; esac
case "$frame" in each|reference) ;; *) die_usage "--frame must be each or reference" ;; esac
case "$runner" in auto|parallel|xargs) ;; *) die_usage "--runner must be auto, parallel or xargs" ;; esac
[[ "$ext" =~ ^(obj|ply|off|stl|drc)$ ]] || die_usage "--ext must be obj, ply, off, stl or drc"
shard_i=0 shard_n=1
if [[ -n "$shard" ]]; then
  [[ "$shard" =~ ^([0-9]+)/([0-9]+)$ ]] || die_usage "--shard must be I/N"
  shard_i=$((10#${BASH_REMATCH[1]})) shard_n=$((10#${BASH_REMATCH[2]}))
  [[ $shard_n -ge 1 && $shard_i -lt $shard_n ]] || die_usage "--shard I/N needs 0 <= I < N, got $shard"
fi

[[ -d "${positional[0]}" ]] || die_input "${positional[0]}: not a directory"
in_dir="$(cd "${positional[0]}" && pwd)"
mkdir -p "${positional[1]}" 2>/dev/null || die_input "${positional[1]}: cannot create the output directory"
out_dir="$(cd "${positional[1]}" && pwd)"
[[ -w "$out_dir" ]] || die_input "$out_dir: output directory is not writable"
[[ "$out_dir" != "$in_dir" ]] || die_input "$out_dir: OUT_DIR must differ from IN_DIR"

locate_bin() {  # NAME -> path on stdout; status 1 when it is not there
  local name="$1" candidate
  if [[ -n "$bin_dir" ]]; then
    candidate="$bin_dir/$name"
    [[ -x "$candidate" ]] || return 1
    (cd "$(dirname "$candidate")" && echo "$(pwd)/$name")
    return
  fi
  if candidate="$(command -v "$name")"; then echo "$candidate"; return; fi
  for candidate in "./build/release/$name" "$(dirname "$SELF")/../build/release/$name"; do
    if [[ -x "$candidate" ]]; then (cd "$(dirname "$candidate")" && echo "$(pwd)/$name"); return; fi
  done
  return 1
}
find_bin() {  # NAME -> path on stdout, or the run stops
  locate_bin "$1" && return
  if [[ -n "$bin_dir" ]]; then die_input "$bin_dir/$1: not found or not executable"; fi
  die_input "$1: not found (use --bin-dir, PATH or build/release)"
}

convert_bin="$(find_bin meshmosaic)" || exit $?

# ---- the mesh list: sorted, so every shard sees the same order ---------------------------------------
# What meshmosaic reads comes from meshmosaic itself (`--formats`, its one list of formats).
extensions="$("$convert_bin" --formats | cut -d' ' -f1 | tr '\n' ' ')"
names=()
for e in $extensions; do names+=(${names[@]:+-o} -iname "*$e"); done
meshes=()
while IFS= read -r -d '' rel; do
  meshes+=("$rel")
done < <(find "$in_dir" -path "$out_dir" -prune -o -type f \( "${names[@]}" \) -printf '%P\0' | sort -z)
[[ ${#meshes[@]} -gt 0 ]] || die_input "$in_dir: no meshes (${extensions% }) found"
declare -A stems=()
for rel in "${meshes[@]}"; do
  stem="${rel%.*}"
  [[ -z "${stems[$stem]:-}" ]] || die_input "$in_dir: '${stems[$stem]}' and '$rel' would both be written to meshes/$stem.$ext"
  stems[$stem]="$rel"
done

# ---- results.csv and the summary from whatever rows exist (any shard) ---------------------------------
write_summary() {
  local results="$out_dir/results.csv" tmp
  tmp="$(mktemp "$out_dir/.results.XXXXXX")" || die_input "$out_dir: cannot write"
  local pending=0
  {
    echo "$CSV_HEADER"
    for rel in "${meshes[@]}"; do
      if [[ -f "$out_dir/rows/$rel.csv" ]]; then cat "$out_dir/rows/$rel.csv"; else pending=$((pending + 1)); fi
    done
  } > "$tmp"
  mv -f "$tmp" "$results"
  # Fields are read from the end of the line, so mesh names holding commas do not shift them.
  local figures
  figures="$(awk -F, -v total="${#meshes[@]}" -v pending="$pending" '
    NR == 1 { next }
    {
      status = $(NF-14)
      if (status != "ok") { failed++; next }
      ok++; sec += $(NF-13); hd += $(NF-10); l1 += $(NF-9); l2 += $(NF-8); nc += $(NF-7)
      f1 += $(NF-6); ecd += $(NF-5); ef1 += $(NF-4); wt += $(NF-3)
      if ($(NF-2) != "") { fits++; fit += $(NF-2) }
      fell += $NF
    }
    END {
      printf "%d,%d,%d,%d", total, ok, failed, pending
      if (ok > 0) printf ",%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.4f,%.3f", hd/ok, l1/ok, l2/ok, nc/ok, f1/ok, ecd/ok, ef1/ok, wt/ok, sec/ok
      else printf ",,,,,,,,,"
      if (fits > 0) printf ",%.4f,%d\n", fit/fits, fell
      else printf ",,%d\n", fell
    }' "$results")"
  tmp="$(mktemp "$out_dir/.summary.XXXXXX")"
  { echo "meshes,ok,failed,pending,hd,cd_l1,cd_l2_x1e3,nc,f1,ecd,ef1,watertight_fraction,mean_seconds,mean_fit,fallback_patches"; echo "$figures"; } > "$tmp"
  mv -f "$tmp" "$out_dir/summary.csv"

  local f
  IFS=, read -r -a f <<< "$figures"
  tmp="$(mktemp "$out_dir/.summary.XXXXXX")"
  {
    echo "# meshmosaic dataset run"
    echo
    echo "Input: \`$in_dir\`. Protocol: $(cat "$out_dir/protocol.txt" 2>/dev/null)."
    echo
    echo "| meshes | ok | failed | pending | HD | CD-L1 | CD-L2 (x1e3) | NC | F1 | ECD | EF1 | watertight | mean s | fit | fell back |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    local wt="${f[11]:-}"
    [[ -n "$wt" ]] && wt="$(awk -v w="$wt" 'BEGIN { printf "%.1f%%", 100 * w }')"
    echo "| ${f[0]} | ${f[1]} | ${f[2]} | ${f[3]} | ${f[4]:-} | ${f[5]:-} | ${f[6]:-} | ${f[7]:-} | ${f[8]:-} | ${f[9]:-} | ${f[10]:-} | $wt | ${f[12]:-} | ${f[13]:-} | ${f[14]:-} |"
    echo
    echo "Means over the meshes with status ok; failed and pending meshes are not in the means."
    if [[ "${f[2]}" -gt 0 ]]; then
      echo
      echo "Failures (last error line of logs/MESH.log):"
      echo
      for rel in "${meshes[@]}"; do
        local row="$out_dir/rows/$rel.csv"
        [[ -f "$row" ]] || continue
        local st
        st="$(row_status "$row")"
        [[ "$st" == ok ]] && continue
        local why
        why="$(error_line "$out_dir/logs/$rel.log")"
        echo "- \`$rel\`: $st${why:+: $why}"
      done
    fi
  } > "$tmp"
  mv -f "$tmp" "$out_dir/summary.md"
}

# ---- report.html from the same rows: the page's own files, then the page ------------------------------
copy_file() {  # SRC DEST: through a temporary, so an open page never sees half a file
  local tmp="$2.tmp.$$"
  cp -f "$1" "$tmp" && mv -f "$tmp" "$2"
}
write_report() {
  local dest="$out_dir/report" three="$REPORT_SRC/node_modules/three" f
  if ! command -v python3 > /dev/null; then
    echo "$TOOL: warning: python3 not found: no report.html" >&2
    return 0
  fi
  mkdir -p "$dest/three" "$dest/thumbs" "$dest/data" || { echo "$TOOL: warning: cannot write $dest" >&2; return 0; }
  for f in report.js report.css; do copy_file "$REPORT_SRC/$f" "$dest/$f"; done
  if [[ -f "$three/build/three.min.js" && -f "$three/examples/js/controls/OrbitControls.js" &&
        -f "$three/examples/js/loaders/GLTFLoader.js" ]]; then
    copy_file "$three/build/three.min.js" "$dest/three/three.min.js"
    copy_file "$three/examples/js/controls/OrbitControls.js" "$dest/three/OrbitControls.js"
    copy_file "$three/examples/js/loaders/GLTFLoader.js" "$dest/three/GLTFLoader.js"
    copy_file "$three/LICENSE" "$dest/three/LICENSE"
  elif [[ ! -f "$dest/three/three.min.js" ]]; then
    echo "$TOOL: warning: three.js is not installed in $REPORT_SRC (npm ci --prefix examples/report): report.html has no 3D views" >&2
  fi
  # Per mesh: its name and, for a failure row, its error line.
  local why
  for rel in "${meshes[@]}"; do
    why=""
    if [[ -f "$out_dir/rows/$rel.csv" && "$(row_status "$out_dir/rows/$rel.csv")" != ok ]]; then
      why="$(error_line "$out_dir/logs/$rel.log")"
    fi
    printf '%s\0%s\0' "$rel" "$why"
  done | python3 "$REPORT_SRC/make_report.py" "$out_dir" "$in_dir" ||
    echo "$TOOL: warning: report.html could not be written" >&2
}

mkdir -p "$out_dir/rows" "$out_dir/logs" "$out_dir/meshes" "$out_dir/reports" "$out_dir/report/thumbs" "$out_dir/report/data" ||
  die_input "$out_dir: cannot create subfolders"
if [[ $summary_only -eq 1 ]]; then
  write_summary
  write_report
  cat "$out_dir/summary.md"
  exit 0
fi

eval_bin="$(find_bin meshmosaic-eval)" || exit $?
# The report's pictures: without these tools, report.html has no thumbnails or no 3D views.
render_bin="$(locate_bin meshmosaic-render)" || render_bin=""
glb_bin="$(locate_bin meshmosaic-convert)" || glb_bin=""

# The protocol is fixed per OUT_DIR: rows made with other settings must not be averaged together.
protocol="meshmosaic-eval --samples $samples --seed $seed --normalize $normalize --frame $frame; meshmosaic output .$ext"
protocol+="; meshmosaic options:"
for a in "${convert_args[@]}"; do protocol+=" $(printf '%q' "$a")"; done
if [[ -f "$out_dir/protocol.txt" ]] && [[ "$(cat "$out_dir/protocol.txt")" != "$protocol" ]]; then
  if [[ $force -ne 1 ]]; then
    die_usage "$out_dir was started with other settings ($(cat "$out_dir/protocol.txt")); use another OUT_DIR or --force"
  fi
fi
tmp="$(mktemp "$out_dir/.protocol.XXXXXX")" && echo "$protocol" > "$tmp" && mv -f "$tmp" "$out_dir/protocol.txt"
echo "$(date -u +%Y-%m-%dT%H:%M:%SZ) $(hostname) shard $shard_i/$shard_n: $protocol" >> "$out_dir/runs.log"

# ---- this shard's work list --------------------------------------------------------------------------
todo=()
done_count=0
for k in "${!meshes[@]}"; do
  [[ $((k % shard_n)) -eq $shard_i ]] || continue
  rel="${meshes[$k]}"
  row="$out_dir/rows/$rel.csv"
  if [[ -f "$row" ]] && [[ $retry -ne 1 || "$(row_status "$row")" == ok ]]; then
    done_count=$((done_count + 1))
  else
    todo+=("$rel")
  fi
done

if [[ -z "$jobs" ]]; then
  cpus="$(nproc 2>/dev/null || echo 1)"
  jobs=$((cpus / threads))
  [[ $jobs -ge 1 ]] || jobs=1
fi
if [[ "$runner" == auto ]]; then
  if command -v parallel > /dev/null 2>&1; then runner=parallel; else runner=xargs; fi
fi
echo "$TOOL: shard $shard_i/$shard_n: ${#todo[@]} to run, $done_count already done; $jobs jobs x $threads threads ($runner)" >&2
if [[ ${#todo[@]} -gt 0 && ( -z "$render_bin" || -z "$glb_bin" ) ]]; then
  lacking=""
  [[ -n "$render_bin" ]] || lacking="meshmosaic-render (thumbnails)"
  [[ -n "$glb_bin" ]] || lacking+="${lacking:+ and }meshmosaic-convert (3D views)"
  echo "$TOOL: warning: $lacking not found: report.html lacks them for the meshes of this run" >&2
fi

args_dir="$(mktemp -d "$out_dir/.args.XXXXXX")" || die_input "$out_dir: cannot write"
trap 'rm -rf "$args_dir"' EXIT
printf '%s\0' "${convert_args[@]}" > "$args_dir/convert"
[[ ${#convert_args[@]} -gt 0 ]] || : > "$args_dir/convert"
eval_args=(--normalize "$normalize" --frame "$frame")
printf '%s\0' "${eval_args[@]}" > "$args_dir/eval"

export MMDS_IN="$in_dir" MMDS_OUT="$out_dir" MMDS_CONVERT="$convert_bin" MMDS_EVAL="$eval_bin"
export MMDS_THREADS="$threads" MMDS_SAMPLES="$samples" MMDS_SEED="$seed" MMDS_EXT="$ext"
export MMDS_TIMEOUT="$timeout_s" MMDS_RETRY="$retry" MMDS_RENDER="$render_bin" MMDS_GLB="$glb_bin"
export MMDS_CONVERT_ARGS="$args_dir/convert" MMDS_EVAL_ARGS="$args_dir/eval"

if [[ ${#todo[@]} -gt 0 ]]; then
  if [[ "$runner" == parallel ]]; then
    command -v parallel > /dev/null 2>&1 || die_usage "--runner parallel: GNU parallel is not installed"
    printf '%s\0' "${todo[@]}" | parallel --will-cite -0 -j "$jobs" -q "$SELF" __one {}
  else
    printf '%s\0' "${todo[@]}" | xargs -0 -P "$jobs" -n 1 "$SELF" __one
  fi
  # A worker fails only when it cannot write its row; the rows say what happened.
  [[ $? -eq 0 ]] || echo "$TOOL: warning: some workers could not record their mesh (see above)" >&2
fi

write_summary
write_report
cat "$out_dir/summary.md"
