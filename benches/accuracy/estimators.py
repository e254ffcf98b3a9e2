"""The estimators the accuracy harness runs on each mesh, each returning per-vertex ``H``,
``K``, ``k1 >= k2`` (signed, Beltrami's convention: the unit sphere wound outwards has
``H = +1``) and ``e1`` (the direction of ``k1``), NaN where it gives nothing:

- Beltrami's CLI, once per estimator that ``beltrami curvature --help`` offers
  (``--estimator``'s possible values; without the flag, today's ``meyer`` only), at each
  estimator's default radius or at the ``--radius`` values asked for when the flag exists;
- libigl's ``principal_curvature`` (quadric fit over a k-ring, ``radius`` in rings);
- PyMeshLab's ``compute_curvature_principal_directions_per_vertex`` with ``Quadric Fitting``
  and ``Taubin approximation`` (each quantity from its own ``curvcolormethod`` run;
  ``autoclean`` off so the vertex order stays). Without PyMeshLab (``pip install pymeshlab``)
  those rows are left out and the report says so.
"""

import os
import re
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from libigl_baseline import write_obj  # noqa: E402  (the benches' OBJ writer)

QUANTITIES = "mean_curvature,gaussian_curvature,k1,k2,principal_direction_1,vertex_status"


def beltrami_runs(binary, radii):
    """``(name, extra CLI arguments)`` for every estimator the binary offers."""
    text = subprocess.run([binary, "curvature", "--help"], capture_output=True, text=True,
                          check=True).stdout
    flat = " ".join(text.split())
    match = re.search(r"--estimator <[A-Z_]+>.*?\[possible values: ([^\]]+)\]", flat)
    if not match:
        return [("meyer", [])]
    names = [n.strip() for n in match.group(1).split(",")]
    has_radius = "--radius" in flat
    runs = []
    for name in names:
        runs.append((name, ["--estimator", name]))
        if has_radius and name != "meyer":
            for r in radii:
                runs.append((f"{name} r={r:g}", ["--estimator", name, "--radius", f"{r:g}"]))
    return runs


def run_beltrami(binary, args, v, f, scratch):
    mesh = os.path.join(scratch, "mesh.obj")
    out = os.path.join(scratch, "out.npz")
    write_obj(mesh, v, f)
    subprocess.run([binary, "curvature", mesh, "--quantities", QUANTITIES, "-o", out] + args,
                   check=True, capture_output=True)
    with np.load(out) as a:
        return {"H": a["mean_curvature"], "K": a["gaussian_curvature"], "k1": a["k1"],
                "k2": a["k2"], "e1": a["principal_direction_1"]}


def run_igl(v, f, radius):
    import igl

    pd1, pd2, pv1, pv2, _bad = igl.principal_curvature(v, f, radius, True)
    return {"H": 0.5 * (pv1 + pv2), "K": pv1 * pv2, "k1": np.maximum(pv1, pv2),
            "k2": np.minimum(pv1, pv2), "e1": np.where((pv1 >= pv2)[:, None], pd1, pd2)}


def pymeshlab_available():
    try:
        import pymeshlab  # noqa: F401
        return True
    except ImportError:
        return False


MESHLAB_METHODS = {"meshlab quadric": "Quadric Fitting", "meshlab taubin": "Taubin approximation"}


def run_meshlab(method, v, f):
    """PyMeshLab's principal curvatures: ``Mean``, ``Gaussian`` and the two principal values,
    ordered here by signed value. Measured on the analytic surfaces: ``dir1`` goes with the
    ``Min Curvature`` value and ``dir2`` with ``Max Curvature`` (on the ellipsoid ``Min`` is
    the larger of the two), so ``e1`` is ``dir1`` where ``Min >= Max``, else ``dir2`` (this
    pairing takes Taubin's saddle from 89 to 0.4 degrees median). Even so, the quadric fit's
    directions are 80 to 90 degrees off at more than 5 % of the vertices of regular meshes
    whose median is under 1 degree: read its angle columns with that in mind."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f.astype(np.int32)))
    values = {}
    for q in ["Mean Curvature", "Gaussian Curvature", "Max Curvature", "Min Curvature"]:
        ms.apply_filter("compute_curvature_principal_directions_per_vertex", method=method,
                        curvcolormethod=q, autoclean=False)
        values[q] = ms.current_mesh().vertex_scalar_array().astype(float)
    mesh = ms.current_mesh()
    d1, d2 = mesh.vertex_curvature_principal_dir1_matrix(), mesh.vertex_curvature_principal_dir2_matrix()
    a, b = values["Max Curvature"], values["Min Curvature"]
    return {"H": values["Mean Curvature"], "K": values["Gaussian Curvature"],
            "k1": np.maximum(a, b), "k2": np.minimum(a, b),
            "e1": np.where((b >= a)[:, None], d1, d2)}
