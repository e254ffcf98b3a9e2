"""Checks a smoothed PLY against its input with plyfile (a reader independent of Beltrami).

    python3 tests/cli/ply_check.py INPUT.ply SMOOTHED.ply SMOOTHED.json

SMOOTHED.ply is `beltrami smooth INPUT.ply -o SMOOTHED.ply`, SMOOTHED.json the same smoothing
written as a JSON mesh. Asserts that the encoding, comments, obj_info, elements, properties
and their types are kept, that every property but x, y, z, nx, ny, nz holds what it held, that
x, y, z are the smoothed positions in their declared type, and that nx, ny, nz are unit
vectors. Prints `ok` and the number of vertices checked.
"""

import json
import sys

import numpy as np
from plyfile import PlyData

REWRITTEN = {"x", "y", "z", "nx", "ny", "nz"}


def main(input_path, smoothed_path, json_path):
    before = PlyData.read(input_path)
    after = PlyData.read(smoothed_path)
    assert after.text == before.text, "encoding (ascii or binary)"
    assert after.byte_order == before.byte_order, "byte order"
    assert after.comments == before.comments, (after.comments, before.comments)
    assert after.obj_info == before.obj_info, (after.obj_info, before.obj_info)
    names = [e.name for e in before.elements]
    assert [e.name for e in after.elements] == names, "elements and their order"
    for b, a in zip(before.elements, after.elements):
        assert a.count == b.count, b.name
        assert [p.name for p in a.properties] == [p.name for p in b.properties], b.name
        assert a.data.dtype == b.data.dtype, (b.name, a.data.dtype, b.data.dtype)
        for p in b.properties:
            if b.name == "vertex" and p.name in REWRITTEN:
                continue
            for u, v in zip(a[p.name], b[p.name]):
                assert np.array_equal(u, v), (b.name, p.name)
    vertex = after["vertex"]
    smoothed = np.array(json.load(open(json_path))["vertices"], dtype=np.float64)
    for axis, name in enumerate("xyz"):
        declared = vertex.data.dtype[name]
        expected = smoothed[:, axis].astype(declared)
        assert np.array_equal(vertex[name], expected), name
        assert not np.array_equal(vertex[name], before["vertex"][name]), f"{name} moved"
    if "nx" in vertex.data.dtype.names:
        n = np.stack([vertex["nx"], vertex["ny"], vertex["nz"]], axis=1).astype(np.float64)
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6), "unit normals"
    print("ok", vertex.count)


if __name__ == "__main__":
    main(*sys.argv[1:4])
