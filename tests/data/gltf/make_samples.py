#!/usr/bin/env python3
"""Writes the glTF samples of tests/data/gltf/ (README.md there lists what each one covers).

  python3 tests/data/gltf/make_samples.py

Made for this project from nothing but the cube below and the boat of tests/fuzz/drc/ (Draco).
"""
import base64
import json
import math
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent
DRACO = HERE.parent.parent / "fuzz" / "drc" / "boat_edgebreaker.drc"
# What decoding DRACO gives (80 points, 156 faces, positions as its attribute 0), for the accessors.
BOAT_POINTS, BOAT_MIN, BOAT_MAX = 80, [-7.7862, -4.60111, -14.2949], [6.86541, 3.74546, 8.79351]

FLOAT, UBYTE, USHORT, UINT, BYTE, SHORT = 5126, 5121, 5123, 5125, 5120, 5122
FORMAT = {FLOAT: "f", UBYTE: "B", USHORT: "H", UINT: "I", BYTE: "b", SHORT: "h"}
ARRAY, ELEMENTS = 34962, 34963

CUBE_VERTICES = [(x, y, z) for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)]
# 12 outward-facing triangles over the corners above (index = 4x + 2y + z).
CUBE_TRIANGLES = [
    (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
    (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
]


class Builder:
    """One glTF document and its single buffer."""

    def __init__(self):
        self.doc = {"asset": {"version": "2.0", "generator": "meshmosaic tests/data/gltf/make_samples.py"},
                    "buffers": [], "bufferViews": [], "accessors": [], "meshes": [], "nodes": [], "scenes": []}
        self.data = bytearray()

    def view(self, payload, target=None, stride=None):
        while len(self.data) % 4:
            self.data.append(0)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)}
        if target:
            view["target"] = target
        if stride:
            view["byteStride"] = stride
        self.data += payload
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, values, ctype, kind, target=None, normalized=False, minmax=False):
        width = {"SCALAR": 1, "VEC3": 3}[kind]
        flat = [c for v in values for c in (v if width > 1 else (v,))]
        payload = struct.pack("<%d%s" % (len(flat), FORMAT[ctype]), *flat)
        acc = {"bufferView": self.view(payload, target), "componentType": ctype, "count": len(values), "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = [min(v[a] for v in values) for a in range(3)]
            acc["max"] = [max(v[a] for v in values) for a in range(3)]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, primitives):
        self.doc["meshes"].append({"primitives": primitives})
        return len(self.doc["meshes"]) - 1

    def node(self, **fields):
        self.doc["nodes"].append(fields)
        return len(self.doc["nodes"]) - 1

    def cube_mesh(self):
        pos = self.accessor(CUBE_VERTICES, FLOAT, "VEC3", ARRAY, minmax=True)
        idx = self.accessor([i for t in CUBE_TRIANGLES for i in t], USHORT, "SCALAR", ELEMENTS)
        return self.mesh([{"attributes": {"POSITION": pos}, "indices": idx}])

    def finish(self, uri=None):
        while len(self.data) % 4:
            self.data.append(0)
        buffer = {"byteLength": len(self.data)}
        if uri:
            buffer["uri"] = uri
        self.doc["buffers"] = [buffer]
        return json.dumps(self.doc, separators=(",", ":")).encode()

    def write_glb(self, name):
        text = self.finish()
        text += b" " * (-len(text) % 4)
        chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
        chunks += struct.pack("<II", len(self.data), 0x004E4942) + bytes(self.data)
        (HERE / name).write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)

    def write_gltf(self, name, external=None):
        if external:
            (HERE / external).write_bytes(bytes(self.data))
            text = self.finish(external)
        else:
            text = self.finish("data:application/octet-stream;base64," + base64.b64encode(bytes(self.data)).decode())
        (HERE / name).write_bytes(text)


def cube():
    b = Builder()
    b.node(mesh=b.cube_mesh())
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    return b


def modes():
    """Strips, fans, unindexed triangles and the primitives that are skipped (points, lines)."""
    b = Builder()
    strip = [(x * 0.5, y, 0.0) for x in range(4) for y in (1.0, 0.0)]  # 8 vertices, 6 triangles
    fan = [(0.0, 0.0, 1.0)] + [(math.cos(a * math.pi / 3), math.sin(a * math.pi / 3), 1.0) for a in range(7)]
    soup = [(0.0, 0.0, 2.0), (1.0, 0.0, 2.0), (0.0, 1.0, 2.0), (1.0, 0.0, 2.0), (1.0, 1.0, 2.0), (0.0, 1.0, 2.0)]
    p_strip = b.accessor(strip, FLOAT, "VEC3", ARRAY, minmax=True)
    p_fan = b.accessor(fan, FLOAT, "VEC3", ARRAY, minmax=True)
    i_fan = b.accessor(list(range(8)), UBYTE, "SCALAR", ELEMENTS)  # 6 triangles around vertex 0
    p_soup = b.accessor(soup, FLOAT, "VEC3", ARRAY, minmax=True)
    mesh = b.mesh([
        {"attributes": {"POSITION": p_strip}, "mode": 5},
        {"attributes": {"POSITION": p_fan}, "indices": i_fan, "mode": 6},
        {"attributes": {"POSITION": p_soup}},  # mode 4 by default, no indices: 2 triangles
        {"attributes": {"POSITION": p_soup}, "mode": 0},
        {"attributes": {"POSITION": p_strip}, "mode": 1},
    ])
    b.node(mesh=mesh)
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    return b


def hierarchy():
    """TRS and matrix transforms through three levels, a mirrored instance and a scene not shown."""
    b = Builder()
    m = b.cube_mesh()
    half = math.sqrt(0.5)
    leaf = b.node(mesh=m, matrix=[2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 5, 0, 0, 1])
    mirrored = b.node(mesh=m, scale=[-1, 1, 1], translation=[-3, 0, 0])
    middle = b.node(children=[leaf], rotation=[0, 0, half, half])
    root = b.node(children=[middle, mirrored], translation=[0, 0, 10], mesh=m)
    hidden = b.node(mesh=m, translation=[100, 0, 0])
    b.doc["scenes"] = [{"nodes": [root]}, {"nodes": [hidden]}]
    b.doc["scene"] = 0
    return b


def quantized():
    """KHR_mesh_quantization: normalized shorts scaled by the node, plain unsigned bytes, uint32 indices."""
    b = Builder()
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    # Vertex attributes need 4-byte aligned strides: short and byte VEC3 are padded to 8 and 4.
    shorts = b.view(b"".join(struct.pack("<3h2x", *(int(c * 32767) for c in v)) for v in CUBE_VERTICES), ARRAY, 8)
    ubytes = b.view(b"".join(struct.pack("<3Bx", *(int(c * 4) for c in v)) for v in CUBE_VERTICES), ARRAY, 4)
    b.doc["accessors"] += [
        {"bufferView": shorts, "componentType": SHORT, "normalized": True, "count": 8, "type": "VEC3",
         "min": [0, 0, 0], "max": [32767, 32767, 32767]},  # bounds of the stored integers
        {"bufferView": ubytes, "componentType": UBYTE, "count": 8, "type": "VEC3", "min": [0, 0, 0], "max": [4, 4, 4]},
    ]
    idx = b.accessor([i for t in CUBE_TRIANGLES for i in t], UINT, "SCALAR", ELEMENTS)
    m = b.mesh([{"attributes": {"POSITION": 0}, "indices": idx}, {"attributes": {"POSITION": 1}, "indices": idx}])
    b.node(mesh=m, scale=[3, 3, 3])
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    return b


def sparse():
    """Sparse accessors: two cube corners moved, and a triangle given only by sparse values."""
    b = Builder()
    m = b.cube_mesh()
    pos = b.doc["meshes"][m]["primitives"][0]["attributes"]["POSITION"]
    moved = {6: (1.0, 1.5, 0.0), 7: (1.0, 1.5, 1.5)}
    b.doc["accessors"][pos]["sparse"] = {
        "count": 2,
        "indices": {"bufferView": b.view(struct.pack("<2H", *moved)), "componentType": USHORT},
        "values": {"bufferView": b.view(struct.pack("<6f", *[c for v in moved.values() for c in v]))},
    }
    b.doc["accessors"][pos]["max"] = [1.0, 1.5, 1.5]
    triangle = [(0.0, 0.0, 3.0), (1.0, 0.0, 3.0), (0.0, 1.0, 3.0)]
    b.doc["accessors"].append({
        "componentType": FLOAT, "count": 3, "type": "VEC3", "min": [0, 0, 3], "max": [1, 1, 3],
        "sparse": {"count": 3,
                   "indices": {"bufferView": b.view(struct.pack("<3B", 0, 1, 2)), "componentType": UBYTE},
                   "values": {"bufferView": b.view(struct.pack("<9f", *[c for v in triangle for c in v]))}}})
    b.doc["meshes"][m]["primitives"].append({"attributes": {"POSITION": len(b.doc["accessors"]) - 1}})
    b.node(mesh=m)
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    return b


def draco():
    """KHR_draco_mesh_compression: the boat of tests/fuzz/drc/ (156 triangles) in a buffer view."""
    b = Builder()
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    view = b.view(DRACO.read_bytes())
    # The accessors a Draco primitive names have no buffer view: they say what decoding gives.
    b.doc["accessors"] = [
        {"componentType": FLOAT, "count": BOAT_POINTS, "type": "VEC3", "min": BOAT_MIN, "max": BOAT_MAX},
        {"componentType": UINT, "count": 3 * 156, "type": "SCALAR"},
    ]
    b.mesh([{"attributes": {"POSITION": 0}, "indices": 1,
             "extensions": {"KHR_draco_mesh_compression": {"bufferView": view, "attributes": {"POSITION": 0}}}}])
    b.node(mesh=0)
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    return b


if __name__ == "__main__":
    cube().write_glb("cube.glb")
    cube().write_gltf("cube-external.gltf", external="cube-external.bin")
    modes().write_gltf("modes.gltf")
    hierarchy().write_glb("hierarchy.glb")
    quantized().write_glb("quantized.glb")
    sparse().write_glb("sparse.glb")
    draco().write_glb("draco.glb")
