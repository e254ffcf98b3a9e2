"""The benchmark scripts' tiny OBJ reader (``benches/smooth_quality.py`` and
``docs/render_curvature_plot.py`` import it): ``v`` and ``f`` lines only, polygons fanned
into triangles, ``v/vt/vn`` tokens and negative (relative) indices understood."""

import numpy as np


def read_obj(path):
    """Positions (V x 3, float64) in ``v``-line order and triangles (F x 3, int64, 0-based),
    each polygon fanned from its first corner."""
    vertices, faces = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                vertices.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                idx = []
                for token in parts[1:]:
                    i = int(token.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(vertices) + i)
                for k in range(1, len(idx) - 1):
                    faces.append([idx[0], idx[k], idx[k + 1]])
    return np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64)
