"""The accuracy harness's tessellations of a surface, each about ``size`` vertices:

- ``regular``: a subdivided icosahedron (sphere, ellipsoid: the sphere's mesh scaled) or a
  uniform grid in the (u, v) domain, every quad split the same way;
- ``random``: uniformly random points, triangulated Delaunay-like (the convex hull of points
  on the sphere; ``scipy.spatial.Delaunay`` in the parameter domain, tiled 3 x 3 across
  periodic seams; the open boundary's points evenly spaced);
- ``jitter0.2``, ``jitter0.4``: the regular mesh with every vertex moved tangentially by a
  uniform random offset within that fraction of an edge (open boundaries stay), same
  connectivity;
- ``graded``: the regular mesh with its sampling varying 3x in size across the surface (a
  warp of the u axis; on the sphere ``p -> (p + e_z / 2) / |p + e_z / 2|``).

Faces are oriented along the implicit function's gradient (outward, or +z). Noise moves each
vertex along the analytic normal by a Gaussian of standard deviation ``level * h`` (``h`` the
clean mesh's mean edge length); the truth stays that of the clean point.
"""

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from surfaces import HEIGHT_HALF_WIDTH as HALF_WIDTH

TESSELLATIONS = ["regular", "random", "jitter0.2", "jitter0.4", "graded"]


def icosphere(level):
    """Unit icosphere: 12 vertices subdivided ``level`` times (10 * 4^level + 2 vertices)."""
    t = (1 + 5**0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    vertices = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(level):
        midpoint = {}

        def middle(a, b):
            key = (min(a, b), max(a, b))
            if key not in midpoint:
                m = vertices[a] + vertices[b]
                vertices.append(m / np.linalg.norm(m))
                midpoint[key] = len(vertices) - 1
            return midpoint[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            new += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = new
    return np.array(vertices), np.array(faces, dtype=np.int64)


def mean_edge_length(v, f):
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return float(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1).mean())


def alignment(surface, v, f):
    """Each face's normal dotted with the implicit function's gradient at its centroid
    (positive: wound along the surface's normal)."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    centroid = v[f].mean(axis=1)
    step = 1e-6
    grad = np.stack([
        (surface.implicit(centroid + d) - surface.implicit(centroid - d)) / (2 * step)
        for d in np.eye(3) * step
    ], axis=1)
    return (n * grad).sum(1)


def flipped(f, which):
    f = f.copy()
    f[which] = f[which][:, [0, 2, 1]]
    return f


def tangential_jitter(points, normals, amount, rng):
    """Each point moved within a disc of radius ``amount`` (per point) in its tangent plane."""
    helper = np.where(np.abs(normals[:, [0]]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(normals, t1)
    angle = rng.uniform(0, 2 * np.pi, len(points))
    radius = amount * np.sqrt(rng.uniform(0, 1, len(points)))
    return points + radius[:, None] * (np.cos(angle)[:, None] * t1 + np.sin(angle)[:, None] * t2)


def disc(count, radius, rng):
    """``count`` offsets uniform in a disc of ``radius``."""
    angle = rng.uniform(0, 2 * np.pi, count)
    r = radius * np.sqrt(rng.uniform(0, 1, count))
    return r[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def signed_area_2d(p, f, periods=(None, None)):
    """Twice the signed areas of triangles ``f`` of (u, v) points, edges taken the short way
    across a periodic seam (``periods``: the domain's length along each periodic axis)."""
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    ab, ac = b - a, c - a
    for axis, period in enumerate(periods):
        if period:
            for d in (ab, ac):
                d[:, axis] = (d[:, axis] + period / 2) % period - period / 2
    return ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]


def unfolded(points, faces, move, orientation, tries=100):
    """``move(points, idx)`` applied to every point, then drawn again for the corners of any
    triangle whose ``orientation`` changed sign (a fold), until none is; corners still folded
    after ``tries`` draws stay where they were."""
    reference = np.sign(orientation(points, faces))
    out = points.copy()
    idx = np.arange(len(points))
    for _ in range(tries):
        out[idx] = move(points, idx)
        folded = np.sign(orientation(out, faces)) != reference
        if not folded.any():
            return out
        idx = np.unique(faces[folded])
    out[idx] = points[idx]
    return out


def sphere_points(tessellation, size, rng):
    """Points on the unit sphere and their triangles."""
    level = max(1, int(round(np.log(max(size - 2, 10) / 10) / np.log(4))))
    if tessellation == "random":
        p = rng.normal(size=(10 * 4**level + 2, 3))
        p /= np.linalg.norm(p, axis=1)[:, None]
        return p, ConvexHull(p).simplices.astype(np.int64)
    v, f = icosphere(level)
    if tessellation.startswith("jitter"):
        h = mean_edge_length(v, f)

        def move(p, idx):
            q = tangential_jitter(p[idx], p[idx], float(tessellation[6:]) * h, rng)
            return q / np.linalg.norm(q, axis=1)[:, None]

        v = unfolded(v, f, move, lambda p, f: (np.cross(p[f[:, 1]] - p[f[:, 0]],
                                                        p[f[:, 2]] - p[f[:, 0]]) * p[f].mean(1)).sum(1))
    elif tessellation == "graded":
        v = v + [0, 0, 0.5]
        v /= np.linalg.norm(v, axis=1)[:, None]
    return v, f


def grid(nu, nv, lu, lv, v_periodic, u_periodic=True):
    """A uniform grid over [0, lu) x [0, lv] (or [0, lv) if ``v_periodic``): points ``(N, 2)``,
    triangles, and which points lie on an open boundary."""
    cu = nu if u_periodic else nu + 1
    cv = nv if v_periodic else nv + 1
    u = np.arange(cu) * lu / nu
    v = np.arange(cv) * lv / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    points = np.column_stack([uu.ravel(), vv.ravel()])
    index = lambda i, j: (i % cu) * cv + (j % cv)  # noqa: E731
    faces = []
    for i in range(nu if u_periodic else nu):
        for j in range(nv):
            a, b, c, d = index(i, j), index(i + 1, j), index(i + 1, j + 1), index(i, j + 1)
            faces += [[a, b, c], [a, c, d]]
    boundary = np.zeros(len(points), bool)
    if not v_periodic:
        boundary |= (points[:, 1] == 0) | (points[:, 1] == v[-1])
    if not u_periodic:
        boundary |= (points[:, 0] == 0) | (points[:, 0] == u[-1])
    return points, np.array(faces, dtype=np.int64), boundary


def periodic_delaunay(points, lu, lv, u_periodic, v_periodic):
    """Delaunay triangles of ``points`` in [0, lu) x [0, lv) with periodic seams: the points
    tiled 3 x 3 (along periodic axes), each triangle kept in the copy whose centroid falls in
    the base cell."""
    n = len(points)
    shifts = [(a * lu, b * lv)
              for a in ((-1, 0, 1) if u_periodic else (0,))
              for b in ((-1, 0, 1) if v_periodic else (0,))]
    tiled = np.concatenate([points + s for s in shifts])
    simplices = Delaunay(tiled).simplices
    centroid = tiled[simplices].mean(axis=1)
    keep = np.ones(len(simplices), bool)
    if u_periodic:
        keep &= (centroid[:, 0] >= 0) & (centroid[:, 0] < lu)
    if v_periodic:
        keep &= (centroid[:, 1] >= 0) & (centroid[:, 1] < lv)
    faces = simplices[keep] % n
    distinct = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces[distinct].astype(np.int64)


def domain_points(tessellation, nu, nv, lu, lv, u_periodic, v_periodic, rng, folds):
    """Points of the (u, v) domain and their triangles (positively wound in the domain) for
    one tessellation; ``folds(points, faces)`` is the orientation a jitter must keep."""
    periods = (lu if u_periodic else None, lv if v_periodic else None)
    if tessellation == "random":
        count = (nu + (0 if u_periodic else 1)) * (nv + (0 if v_periodic else 1))
        interior = rng.uniform([0, 0], [lu, lv], size=(count, 2))
        edges = []
        if not v_periodic:
            u = np.arange(nu) * lu / nu
            edges += [np.column_stack([u, np.zeros(nu)]), np.column_stack([u, np.full(nu, lv)])]
        if not u_periodic:
            v = np.arange(1, nv) * lv / nv
            edges += [np.column_stack([np.zeros(nv - 1), v]),
                      np.column_stack([np.full(nv - 1, lu), v])]
            edges += [np.array([[lu, 0.0], [lu, lv]])]
        points = np.concatenate([interior] + edges)
        faces = periodic_delaunay(points, lu, lv, u_periodic, v_periodic)
        return points, flipped(faces, signed_area_2d(points, faces, periods) < 0)
    points, faces, boundary = grid(nu, nv, lu, lv, v_periodic, u_periodic)
    if tessellation.startswith("jitter"):
        step = min(lu / nu, lv / nv)
        amount = float(tessellation[6:]) * step
        movable = ~boundary
        points = unfolded(points, faces, lambda p, idx: np.where(
            movable[idx, None], p[idx] + disc(len(idx), amount, rng), p[idx]), folds)
    elif tessellation == "graded":
        t = points[:, 0] / lu
        if u_periodic:  # w' = 1 + cos(2 pi t) / 2: spacing 0.5 to 1.5
            t = t + 0.5 * np.sin(2 * np.pi * t) / (2 * np.pi)
        else:  # w = (t + t^2) / 2: w' from 1/2 to 3/2
            t = 0.5 * (t + t**2)
        points = np.column_stack([t * lu, points[:, 1]])
    return points, faces


def tessellate(surface, tessellation, size, rng):
    """The clean mesh ``(V, F)`` of ``surface`` with about ``size`` vertices, wound along the
    surface's normal."""
    s = surface.shape
    if surface.kind == "sphere":
        v, f = sphere_points(tessellation, size, rng)
        v = v * s["scale"]
        if tessellation == "random":  # a hull's facets: each by its own normal
            return v, flipped(f, alignment(surface, v, f) < 0)
    else:
        if surface.kind == "periodic":
            lu, lv = s["lengths"]
            v_periodic = s["v_periodic"]
            nv = max(4, int(round(np.sqrt(size * lv / lu))))
            nu = max(4, int(round(size / nv)))

            def embed(p):
                v = np.mod(p[:, 1], lv) if v_periodic else np.clip(p[:, 1], 0, lv)
                return s["embed"](np.mod(p[:, 0], lu), v)

            u_periodic = True
        else:
            lu = lv = 2 * HALF_WIDTH
            nu = nv = max(4, int(round(np.sqrt(size))) - 1)
            u_periodic = v_periodic = False

            def embed(p):
                x, y = p[:, 0] - HALF_WIDTH, p[:, 1] - HALF_WIDTH
                return np.column_stack([x, y, s["height"](x, y)])

        def folds(points, faces):
            return alignment(surface, embed(points), faces)

        points, f = domain_points(tessellation, nu, nv, lu, lv, u_periodic, v_periodic, rng, folds)
        v = embed(points)
    # The connectivity is consistently wound: turn all of it if most faces face inwards.
    if (alignment(surface, v, f) < 0).mean() > 0.5:
        f = f[:, [0, 2, 1]]
    return v, f


def add_noise(v, normals, h, level, rng):
    """Vertices moved along ``normals`` by a Gaussian of standard deviation ``level * h``."""
    if level == 0:
        return v
    return v + rng.normal(0.0, level * h, size=len(v))[:, None] * normals


def boundary_vertices(f, count):
    """Vertices on an edge that only one face uses."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    unique, uses = np.unique(e, axis=0, return_counts=True)
    out = np.zeros(count, bool)
    out[unique[uses == 1].ravel()] = True
    return out
