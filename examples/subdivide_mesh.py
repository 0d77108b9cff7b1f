#!/usr/bin/env python3
"""Midpoint subdivision of an OBJ mesh: every triangle into four, N times (standard library only).

A large input for the replay benchmark (docs/performance.md, "Time per mesh (replay)"): spot
(5,856 faces) subdivided twice has 93,696 faces, the same input as tests/bench/pipeline_bench.cpp.

    python3 examples/subdivide_mesh.py examples/spot.obj /tmp/spot-93k.obj --times 2

Reads `v` and `f` lines (polygons as fans from their first corner, `v/vt/vn` corners, negative
indices); everything else (texture coordinates, normals, groups) is dropped. The new vertices
are edge midpoints, so the surface is unchanged, only finer.
"""
import argparse
import sys


def read_obj(path):
    vertices, faces = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                vertices.append(tuple(float(x) for x in parts[1:4]))
            elif parts[0] == "f":
                corners = []
                for corner in parts[1:]:
                    i = int(corner.split("/")[0])
                    corners.append(i - 1 if i > 0 else len(vertices) + i)
                if any(c < 0 or c >= len(vertices) for c in corners):
                    raise ValueError(f"{path}:{number}: face index out of range")
                for k in range(1, len(corners) - 1):
                    faces.append((corners[0], corners[k], corners[k + 1]))
    return vertices, faces


def subdivide(vertices, faces):
    vertices = list(vertices)
    midpoint = {}

    def mid(a, b):
        key = (a, b) if a < b else (b, a)
        i = midpoint.get(key)
        if i is None:
            va, vb = vertices[a], vertices[b]
            vertices.append(tuple(0.5 * (x + y) for x, y in zip(va, vb)))
            i = midpoint[key] = len(vertices) - 1
        return i

    out = []
    for a, b, c in faces:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        out += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
    return vertices, out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("input", help="input .obj")
    parser.add_argument("output", help="output .obj")
    parser.add_argument("--times", type=int, default=2, help="subdivision steps (default 2: 16x the faces)")
    args = parser.parse_args()
    if args.times < 0:
        parser.error("--times must be >= 0")
    try:
        vertices, faces = read_obj(args.input)
    except (OSError, ValueError) as e:
        print(f"subdivide_mesh.py: error: {e}", file=sys.stderr)
        return 2
    if not faces:
        print(f"subdivide_mesh.py: error: {args.input}: no faces", file=sys.stderr)
        return 2
    for _ in range(args.times):
        vertices, faces = subdivide(vertices, faces)
    with open(args.output, "w", encoding="utf-8") as f:
        f.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in vertices)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    print(f"{args.output}: {len(faces)} faces, {len(vertices)} vertices", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
