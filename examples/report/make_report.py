"""Writes OUT_DIR/report.html, the dataset run's page, from what the run left in OUT_DIR.

    python3 make_report.py OUT_DIR IN_DIR < MESHES

examples/run-dataset.sh calls it at the end of every run. MESHES is the list of meshes in list order,
two NUL-terminated fields per mesh: its name (the path relative to IN_DIR) and, for a failure row,
its error line (the one summary.md shows), empty otherwise. For each mesh it reads rows/MESH.csv
(no file: pending), reports/MESH.json (patches, boundary edges) and looks for the thumbnail
report/thumbs/ID.png and the 3D view's data report/data/ID.js that the run made, ID being the
first 16 hex digits of the SHA-1 of the mesh name (as run-dataset.sh's mesh_id). The page itself
is the template report.html beside this file; every string put into it is escaped here, the
table is sorted and the 3D view shown by report/report.js. Standard library only.
"""
import csv
import hashlib
import html
import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

# The columns of the page: key, header, kind (num or text), tooltip. Keys of results.csv keep
# their names; patches and boundary_edges come from the report.
COLUMNS = [
    ("mesh", "mesh", "text", "path relative to the input folder"),
    ("status", "status", "text", "ok, convert_failed, convert_timeout, eval_failed, poor_fit or pending"),
    ("ref_faces", "faces in", "num", "faces of the input (ref_faces)"),
    ("gen_faces", "faces out", "num", "faces of the output (gen_faces)"),
    ("patches", "patches", "num", "patches of the segmentation (meshmosaic's report)"),
    ("boundary_edges", "boundary edges", "num", "open edges of the output (meshmosaic's report)"),
    ("hd", "HD", "num", "Hausdorff distance (lower is better)"),
    ("cd_l1", "CD-L1", "num", "Chamfer distance L1 (lower is better)"),
    ("cd_l2_x1e3", "CD-L2 x1e3", "num", "Chamfer distance L2 times 1000 (lower is better)"),
    ("nc", "NC", "num", "normal consistency (higher is better)"),
    ("f1", "F1", "num", "F-score (higher is better)"),
    ("ecd", "ECD", "num", "edge Chamfer distance (lower is better)"),
    ("ef1", "EF1", "num", "edge F-score (higher is better)"),
    ("watertight", "watertight", "num", "1 when the output is closed"),
    ("fit", "fit", "num", "the output's fit to its input, 0 to 1 (meshmosaic's report)"),
    ("seconds", "seconds", "num", "wall time of meshmosaic"),
]
ROW_FIELDS = ["status", "seconds", "ref_faces", "gen_faces", "hd", "cd_l1", "cd_l2_x1e3", "nc", "f1",
              "ecd", "ef1", "watertight", "fit", "poor_patches", "fallback_patches"]
POINT_CLOUD_EXTENSIONS = (".xyz", ".pts", ".npy")


def esc(value):
    return html.escape(value, quote=True)


def text(raw):
    return raw.decode("utf-8", "replace")


def mesh_id(name):
    return hashlib.sha1(name).hexdigest()[:16]


def read_row(path):
    """The fields after the mesh name of a row file, by name; None when there is no row."""
    try:
        with open(path, newline="", encoding="utf-8", errors="replace") as f:
            fields = next(csv.reader(f), [])
    except OSError:
        return None
    if len(fields) < len(ROW_FIELDS) + 1:
        return None
    return dict(zip(ROW_FIELDS, fields[-len(ROW_FIELDS):]))


def read_report(path):
    try:
        with open(path, encoding="utf-8") as f:
            report = json.load(f)
    except (OSError, ValueError):
        return {}
    return report if isinstance(report, dict) else {}


def shown(key, value):
    """How a value is shown in its cell (the cell keeps the exact value for sorting)."""
    if value == "":
        return ""
    try:
        number = float(value)
    except ValueError:
        return value
    if key == "watertight":
        return "yes" if number else "no"
    if key == "seconds":
        return "%.2f" % number
    if key == "fit":
        return "%.3f" % number
    if value.lstrip("-").isdigit():
        return value
    return "%.4g" % number


def mesh_row(out_dir, order, name, why):
    ident = mesh_id(name)
    row = read_row(os.path.join(out_dir, b"rows", name + b".csv"))
    report = read_report(os.path.join(out_dir, b"reports", name + b".json"))
    values = dict.fromkeys((key for key, _, _, _ in COLUMNS[2:]), "")
    status = "pending"
    if row is not None:
        status = row["status"]
        values.update((k, row[k]) for k in values if k in row)
    output = report.get("output") if isinstance(report.get("output"), dict) else {}
    inputs = report.get("input") if isinstance(report.get("input"), dict) else {}
    patches = report.get("patches_total")
    values["patches"] = str(patches) if isinstance(patches, int) else ""
    boundary = output.get("boundary_edges")
    values["boundary_edges"] = str(boundary) if isinstance(boundary, int) else ""
    points = inputs.get("points", 0)
    point_cloud = (isinstance(points, int) and points > 0 and not inputs.get("faces")) or \
        name.lower().endswith(tuple(e.encode() for e in POINT_CLOUD_EXTENSIONS))

    thumb = os.path.exists(os.path.join(out_dir, b"report", b"thumbs", ident.encode() + b".png"))
    data = os.path.exists(os.path.join(out_dir, b"report", b"data", ident.encode() + b".js"))
    display = text(name)

    cells = []
    mesh_cell = '<span class="name">%s</span>' % esc(display)
    if why:
        mesh_cell += '<div class="why">%s</div>' % esc(text(why))
    cells.append('<td data-v="%s">%s</td>' % (esc(display), mesh_cell))
    cells.append('<td data-v="%s"><span class="st st-%s">%s</span></td>'
                 % (esc(status), esc(status), esc(status.replace("_", " "))))
    if thumb:
        cells.append('<td class="thumb"><img loading="lazy" alt="" src="report/thumbs/%s.png"></td>' % ident)
    else:
        cells.append('<td class="thumb"></td>')
    if data:
        cells.append('<td><button type="button" class="view" title="input and output in 3D">3D</button></td>')
    else:
        cells.append("<td></td>")
    for key, _, _, _ in COLUMNS[2:]:
        value = values[key]
        title = ' title="%s"' % esc(value) if shown(key, value) != value else ""
        cells.append('<td data-v="%s"%s>%s</td>' % (esc(value), title, esc(shown(key, value))))
    return ('<tr class="row-%s" data-order="%d" data-id="%s" data-name="%s" data-kind="%s">%s</tr>'
            % (esc(status), order, ident, esc(display), "points" if point_cloud else "mesh", "".join(cells)))


def summary_table(out_dir):
    """summary.csv (written just before by run-dataset.sh) as a two-row table."""
    try:
        with open(os.path.join(out_dir, b"summary.csv"), newline="") as f:
            lines = list(csv.reader(f))
    except OSError:
        return ""
    if len(lines) < 2:
        return ""
    head = "".join("<th>%s</th>" % esc(h) for h in lines[0])
    body = "".join("<td>%s</td>" % esc(shown("", v)) for v in lines[1])
    return '<table class="summary"><tr>%s</tr><tr>%s</tr></table>' % (head, body)


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: make_report.py OUT_DIR IN_DIR < MESHES")
    out_dir = os.fsencode(sys.argv[1])
    in_dir = text(os.fsencode(sys.argv[2]))
    fields = sys.stdin.buffer.read().split(b"\0")
    pairs = list(zip(fields[0::2], fields[1::2]))
    rows = [mesh_row(out_dir, order, name, why) for order, (name, why) in enumerate(pairs)]
    try:
        with open(os.path.join(out_dir, b"protocol.txt"), encoding="utf-8", errors="replace") as f:
            protocol = f.read().strip()
    except OSError:
        protocol = ""
    header = "".join('<th data-key="%s" data-type="%s" title="%s">%s</th>' % (key, kind, esc(tip), esc(label))
                     for key, label, kind, tip in COLUMNS)
    pictures = '<th class="nosort">input | output</th><th class="nosort">view</th>'
    split = header.index('<th data-key="%s"' % COLUMNS[2][0])
    header = header[:split] + pictures + header[split:]
    with open(os.path.join(HERE, "report.html"), encoding="utf-8") as f:
        page = f.read()
    fills = {"input": esc(in_dir), "protocol": esc(protocol), "summary": summary_table(out_dir),
             "header": header, "rows": "\n".join(rows)}
    # One pass, so that no filled-in text is taken for a placeholder.
    page = re.sub(r"\{\{(\w+)\}\}", lambda m: fills[m.group(1)], page)
    target = os.path.join(out_dir, b"report.html")
    tmp = os.path.join(out_dir, b".report.html.%d.tmp" % os.getpid())
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(page)
    os.replace(tmp, target)


if __name__ == "__main__":
    main()
