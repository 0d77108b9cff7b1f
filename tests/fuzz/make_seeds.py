#!/usr/bin/env python3
"""Writes the seed corpora of the text and binary readers (tests/fuzz/<target>/). The .drc seeds
come from the Draco encoder and the .mmw seed from `meshmosaic-weights random` (docs/fuzzing.md);
the token seeds are cut from tests/data/golden."""
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data")


def put(target, name, data):
    os.makedirs(os.path.join(HERE, target), exist_ok=True)
    with open(os.path.join(HERE, target, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


TET_V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]

# OBJ: a tetrahedron, polygons with slash forms, negative indices, groups and comments.
put("obj", "tet.obj", "".join(f"v {x} {y} {z}\n" for x, y, z in TET_V) +
    "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in TET_F))
put("obj", "forms.obj", "# quads\no thing\ng a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
    "usemtl m\ns off\nf 1/1/1 2/1/1 3/1/1 4/1/1\ng b\nv 0.5 0.5 1e-3\nf -1 -4 -5\nf 3//1 4//1 5//1\nl 1 2\n")
with open(os.path.join(DATA, "boat.obj"), "rb") as f:
    put("obj", "boat.obj", f.read())

# PLY: ascii with face colours, binary both byte orders with extra elements and properties.
ascii_ply = ("ply\nformat ascii 1.0\ncomment seed\nelement vertex 4\nproperty float x\nproperty float y\n"
             "property float z\nelement face 4\nproperty list uchar int vertex_indices\nproperty uchar red\n"
             "property uchar green\nproperty uchar blue\nend_header\n" +
             "".join(f"{x} {y} {z}\n" for x, y, z in TET_V) +
             "".join(f"3 {a} {b} {c} 200 10 {a * 50}\n" for a, b, c in TET_F))
put("ply", "ascii_colours.ply", ascii_ply)
for order, fmt in (("<", "binary_little_endian"), (">", "binary_big_endian")):
    header = (f"ply\nformat {fmt} 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
              "property double z\nproperty uchar flags\nelement edge 1\nproperty int a\nproperty int b\n"
              "element face 4\nproperty list uchar uint vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack(order + "dddB", x, y, z, 1) for x, y, z in TET_V)
    body += struct.pack(order + "ii", 0, 1)
    body += b"".join(struct.pack(order + "BIII", 3, a, b, c) for a, b, c in TET_F)
    put("ply", f"{fmt}.ply", header + body)
quad_header = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
               "property float z\nelement face 1\nproperty list uchar int vertex_index\nend_header\n").encode()
put("ply", "quad.ply", quad_header + b"".join(struct.pack("<fff", *v) for v in TET_V) +
    struct.pack("<Biiii", 4, 0, 1, 2, 3))

# OFF: counts on their own line and on the header line, colours after faces, comments.
put("off", "tet.off", "OFF\n# seed\n4 4 6\n" + "".join(f"{x} {y} {z}\n" for x, y, z in TET_V) +
    "".join(f"3 {a} {b} {c}\n" for a, b, c in TET_F))
put("off", "quad.off", "COFF 4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0 255\n")

# STL: ascii and binary.
facets = [tuple(TET_V[i] for i in f) for f in TET_F]
put("stl", "tet_ascii.stl", "solid tet\n" + "".join(
    "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in tri) +
    "endloop\nendfacet\n" for tri in facets) + "endsolid tet\n")
put("stl", "tet_binary.stl", b"seed".ljust(80, b" ") + struct.pack("<I", len(facets)) + b"".join(
    struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *v) for v in tri) + b"\0\0" for tri in facets))

# Labels: one per face of the fuzz target's 8-face mesh.
put("labels", "eight.txt", "".join(f"{f % 3}\n" for f in range(8)))
put("labels", "blank_lines.txt", "0\n\n  1 \n\t2\r\n0\n0\n1\n1\n2\n")

# Tokens: the head of a golden stream (BOS, a few fans) and a short stream with EOS.
with open(os.path.join(DATA, "golden", "boat.tokens"), "rb") as f:
    words = f.read().split()
put("tokens", "boat_head.tokens", b" ".join(words[:200]) + b"\n")
put("tokens", "boat.tokens", b" ".join(words) + b"\n")
