"""The accuracy harness's surfaces with known curvature and their analytic truth.

Every surface is the zero set of an implicit function ``F`` whose gradient points along the
mesh's normal (outward on closed surfaces, +z on the height fields). The truth at a point on
the surface comes from ``F``'s gradient ``g`` and Hessian ``Hs`` (central differences, step
1e-4, accurate to about 1e-7 relative): the shape operator in a tangent basis ``T`` is
``T^T Hs T / |g|``, its eigenvalues ``k1 >= k2`` (signed, Beltrami's convention: positive
where the surface bends away from its normal, so the unit sphere has ``H = +1``), ``e1`` the
eigenvector of ``k1``, ``H = (k1 + k2) / 2``, ``K = k1 k2``.
"""

import numpy as np


class Surface:
    """A named implicit surface with a parametrisation the tessellations use.

    ``kind`` is ``"sphere"`` (triangulated from points on the unit sphere, then ``scale``d),
    ``"periodic"`` (a (u, v) domain periodic in u and, where ``v_periodic``, in v) or
    ``"height"`` (z = f(x, y) over a square)."""

    def __init__(self, name, implicit, kind, **shape):
        self.name = name
        self.implicit = implicit
        self.kind = kind
        self.shape = shape

    def truth(self, points):
        """``H, K, k1, k2`` (each ``(N,)``), ``e1`` and ``n`` (``(N, 3)``) at points on the
        surface."""
        g, hs = derivatives(self.implicit, points)
        norm = np.linalg.norm(g, axis=1)
        n = g / norm[:, None]
        t1, t2 = tangent_basis(n)
        basis = np.stack([t1, t2], axis=2)  # N x 3 x 2
        b = np.einsum("nia,nij,njb->nab", basis, hs, basis) / norm[:, None, None]
        b = 0.5 * (b + np.transpose(b, (0, 2, 1)))
        values, vectors = np.linalg.eigh(b)  # ascending
        k2, k1 = values[:, 0], values[:, 1]
        e1 = np.einsum("nia,na->ni", basis, vectors[:, :, 1])
        return {"H": 0.5 * (k1 + k2), "K": k1 * k2, "k1": k1, "k2": k2, "e1": e1, "n": n}


def derivatives(f, x, step=1e-4):
    """Gradient (N x 3) and Hessian (N x 3 x 3) of ``f`` at ``x`` by central differences."""
    n = x.shape[0]
    g = np.zeros((n, 3))
    hs = np.zeros((n, 3, 3))
    eye = np.eye(3) * step
    f0 = f(x)
    for i in range(3):
        fp, fm = f(x + eye[i]), f(x - eye[i])
        g[:, i] = (fp - fm) / (2 * step)
        hs[:, i, i] = (fp - 2 * f0 + fm) / step**2
        for j in range(i + 1, 3):
            d = (
                f(x + eye[i] + eye[j])
                - f(x + eye[i] - eye[j])
                - f(x - eye[i] + eye[j])
                + f(x - eye[i] - eye[j])
            ) / (4 * step**2)
            hs[:, i, j] = hs[:, j, i] = d
    return g, hs


def tangent_basis(n):
    """Two unit tangents ``t1, t2`` with ``(t1, t2, n)`` right-handed."""
    helper = np.where(np.abs(n[:, [0]]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(n, t1)


SPHERE_RADIUS = 1.0
ELLIPSOID_AXES = np.array([1.0, 0.75, 0.5])
TORUS_R, TORUS_r = 1.0, 0.4
CYLINDER_RADIUS, CYLINDER_HALF_LENGTH = 0.5, 1.0
HEIGHT_HALF_WIDTH = 0.8


def torus_implicit(p):
    rho = np.hypot(p[:, 0], p[:, 1])
    return (rho - TORUS_R) ** 2 + p[:, 2] ** 2 - TORUS_r**2


SURFACES = [
    Surface("sphere", lambda p: (p**2).sum(1) - SPHERE_RADIUS**2, "sphere",
            scale=np.full(3, SPHERE_RADIUS)),
    Surface("ellipsoid", lambda p: ((p / ELLIPSOID_AXES) ** 2).sum(1) - 1, "sphere",
            scale=ELLIPSOID_AXES),
    Surface("torus", torus_implicit, "periodic",
            # (u, v) -> point, the domain's lengths (2 pi R, 2 pi r) and periodicity.
            lengths=(2 * np.pi * TORUS_R, 2 * np.pi * TORUS_r), v_periodic=True,
            embed=lambda u, v: np.column_stack([
                (TORUS_R + TORUS_r * np.cos(v / TORUS_r)) * np.cos(u / TORUS_R),
                (TORUS_R + TORUS_r * np.cos(v / TORUS_r)) * np.sin(u / TORUS_R),
                TORUS_r * np.sin(v / TORUS_r)])),
    Surface("cylinder", lambda p: p[:, 0] ** 2 + p[:, 1] ** 2 - CYLINDER_RADIUS**2, "periodic",
            lengths=(2 * np.pi * CYLINDER_RADIUS, 2 * CYLINDER_HALF_LENGTH), v_periodic=False,
            embed=lambda u, v: np.column_stack([
                CYLINDER_RADIUS * np.cos(u / CYLINDER_RADIUS),
                CYLINDER_RADIUS * np.sin(u / CYLINDER_RADIUS),
                v - CYLINDER_HALF_LENGTH])),
    Surface("saddle", lambda p: p[:, 2] - 0.5 * (p[:, 0] ** 2 - p[:, 1] ** 2), "height",
            height=lambda x, y: 0.5 * (x**2 - y**2)),
    Surface("paraboloid", lambda p: p[:, 2] - 0.5 * (p[:, 0] ** 2 + p[:, 1] ** 2), "height",
            height=lambda x, y: 0.5 * (x**2 + y**2)),
]


def by_name(names):
    """The surfaces named (comma-separated), in the order given."""
    table = {s.name: s for s in SURFACES}
    return [table[n] for n in names.split(",")]
