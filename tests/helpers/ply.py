"""A PLY reader written from the format's description (Greg Turk's PLY spec, as Paul Bourke's page
gives it), independent of pastel's writer: a header of ``element`` and ``property`` lines, then the
elements' rows in ascii, binary_little_endian or binary_big_endian. List properties are not read
(3DGS files have none)."""

from pathlib import Path

import numpy as np

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_ply(path: Path) -> tuple[dict[str, np.ndarray], list[str]]:
    """({element name: structured array}, the header's lines)."""
    raw = Path(path).read_bytes()
    end = raw.index(b"end_header") + len(b"end_header")
    end += 2 if raw[end:end + 2] == b"\r\n" else 1
    header = raw[:end].decode("ascii").splitlines()
    assert header[0] == "ply", header[0]
    elements: list[tuple[str, int, list[tuple[str, str]]]] = []
    fmt = None
    for line in header[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info", "end_header"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            assert words[1] != "list", "list properties are not read here"
            elements[-1][2].append((words[2], _TYPES[words[1]]))
    order = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": "<"}[fmt]
    out, at = {}, end
    text_rows = raw[end:].decode("ascii").split("\n") if fmt == "ascii" else None
    for name, count, props in elements:
        dtype = np.dtype([(p, order + t) for p, t in props])
        if fmt == "ascii":
            rows, text_rows = text_rows[:count], text_rows[count:]
            out[name] = np.array([tuple(float(v) for v in r.split()) for r in rows], dtype)
        else:
            out[name] = np.frombuffer(raw, dtype, count, at)
            at += count * dtype.itemsize
    if fmt != "ascii":
        assert at == len(raw), f"{len(raw) - at} bytes after the last element"
    return out, header
