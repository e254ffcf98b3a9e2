#!/usr/bin/env python3
"""Renders docs/curvature.png: the signed mean curvature of a real mesh, computed by Beltrami.

    python3 docs/render_curvature_plot.py MESH.obj BELTRAMI [-o docs/curvature.png]

MESH.obj is any OBJ file (the picture in the README is spot.obj, Keenan Crane's cow, from the
common-3d-test-models collection); BELTRAMI is a `beltrami` binary
(`cargo build --release` gives target/release/beltrami). The script runs
`beltrami curvature MESH.obj -o TMP.npz --quantities mean_curvature`, reads the OBJ's
positions and faces with benches/obj_read.py (a tiny reader: `v` and `f` lines, polygons
fanned, `v/vt/vn` and negative indices), and draws the faces coloured by the mean of their
vertices' H on a diverging colour map symmetric about 0, clipped at the 2nd and 98th
percentiles of |H|'s defined values, with a little Lambert shading so that the shape reads.
Needs numpy and matplotlib (`pip install numpy matplotlib`).
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import cm, colors  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

# The OBJ reader is the benchmarks' own (benches/obj_read.py).
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "benches"))
from obj_read import read_obj  # noqa: E402


def mean_curvature(mesh, binary):
    """Beltrami's per-vertex signed mean curvature (NaN where undefined), in input order."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "curvature.npz")
        subprocess.run(
            [binary, "curvature", mesh, "-o", out, "--quantities", "mean_curvature"],
            check=True,
        )
        with np.load(out) as data:
            return np.array(data["mean_curvature"], dtype=float)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mesh", help="an OBJ mesh")
    parser.add_argument("binary", help="the beltrami executable")
    parser.add_argument("-o", "--output", default=os.path.join(os.path.dirname(__file__), "curvature.png"))
    parser.add_argument("--elev", type=float, default=12.0, help="view elevation, degrees")
    parser.add_argument("--azim", type=float, default=60.0, help="view azimuth, degrees")
    parser.add_argument("--zoom", type=float, default=1.25, help="camera zoom")
    parser.add_argument("--y-up", action=argparse.BooleanOptionalAction, default=True,
                        help="the mesh's up axis is +y (OBJ habit); --no-y-up for +z")
    args = parser.parse_args()

    positions, faces = read_obj(args.mesh)
    h = mean_curvature(args.mesh, args.binary)
    if len(h) != len(positions):
        sys.exit(f"{len(h)} curvature values for {len(positions)} vertices")

    defined = h[np.isfinite(h)]
    lo, hi = np.percentile(defined, [2, 98])
    limit = max(abs(lo), abs(hi))
    norm = colors.Normalize(vmin=-limit, vmax=limit)
    cmap = plt.get_cmap("RdBu_r")

    # Plot coordinates: matplotlib's z is up.
    p = positions[:, [0, 2, 1]] * [1, -1, 1] if args.y_up else positions
    tris = p[faces]
    face_h = np.nanmean(np.where(np.isfinite(h[faces]), h[faces], np.nan), axis=1)
    rgba = cmap(norm(np.nan_to_num(face_h, nan=0.0)))
    rgba[~np.isfinite(face_h)] = (0.6, 0.6, 0.6, 1.0)

    # Lambert shading from a light over the viewer's left shoulder.
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    e, a = np.radians(args.elev + 25), np.radians(args.azim - 30)
    light = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    shade = 0.55 + 0.45 * np.abs(n @ light)
    rgba[:, :3] *= shade[:, None]

    fig = plt.figure(figsize=(8, 6), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(tris, facecolors=rgba, edgecolors=rgba, linewidths=0.3))
    mins, maxs = p.min(axis=0), p.max(axis=0)
    for setter, lo_, hi_ in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mins, maxs):
        setter(lo_, hi_)
    ax.set_box_aspect(maxs - mins, zoom=args.zoom)
    ax.view_init(elev=args.elev, azim=args.azim)
    ax.set_axis_off()

    mappable = cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(mappable, ax=ax, shrink=0.7, pad=0.02, extend="both")
    bar.set_label("mean curvature H (1 / length, mesh units)")
    name = os.path.basename(args.mesh)
    ax.set_title(
        f"{name}: signed mean curvature, {len(positions):,} vertices, {len(faces):,} faces\n"
        f"(beltrami curvature; colours clipped at the 2nd-98th percentile, |H| <= {limit:.3g})",
        fontsize=10,
    )
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.92)
    fig.savefig(args.output, dpi=100)
    print(f"wrote {args.output}: H in [{defined.min():.4g}, {defined.max():.4g}], "
          f"2-98 % [{lo:.4g}, {hi:.4g}], {np.count_nonzero(~np.isfinite(h))} undefined")


if __name__ == "__main__":
    main()
