"""A third-party read of `POST /v1/operators` (run by tests/service/operators.rs):
scipy.sparse.load_npz reads the `.npz` answer, and it equals libigl's operators on an
irregular mesh with obtuse triangles: `L = -igl.cotmatrix` (libigl's is negative
semi-definite), mixed areas = `igl.massmatrix(..., MASSMATRIX_TYPE_VORONOI)` (libigl's
"Voronoi" is Meyer's mixed area), barycentric = `MASSMATRIX_TYPE_BARYCENTRIC`.

Usage: python3 operators_check.py BASE_URL. Needs numpy, scipy and libigl (pip).
"""

import io
import sys
import urllib.request

import igl
import numpy as np
import scipy.sparse


def height_field(n=9, jitter=0.35, seed=3):
    """A jittered grid over [0, 1]^2 lifted to z = 0.3 sin(3x) cos(2y): many obtuse triangles."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    inner = (uv > 0).all(axis=1) & (uv < 1).all(axis=1)
    uv[inner] += rng.uniform(-jitter, jitter, size=(inner.sum(), 2)) / (n - 1)
    z = 0.3 * np.sin(3 * uv[:, 0]) * np.cos(2 * uv[:, 1])
    vertices = np.column_stack([uv, z])
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            faces += [[a, b, c], [a, c, d]]
    return vertices, np.array(faces, dtype=np.int64)


def obj_text(vertices, faces):
    lines = ["v %r %r %r" % tuple(p) for p in vertices.tolist()]
    lines += ["f %d %d %d" % tuple(f) for f in (faces + 1).tolist()]
    return ("\n".join(lines) + "\n").encode()


def post_npz(base, query, body):
    request = urllib.request.Request(
        base + "/v1/operators" + query,
        data=body,
        headers={"Content-Type": "model/obj", "Accept": "application/x-npz"},
        method="POST",
    )
    with urllib.request.urlopen(request, timeout=60) as response:
        assert response.headers["Content-Type"] == "application/x-npz"
        return response.read()


def main():
    base = sys.argv[1]
    vertices, faces = height_field()
    body = obj_text(vertices, faces)
    n = len(vertices)

    raw = post_npz(base, "?matrix=laplacian", body)
    stiffness = scipy.sparse.load_npz(io.BytesIO(raw))
    assert stiffness.format == "csr", stiffness.format
    assert stiffness.shape == (n, n), stiffness.shape
    with np.load(io.BytesIO(raw)) as arrays:
        assert arrays["format"].item() == b"csr"
        assert arrays["indices"].dtype == np.int32 and arrays["indptr"].dtype == np.int32
        assert (arrays["vertex_map"] == np.arange(n)).all(), "nothing to weld"
    libigl = -igl.cotmatrix(vertices, faces)
    difference = abs(stiffness - libigl).max()
    scale = abs(libigl).max()
    assert difference <= 1e-12 * scale, f"L vs -igl.cotmatrix: {difference} (scale {scale})"
    assert abs(stiffness - stiffness.T).max() == 0.0, "L = L^T exactly"
    assert np.abs(stiffness @ np.ones(n)).max() <= 1e-12 * scale, "L 1 = 0"

    for area, kind in [
        ("mixed", igl.MASSMATRIX_TYPE_VORONOI),
        ("barycentric", igl.MASSMATRIX_TYPE_BARYCENTRIC),
    ]:
        mass = scipy.sparse.load_npz(io.BytesIO(post_npz(base, f"?matrix=mass&area={area}", body)))
        expected = igl.massmatrix(vertices, faces, kind).diagonal()
        got = mass.diagonal()
        assert mass.nnz == n, f"{area}: diagonal"
        error = np.abs(got - expected).max()
        assert error <= 1e-14 * expected.max(), f"{area} vs igl.massmatrix: {error}"
        print(f"{area}: total {got.sum():.12f}")
    print(f"L: {stiffness.nnz} entries, max |L + igl.cotmatrix| = {difference:.3e}")
    print("operators: scipy load_npz and libigl agree")


if __name__ == "__main__":
    main()
