#!/usr/bin/env python3
"""Render OBJ meshes side by side into a PNG, for the docs.

    python3 examples/render_mesh.py IN.obj [IN2.obj ...] --out OUT.png
            [--size 320] [--views iso front side top] [--up y]
            [--same-frame] [--no-edges]

One column per mesh, one row per view.  Flat shading with the triangle edges
drawn on top, so the topology of artist meshes stays visible.  Needs only
numpy; the PNG is written by hand so that it runs on bare CI machines.
"""
import argparse
import os
import struct
import zlib

import numpy as np

# Direction towards the camera; the light comes from the camera as well.
VIEWS = {
    "front": (0.0, 0.0, 1.0),
    "side": (1.0, 0.0, 0.0),
    "top": (0.0, 1.0, 0.0),
    "iso": (1.0, 0.8, 1.4),
}
# Rotations (not reflections, so the mesh is not mirrored) that bring the
# chosen up axis onto +y.
UP = {
    "y": lambda v: v,
    "z": lambda v: np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1),
    "x": lambda v: np.stack([-v[:, 1], v[:, 0], v[:, 2]], axis=1),
}
MESH_GREY, BACKGROUND, EDGE_GREY = 232.0, 255, 45.0
AMBIENT = 0.3
CHUNK = 4_000_000  # candidate pixels per batch: bounds memory for huge triangles


def load_obj(path):
    """Return vertices (n,3), triangles (m,3) and, per triangle, which of
    its edges (opposite vertex 0, 1, 2) are polygon edges; raise ValueError."""
    verts, tris, real = [], [], []
    # latin-1 decodes any bytes: a binary file gets a parse error, not a traceback.
    with open(path, encoding="latin-1") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    if len(parts) < 4:
                        raise ValueError("vertex needs 3 coordinates")
                    verts.append([float(t) for t in parts[1:4]])
                elif parts[0] == "f":
                    idx = []
                    for tok in parts[1:]:
                        i = int(tok.split("/")[0])
                        i = len(verts) + i if i < 0 else i - 1
                        if not 0 <= i < len(verts):
                            raise ValueError("face index out of range")
                        idx.append(i)
                    last = len(idx) - 2
                    for k in range(1, last + 1):
                        tris.append((idx[0], idx[k], idx[k + 1]))
                        # Fan diagonals are not edges of the artist's polygon.
                        real.append((True, k == last, k == 1))
            except ValueError as e:
                raise ValueError(f"line {lineno}: {e}") from None
    if not tris:
        raise ValueError("no faces")
    if not np.isfinite(verts).all():
        raise ValueError("non-finite vertex coordinate")
    return np.array(verts, dtype=np.float64), np.array(tris, dtype=np.int64), np.array(real)


def camera(view):
    """Orthonormal (right, up, towards-camera) rows for a view name."""
    d = np.array(VIEWS[view]) / np.linalg.norm(VIEWS[view])
    # Looking straight down y, world y cannot be screen up; use -z so the
    # front of the model is at the bottom of the picture.
    world_up = np.array([0.0, 0.0, -1.0]) if view == "top" else np.array([0.0, 1.0, 0.0])
    right = np.cross(world_up, d)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(d, right), d])


def frame(points2d, size):
    """Centre and scale that fit the projected points into 90% of the panel."""
    lo, hi = points2d.min(axis=0), points2d.max(axis=0)
    return (lo + hi) / 2, 0.9 * size / max(float((hi - lo).max()), 1e-12)


def render(verts, tris, real, cam, centre, scale, size, edges):
    """Rasterise one panel; returns a (size, size, 3) uint8 image."""
    p = verts @ cam.T
    # Pixel (i, j) has its centre at (i + .5, j + .5); screen y grows downwards.
    sx = size / 2 + (p[:, 0] - centre[0]) * scale
    sy = size / 2 - (p[:, 1] - centre[1]) * scale
    X, Y, Z = sx[tris], sy[tris], p[tris, 2]  # (m, 3) each; Z larger = nearer

    n = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    # Two-sided: faces may be back-facing or badly oriented, shade them anyway.
    shade = MESH_GREY * (AMBIENT + (1 - AMBIENT) * np.abs(n @ cam[2]))

    area2 = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])
    # Opposite edge of each vertex, for the edge-distance test below.
    elen = np.stack([np.hypot(X[:, 2] - X[:, 1], Y[:, 2] - Y[:, 1]),
                     np.hypot(X[:, 0] - X[:, 2], Y[:, 0] - Y[:, 2]),
                     np.hypot(X[:, 1] - X[:, 0], Y[:, 1] - Y[:, 0])], axis=1)
    # Fade edges out on tiny triangles, else dense meshes turn into black blobs.
    edge_alpha = np.clip((np.sqrt(np.abs(area2)) - 2.5) / 5.0, 0, 1) if edges else np.zeros(len(tris))

    i0 = np.clip(np.ceil(X.min(1) - 0.5), 0, size).astype(np.int64)
    i1 = np.clip(np.floor(X.max(1) - 0.5), -1, size - 1).astype(np.int64)
    j0 = np.clip(np.ceil(Y.min(1) - 0.5), 0, size).astype(np.int64)
    j1 = np.clip(np.floor(Y.max(1) - 0.5), -1, size - 1).astype(np.int64)
    w, h = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    count = np.where(np.abs(area2) > 1e-12, w * h, 0)

    zbuf = np.full(size * size, -np.inf)
    colour = np.full(size * size, float(BACKGROUND))
    live = np.nonzero(count)[0]
    # Batches of triangles whose bounding boxes together hold ~CHUNK pixels;
    # every candidate pixel of a batch is tested at once.
    batch = np.cumsum(count[live]) // CHUNK
    for b in np.unique(batch):
        t = live[batch == b]
        tri = np.repeat(t, count[t])
        local = np.arange(len(tri)) - np.repeat(np.cumsum(count[t]) - count[t], count[t])
        px = i0[tri] + local % w[tri]
        py = j0[tri] + local // w[tri]
        cx, cy = px + 0.5, py + 0.5
        x, y = X[tri], Y[tri]
        # Edge functions, each being twice the area of a sub-triangle.
        e = np.stack([(x[:, 2] - x[:, 1]) * (cy - y[:, 1]) - (y[:, 2] - y[:, 1]) * (cx - x[:, 1]),
                      (x[:, 0] - x[:, 2]) * (cy - y[:, 2]) - (y[:, 0] - y[:, 2]) * (cx - x[:, 2]),
                      (x[:, 1] - x[:, 0]) * (cy - y[:, 0]) - (y[:, 1] - y[:, 0]) * (cx - x[:, 0])], axis=1)
        bary = e / area2[tri, None]  # dividing by the signed area accepts both windings
        inside = (bary >= -1e-7).all(axis=1)
        tri, pix, bary, e = tri[inside], (py * size + px)[inside], bary[inside], e[inside]
        depth = (bary * Z[tri]).sum(axis=1)
        # Nearest candidate per pixel: sort by pixel, then nearest first.
        order = np.lexsort((-depth, pix))
        first = order[np.unique(pix[order], return_index=True)[1]]
        tri, pix, depth, e = tri[first], pix[first], depth[first], e[first]
        win = depth > zbuf[pix]
        tri, pix, depth, e = tri[win], pix[win], depth[win], e[win]
        zbuf[pix] = depth
        # Distance to the nearest edge of the visible triangle, so hidden edges
        # are never drawn; a ~1 px soft line on each side of the edge.
        dist = np.where(real[tri], np.abs(e) / np.maximum(elen[tri], 1e-12), np.inf).min(axis=1)
        ink = edge_alpha[tri] * np.clip(1.25 - dist, 0, 1) * 0.7
        colour[pix] = shade[tri] * (1 - ink) + EDGE_GREY * ink
    return np.repeat(colour.reshape(size, size, 1), 3, axis=2).round().astype(np.uint8)


def png_bytes(img):
    """Minimal PNG: 8-bit RGB, filter type 0 on every row."""
    h, w, _ = img.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * 3)], axis=1)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 9)) + chunk(b"IEND", b""))


def main():
    ap = argparse.ArgumentParser(prog="render_mesh.py", description=__doc__.split("\n")[0])
    ap.add_argument("meshes", nargs="+", metavar="IN.obj")
    ap.add_argument("--out", required=True, metavar="OUT.png")
    ap.add_argument("--size", type=int, default=320, help="panel size in pixels (default 320)")
    ap.add_argument("--views", "--view", nargs="+", choices=VIEWS, default=["iso"],
                    help="one row per view (default iso)")
    ap.add_argument("--up", choices=UP, default="y", help="up axis of the input (default y)")
    ap.add_argument("--same-frame", action="store_true",
                    help="frame every mesh like the first one, to compare output with input")
    ap.add_argument("--no-edges", dest="edges", action="store_false", help="do not draw triangle edges")
    args = ap.parse_args()
    if args.size < 8:
        ap.error("--size must be at least 8")

    def fail(path, problem):
        ap.exit(2, f"{ap.prog}: error: {path}: {problem}\n")

    meshes = []
    for path in args.meshes:  # load everything first: no partial picture on error
        try:
            v, t, real = load_obj(path)
        except OSError as e:
            fail(path, e.strerror or e)
        except ValueError as e:
            fail(path, e)
        meshes.append((UP[args.up](v), t, real))

    s = args.size
    img = np.full((s * len(args.views), s * len(meshes), 3), BACKGROUND, np.uint8)
    for row, view in enumerate(args.views):
        cam = camera(view)
        ref = frame((meshes[0][0] @ cam.T)[:, :2], s) if args.same_frame else None
        for col, (v, t, real) in enumerate(meshes):
            centre, scale = ref or frame((v @ cam.T)[:, :2], s)
            panel = render(v, t, real, cam, centre, scale, s, args.edges)
            img[row * s:(row + 1) * s, col * s:(col + 1) * s] = panel
    img[:, s::s] = 225  # thin separators between the columns help comparing them

    tmp = args.out + ".tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(png_bytes(img))
        os.replace(tmp, args.out)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        fail(args.out, e.strerror or e)


if __name__ == "__main__":
    main()
