"""The two mesh files the add-on needs: an OBJ it writes, a PLY (ascii or binary) it reads.

Nothing here imports bpy, so it can be tested with plain Python.
"""
import struct

_PLY_TYPES = {
    "char": "b", "int8": "b", "uchar": "B", "uint8": "B",
    "short": "h", "int16": "h", "ushort": "H", "uint16": "H",
    "int": "i", "int32": "i", "uint": "I", "uint32": "I",
    "float": "f", "float32": "f", "double": "d", "float64": "d",
}


def write_obj(path, vertices, faces):
    """vertices: (x, y, z) triples; faces: sequences of 0-based vertex indices, any length."""
    with open(path, "w", encoding="ascii", newline="\n") as f:
        # 9 significant digits keep a float32 coordinate exactly.
        f.writelines("v %.9g %.9g %.9g\n" % (x, y, z) for x, y, z in vertices)
        f.writelines("f %s\n" % " ".join(str(i + 1) for i in face) for face in faces)


class _Property:
    def __init__(self, name, kind, count_kind=None):
        self.name = name
        self.kind = kind  # struct code of the value (of each item for a list)
        self.count_kind = count_kind  # struct code of a list's length, None for a scalar


def _read_header(data):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file")
    body = data.index(b"\n", end) + 1
    fmt = None
    elements = []  # (name, count, [properties])
    for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if words[1] == "list":
                elements[-1][2].append(_Property(words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]]))
            else:
                elements[-1][2].append(_Property(words[2], _PLY_TYPES[words[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ValueError("unknown PLY format %r" % fmt)
    return fmt, elements, body


def _binary_rows(data, offset, count, props, endian):
    """count rows of an element as tuples (a list property as a tuple), and the offset after them."""
    if all(p.count_kind is None for p in props):
        row = struct.Struct(endian + "".join(p.kind for p in props))
        end = offset + row.size * count
        if end > len(data):
            raise ValueError("truncated PLY file")
        return list(row.iter_unpack(data[offset:end])), end
    structs = {}  # compiled once per format: a face list of n indices is one unpack

    def layout(codes):
        if codes not in structs:
            structs[codes] = struct.Struct(endian + codes)
        return structs[codes]

    rows = []
    for _ in range(count):
        values = []
        for p in props:
            if p.count_kind is None:
                s = layout(p.kind)
                values.append(s.unpack_from(data, offset)[0])
            else:
                s = layout(p.count_kind)
                n = s.unpack_from(data, offset)[0]
                offset += s.size
                s = layout(p.kind * n)
                values.append(s.unpack_from(data, offset))
            offset += s.size
        rows.append(values)
    return rows, offset


def _ascii_rows(words, position, count, props):
    rows = []
    for _ in range(count):
        values = []
        for p in props:
            convert = float if p.kind in "fd" else int
            if p.count_kind is None:
                values.append(convert(words[position]))
                position += 1
            else:
                n = int(words[position])
                if position + 1 + n > len(words):
                    raise ValueError("truncated PLY file")
                values.append(tuple(convert(w) for w in words[position + 1:position + 1 + n]))
                position += 1 + n
        rows.append(values)
    return rows, position


def read_ply(path):
    """(vertices, faces, face_colours) of a PLY file: (x, y, z) tuples, tuples of 0-based indices of
    any length, and (r, g, b) in [0, 1] per face when the faces have red/green/blue, else None."""
    with open(path, "rb") as f:
        data = f.read()
    fmt, elements, offset = _read_header(data)
    words = data[offset:].split() if fmt == "ascii" else None
    position = 0 if words is not None else offset
    vertices, faces, colours = [], [], None
    for name, count, props in elements:
        try:
            if words is not None:
                rows, position = _ascii_rows(words, position, count, props)
            else:
                rows, position = _binary_rows(data, position, count, props,
                                              "<" if fmt == "binary_little_endian" else ">")
        except (IndexError, struct.error):
            raise ValueError("truncated PLY file")
        names = [p.name for p in props]
        if name == "vertex":
            x, y, z = names.index("x"), names.index("y"), names.index("z")
            vertices = [(r[x], r[y], r[z]) for r in rows]
        elif name == "face":
            index = names.index("vertex_indices") if "vertex_indices" in names else names.index("vertex_index")
            faces = [tuple(r[index]) for r in rows]
            if all(c in names for c in ("red", "green", "blue")):
                channels = [names.index(c) for c in ("red", "green", "blue")]
                # Colours come as bytes or as fractions of 1.
                scale = 1.0 if props[channels[0]].kind in "fd" else 1.0 / 255.0
                colours = [tuple(r[c] * scale for c in channels) for r in rows]
    for face in faces:
        for i in face:
            if not 0 <= i < len(vertices):
                raise ValueError("face index %d out of range (%d vertices)" % (i, len(vertices)))
    return vertices, faces, colours
