#!/usr/bin/env python3
"""Curvature accuracy harness (a benchmark, not a test): Beltrami's estimators next to
libigl's and PyMeshLab's on the same meshes in the same run.

Crosses the surfaces of ``surfaces.py`` (sphere, ellipsoid, torus, cylinder, saddle,
paraboloid) with the tessellations of ``meshes.py`` (regular, random Delaunay-like, jittered by
0.2 and 0.4 of an edge, graded 3x) and noise along the normals (0, 1 % and 5 % of the mean edge
length ``h``), runs every estimator on each mesh and reports per estimator the median, 95th
percentile and maximum of these errors over the vertices pooled per group of rows:

- ``H``, ``k1``, ``k2``: ``|x - x*| / kappa_rms``, ``kappa_rms = sqrt((k1*^2 + k2*^2) / 2)`` at
  the vertex (docs/accuracy.md's height-field rule; well defined where ``H* = 0``);
- ``K``: ``|K - K*| / |K*|`` where ``K*`` never vanishes (sphere, ellipsoid, saddle,
  paraboloid), ``/ max |K*|`` over the mesh on the torus (docs/accuracy.md's torus rule),
  ``/ kappa_rms^2`` on the cylinder (``K* = 0``);
- direction: the angle in degrees (0 to 90) between the estimated ``e1``, projected on the true
  tangent plane, and ``e1*``, where ``|k1* - k2*| >= 0.1 kappa_rms`` (never on the sphere).

Boundary vertices are excluded, and so are vertices within ``--boundary-band`` (default 2)
mean edge lengths of the boundary, where every neighbourhood estimator is one-sided (the
open surfaces: cylinder, saddle, paraboloid). Values an estimator leaves undefined (NaN) are
excluded and counted (``undefined``).

Usage: ``python3 benches/accuracy/run.py [--quick] [--out DIR]`` (``--quick``: about 600 to
1,500 vertices a mesh, a couple of minutes on 2 cores; the default about 10,000). Writes
``DIR/accuracy.md`` (the summary tables, as in docs/accuracy.md, and one row per mesh and
estimator) and ``DIR/accuracy.json``, and prints the summary.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

import estimators  # noqa: E402
from meshes import TESSELLATIONS, add_noise, boundary_vertices, mean_edge_length, tessellate  # noqa: E402
from surfaces import SURFACES, by_name  # noqa: E402

K_SCALE = {"torus": "max", "cylinder": "rms2"}
QUANTITIES = ["H", "K", "k1", "k2", "angle"]


def errors(surface, truth, estimate, keep):
    """Per-vertex errors (NaN where undefined or excluded) of one estimate."""
    rms = np.sqrt(0.5 * (truth["k1"] ** 2 + truth["k2"] ** 2))
    out = {}
    for q in ["H", "k1", "k2"]:
        out[q] = np.abs(estimate[q] - truth[q]) / rms
    scale = {"max": np.full_like(rms, np.abs(truth["K"]).max()), "rms2": rms**2}.get(
        K_SCALE.get(surface.name), np.abs(truth["K"]))
    out["K"] = np.abs(estimate["K"] - truth["K"]) / scale
    n = truth["n"]
    e = estimate["e1"] - (estimate["e1"] * n).sum(1)[:, None] * n
    e = e / np.linalg.norm(e, axis=1)[:, None]
    cos = np.abs((e * truth["e1"]).sum(1)).clip(0, 1)
    angle = np.degrees(np.arccos(cos))
    directional = np.abs(truth["k1"] - truth["k2"]) >= 0.1 * rms
    out["angle"] = np.where(directional, angle, np.nan)
    return {q: np.where(keep, v, np.nan) for q, v in out.items()}, keep & ~np.isfinite(
        estimate["H"])


def kept_vertices(v, f, h, band):
    """Interior vertices farther than ``band * h`` from the boundary."""
    boundary = boundary_vertices(f, len(v))
    keep = ~boundary
    if boundary.any() and band > 0:
        from scipy.spatial import cKDTree

        distance, _ = cKDTree(v[boundary]).query(v)
        keep &= distance > band * h
    return keep


def statistics(values):
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return None
    return [float(np.median(values)), float(np.percentile(values, 95)), float(values.max())]


def build_binary(binary):
    if binary:
        return binary
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    return os.path.join(ROOT, "target", "release", "beltrami")


def group_of(tessellation, noise):
    if noise > 0:
        return f"noise {noise * 100:g} %"
    return "regular" if tessellation == "regular" else "irregular"


GROUPS = ["regular", "irregular", "noise 1 %", "noise 5 %"]


def run(args):
    binary = build_binary(args.binary)
    runs = [(name, "beltrami", extra) for name, extra in estimators.beltrami_runs(binary, args.radius)]
    runs.append((f"libigl quadric r={args.igl_radius}", "igl", args.igl_radius))
    meshlab = estimators.pymeshlab_available()
    if meshlab:
        runs += [(name, "meshlab", method) for name, method in estimators.MESHLAB_METHODS.items()]
    rng = np.random.default_rng(args.seed)
    rows = []
    pooled = {}  # (group, estimator) -> quantity -> list of arrays
    undefined = {}
    seconds = {}
    with tempfile.TemporaryDirectory() as scratch:
        for surface in by_name(args.surfaces):
            for tessellation in args.tessellations.split(","):
                clean, f = tessellate(surface, tessellation, args.size, rng)
                truth = surface.truth(clean)
                h = mean_edge_length(clean, f)
                keep = kept_vertices(clean, f, h, args.boundary_band)
                for noise in [float(x) for x in args.noise.split(",")]:
                    v = add_noise(clean, truth["n"], h, noise, rng)
                    group = group_of(tessellation, noise)
                    for name, kind, extra in runs:
                        t0 = time.perf_counter()
                        if kind == "beltrami":
                            estimate = estimators.run_beltrami(binary, extra, v, f, scratch)
                        elif kind == "igl":
                            estimate = estimators.run_igl(v, f, extra)
                        else:
                            estimate = estimators.run_meshlab(extra, v, f)
                        seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - t0
                        err, undef = errors(surface, truth, estimate, keep)
                        row = {"surface": surface.name, "tessellation": tessellation,
                               "noise": noise, "vertices": len(v), "estimator": name,
                               "undefined": int(undef.sum()), "kept": int(keep.sum())}
                        for q in QUANTITIES:
                            row[q] = statistics(err[q])
                            pooled.setdefault((group, name), {}).setdefault(q, []).append(err[q])
                        u = undefined.setdefault((group, name), [0, 0])
                        u[0] += int(undef.sum())
                        u[1] += int(keep.sum())
                        rows.append(row)
                    print(f"{surface.name} {tessellation} noise {noise:g}: {len(v)} vertices",
                          file=sys.stderr)
    summary = []
    for group in GROUPS:
        for name, _, _ in runs:
            if (group, name) not in pooled:
                continue
            entry = {"group": group, "estimator": name}
            for q in QUANTITIES:
                entry[q] = statistics(np.concatenate(pooled[(group, name)][q]))
            bad, total = undefined[(group, name)]
            entry["undefined"] = bad / max(total, 1)
            summary.append(entry)
    return {"runs": [r[0] for r in runs], "meshlab": meshlab, "rows": rows, "summary": summary,
            "seconds": seconds, "args": vars(args)}


def percent(x):
    if x is None:
        return "n/a"
    if x >= 10:  # 1000 % and more: an estimator that broke down there
        return f"{100 * x:.1e} %"
    return f"{100 * x:.2g} %" if x < 0.1 else f"{100 * x:.0f} %"


def degrees(x):
    return "n/a" if x is None else f"{x:.2g}°" if x < 10 else f"{x:.0f}°"


def cells(entry, q):
    s = entry[q]
    fmt = degrees if q == "angle" else percent
    return [fmt(None if s is None else s[k]) for k in range(3)]


def markdown(result, command):
    lines = [f"Made by `{command}`" + ("" if result["meshlab"] else
             " (PyMeshLab not installed: its rows are missing; `pip install pymeshlab`)") + ".",
             "", "Median / 95th percentile / maximum over the kept vertices of each group:", ""]
    head = "| group | estimator | " + " | ".join(
        f"{q} med | {q} p95 | {q} max" for q in QUANTITIES) + " | undefined |"
    lines += [head, "|" + "---|" * 2 + "---:|" * (3 * len(QUANTITIES) + 1)]
    for e in result["summary"]:
        row = [e["group"], e["estimator"]] + sum((cells(e, q) for q in QUANTITIES), [])
        row.append(percent(e["undefined"]))
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "Seconds per estimator over the whole run: " + ", ".join(
        f"{k} {v:.1f}" for k, v in result["seconds"].items()) + ".", ""]
    return "\n".join(lines)


def detail(result):
    lines = ["| surface | tessellation | noise | vertices | estimator | H med | H max | K med | "
             "K max | angle med | undefined |", "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in result["rows"]:
        h, k, a = r["H"], r["K"], r["angle"]
        lines.append(
            f"| {r['surface']} | {r['tessellation']} | {100 * r['noise']:g} % | {r['vertices']} "
            f"| {r['estimator']} | {percent(h and h[0])} | {percent(h and h[2])} "
            f"| {percent(k and k[0])} | {percent(k and k[2])} | {degrees(a and a[0])} "
            f"| {r['undefined']} |")
    return "\n".join(lines) + "\n"


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="small meshes (about 1,000 vertices)")
    p.add_argument("--size", type=int, help="vertices per mesh (default 10,000; --quick 1,000)")
    p.add_argument("--surfaces", default=",".join(s.name for s in SURFACES))
    p.add_argument("--tessellations", default=",".join(TESSELLATIONS))
    p.add_argument("--noise", default="0,0.01,0.05", help="fractions of h")
    p.add_argument("--radius", type=lambda s: [float(x) for x in s.split(",")], default=[],
                   help="extra --radius values (in h) for Beltrami's neighbourhood estimators")
    p.add_argument("--igl-radius", type=int, default=2, help="libigl's k-ring (default 2)")
    p.add_argument("--boundary-band", type=float, default=2.0,
                   help="exclude vertices within this many h of the boundary (default 2)")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--binary", help="the beltrami binary (default: cargo build --release)")
    p.add_argument("--out", default="bench-out/accuracy")
    args = p.parse_args(argv)
    if args.size is None:
        args.size = 1000 if args.quick else 10000
    return args


def main(argv=None):
    args = parse_args(argv)
    result = run(args)
    command = "python3 benches/accuracy/run.py " + " ".join(sys.argv[1:] if argv is None else argv)
    os.makedirs(args.out, exist_ok=True)
    summary = markdown(result, command.strip())
    with open(os.path.join(args.out, "accuracy.md"), "w") as out:
        out.write(summary + "\n" + detail(result))
    with open(os.path.join(args.out, "accuracy.json"), "w") as out:
        json.dump(result, out, indent=1)
    print(summary)


if __name__ == "__main__":
    main()
