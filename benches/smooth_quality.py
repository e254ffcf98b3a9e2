#!/usr/bin/env python3
"""Quality of mesh smoothing (denoising): Beltrami's flows against common baselines.

Test meshes (clean, then noisy with seeded uniform noise along the vertex normals):

* ``cube``: the unit cube, each face a regular grid (42 x 42 points per face, welded: 10,088
  vertices, 20,172 triangles), noise +-3 % of the side;
* ``fandisk``: the real CAD part from ``../shared/data/meshes/common-3d-test-models/fandisk.obj``
  (read from there, never copied; see that folder's MANIFEST.md), noise +-3 % of the longest
  side of its bounding box.

Metrics of a smoothed mesh against the clean one (all tools keep the vertex order and the
faces, so faces correspond one to one):

* mean angle between corresponding face normals, in degrees;
* symmetric Hausdorff distance to the clean surface, relative to the clean bounding-box
  diagonal (in %), by nearest points between dense area-uniform surface samples (scipy cKDTree;
  the sampling spacing bounds its error, printed as ``hd_resolution``);
* volume change, in % of the clean volume (signed: negative is shrinkage).

Smoothers, each at the best setting of a small sweep (best = smallest mean normal angle):

* trimesh ``filter_taubin``, ``filter_laplacian`` (explicit, with and without its volume
  constraint) and ``filter_laplacian(implicit_time_integration=True)``;
* Open3D ``filter_smooth_taubin``;
* MeshLab's two-step smoothing (``apply_coord_two_steps_smoothing``) through pymeshlab;
* Beltrami's ``smooth`` command (implicit mean curvature flow and the anisotropic flow) through
  the CLI, ``target/release/beltrami smooth IN.obj -o OUT.obj --method M [flags]``. The command
  line is a template (``--beltrami-cmd``) and the sweep is given per method
  (``--beltrami-sweep``), so both can follow the CLI as it changes; if the command is missing
  (``smooth --help`` fails), Beltrami is reported as unavailable and the baselines still run.

Usage::

    pip install trimesh open3d pymeshlab scipy numpy   # the script says which one is missing
    cargo build --release
    python3 benches/smooth_quality.py [--meshes cube,fandisk] [--out bench-out]
        [--samples 400000] [--seed 1] [--quick]
        [--beltrami-cmd '{exe} smooth {input} -o {output} --method {method} {flags}']
        [--beltrami-sweep 'implicit:--steps=1,2,5;--time-step=1e-4,1e-3']
        [--beltrami-sweep 'anisotropic:--steps=5,10;--time-step=1e-3;--threshold=0.5,1']

Prints a Markdown table per mesh and writes everything (every sweep point, the best settings,
tool versions) to ``OUT/smooth_quality.json``; the noisy and clean meshes are written to
``OUT/smooth/`` as OBJ.
"""

import argparse
import importlib
import itertools
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np

from obj_read import read_obj  # benches/obj_read.py, beside this script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FANDISK = os.path.join(
    ROOT, "..", "shared", "data", "meshes", "common-3d-test-models", "fandisk.obj"
)

DEFAULT_BELTRAMI_CMD = "{exe} smooth {input} -o {output} --method {method} {flags}"
# method: list of (flag, values); the sweep is their product. Units follow the CLI: adjust
# with --beltrami-sweep when the engine's parameters settle.
DEFAULT_BELTRAMI_SWEEP = {
    "implicit": [("--steps", ["1", "2", "5", "10"]), ("--time-step", ["1e-4", "1e-3", "1e-2"])],
    "anisotropic": [
        ("--steps", ["2", "5", "10", "20"]),
        ("--time-step", ["1e-4", "1e-3", "1e-2"]),
        ("--threshold", ["0.5", "1", "2"]),
    ],
}


# ---------------------------------------------------------------------------------------------
# Meshes


def write_obj(path, vertices, faces):
    with open(path, "w") as f:
        f.write("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in vertices.tolist()))
        f.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces.tolist()))


def grid_cube(n):
    """The unit cube centred at the origin, an n x n grid of points per face, welded (shared
    edge and corner points are one vertex), triangles wound outward."""
    index = {}
    vertices = []

    def vertex(key):
        if key not in index:
            index[key] = len(vertices)
            vertices.append([k / (n - 1) - 0.5 for k in key])
        return index[key]

    faces = []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n - 1):
            ids = np.empty((n, n), dtype=np.int64)
            for i in range(n):
                for j in range(n):
                    key = [0, 0, 0]
                    key[axis], key[u], key[v] = side, i, j
                    ids[i, j] = vertex(tuple(key))
            for i in range(n - 1):
                for j in range(n - 1):
                    a, b, c, d = ids[i, j], ids[i + 1, j], ids[i + 1, j + 1], ids[i, j + 1]
                    # e_u x e_v = e_axis: counter-clockwise seen from +axis.
                    if side == n - 1:
                        faces += [[a, b, c], [a, c, d]]
                    else:
                        faces += [[a, c, b], [a, d, c]]
    return np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64)


def face_normals(vertices, faces, unit=True):
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    if unit:
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = n / np.where(length > 0, length, 1.0)
    return n


def vertex_normals(vertices, faces):
    """Angle-weighted vertex normals (Thürmer and Wüthrich)."""
    p = vertices[faces]
    fn = face_normals(vertices, faces)
    out = np.zeros_like(vertices)
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
        np.add.at(out, faces[:, k], angle[:, None] * fn)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.where(length > 0, length, 1.0)


def volume(vertices, faces):
    p = vertices[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def add_noise(vertices, faces, amplitude, seed):
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-amplitude, amplitude, size=len(vertices))
    return vertices + offsets[:, None] * vertex_normals(vertices, faces)


def sample_surface(vertices, faces, count, seed):
    """`count` area-uniform random points on the surface, plus the vertices."""
    rng = np.random.default_rng(seed)
    p = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    total = area.sum()
    chosen = rng.choice(len(faces), size=count, p=area / total)
    r1 = np.sqrt(rng.random(count))
    r2 = rng.random(count)
    q = p[chosen]
    points = (
        (1 - r1)[:, None] * q[:, 0]
        + (r1 * (1 - r2))[:, None] * q[:, 1]
        + (r1 * r2)[:, None] * q[:, 2]
    )
    return np.vstack([points, vertices]), total


# ---------------------------------------------------------------------------------------------
# Metrics


class Reference:
    """The clean mesh and what the metrics compare against."""

    def __init__(self, vertices, faces, samples, seed):
        from scipy.spatial import cKDTree

        self.vertices, self.faces = vertices, faces
        self.normals = face_normals(vertices, faces)
        self.volume = volume(vertices, faces)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        self.diagonal = float(np.linalg.norm(hi - lo))
        self.samples_count = samples
        self.seed = seed
        points, area = sample_surface(vertices, faces, samples, seed)
        self.tree = cKDTree(points)
        self.points = points
        # Mean spacing of the samples: the resolution of the Hausdorff estimate.
        self.resolution = float(np.sqrt(area / samples))

    def normal_angle(self, vertices):
        n = face_normals(vertices, self.faces)
        cos = np.clip(np.einsum("ij,ij->i", n, self.normals), -1.0, 1.0)
        return float(np.degrees(np.arccos(cos)).mean())

    def volume_change(self, vertices):
        return 100.0 * (volume(vertices, self.faces) - self.volume) / abs(self.volume)

    def hausdorff(self, vertices):
        from scipy.spatial import cKDTree

        points, _ = sample_surface(vertices, self.faces, self.samples_count, self.seed + 1)
        forward = self.tree.query(points, workers=-1)[0].max()
        backward = cKDTree(points).query(self.points, workers=-1)[0].max()
        return 100.0 * float(max(forward, backward)) / self.diagonal

    def quick(self, vertices):
        return {
            "normal_angle_deg": self.normal_angle(vertices),
            "volume_change_pct": self.volume_change(vertices),
        }

    def full(self, vertices):
        out = self.quick(vertices)
        out["hausdorff_pct_diag"] = self.hausdorff(vertices)
        return out


# ---------------------------------------------------------------------------------------------
# Smoothers: each is (name, list of settings, function(vertices, faces, setting) -> vertices)


def have(module):
    try:
        importlib.import_module(module)
        return True
    except ImportError:
        return False


def trimesh_mesh(vertices, faces):
    import trimesh

    return trimesh.Trimesh(vertices=vertices.copy(), faces=faces.copy(), process=False)


def checked(vertices, out):
    out = np.asarray(out, dtype=np.float64)
    if out.shape != vertices.shape:
        raise RuntimeError(f"vertex count changed: {vertices.shape} -> {out.shape}")
    if not np.isfinite(out).all():
        raise RuntimeError("non-finite output")
    return out


def smoother_trimesh_taubin(quick):
    import trimesh

    def run(v, f, s):
        m = trimesh_mesh(v, f)
        nu = 1.0 / (1.0 / s["lamb"] - s["kpb"])
        trimesh.smoothing.filter_taubin(m, lamb=s["lamb"], nu=nu, iterations=s["iterations"])
        return checked(v, m.vertices)

    lambs = [0.5] if quick else [0.5, 0.7, 0.9]
    iterations = [10, 50] if quick else [20, 50, 100, 200, 500]
    settings = [
        {"lamb": l, "kpb": k, "iterations": i}
        for l in lambs
        for k in ([0.1] if quick else [0.05, 0.1])
        for i in iterations
    ]
    return ("trimesh filter_taubin", settings, run, f"trimesh {trimesh.__version__}")


def smoother_trimesh_laplacian(quick, volume_constraint):
    import trimesh

    def run(v, f, s):
        m = trimesh_mesh(v, f)
        trimesh.smoothing.filter_laplacian(
            m, lamb=s["lamb"], iterations=s["iterations"], volume_constraint=volume_constraint
        )
        return checked(v, m.vertices)

    lambs = [0.5] if quick else [0.3, 0.5, 0.8, 1.0]
    iterations = [1, 5] if quick else [1, 2, 3, 5, 10, 20, 40]
    settings = [{"lamb": l, "iterations": i} for l in lambs for i in iterations]
    name = "trimesh filter_laplacian" + (" (volume constraint)" if volume_constraint else "")
    return (name, settings, run, f"trimesh {trimesh.__version__}")


def smoother_trimesh_implicit(quick):
    import trimesh

    def run(v, f, s):
        m = trimesh_mesh(v, f)
        trimesh.smoothing.filter_laplacian(
            m,
            lamb=s["lamb"],
            iterations=s["iterations"],
            implicit_time_integration=True,
            volume_constraint=False,
        )
        return checked(v, m.vertices)

    lambs = [1.0] if quick else [0.1, 0.25, 0.5, 1.0, 2.0]
    iterations = [1] if quick else [1, 2, 5, 10, 20]
    settings = [{"lamb": l, "iterations": i} for l in lambs for i in iterations]
    return (
        "trimesh filter_laplacian (implicit)",
        settings,
        run,
        f"trimesh {trimesh.__version__}",
    )


def smoother_open3d_taubin(quick):
    import open3d as o3d

    def run(v, f, s):
        m = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(v.copy()), o3d.utility.Vector3iVector(f.astype(np.int32))
        )
        out = m.filter_smooth_taubin(
            number_of_iterations=s["iterations"], lambda_filter=s["lambda"], mu=s["mu"]
        )
        return checked(v, np.asarray(out.vertices))

    lambdas = [0.5] if quick else [0.5, 0.7, 0.9, 1.0]
    iterations = [10, 50] if quick else [20, 50, 100, 200, 500]
    settings = [
        {"lambda": l, "mu": -round(l + 0.03, 4), "iterations": i}
        for l in lambdas
        for i in iterations
    ]
    return ("Open3D filter_smooth_taubin", settings, run, f"open3d {o3d.__version__}")


def smoother_meshlab_two_step(quick):
    import pymeshlab

    def run(v, f, s):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v.copy(), face_matrix=f.astype(np.int32)))
        ms.apply_coord_two_steps_smoothing(
            stepsmoothnum=s["stepsmoothnum"],
            normalthr=s["normalthr"],
            stepnormalnum=s["stepnormalnum"],
            stepfitnum=s["stepfitnum"],
        )
        return checked(v, ms.current_mesh().vertex_matrix())

    smooth = [3] if quick else [3, 5, 10, 20]
    thresholds = [60.0] if quick else [60.0, 90.0, 120.0, 150.0, 180.0]
    normal_steps = [20] if quick else [5, 10, 20]
    settings = [
        {"stepsmoothnum": a, "normalthr": b, "stepnormalnum": c, "stepfitnum": 20}
        for a in smooth
        for b in thresholds
        for c in normal_steps
    ]
    version = getattr(pymeshlab, "__version__", None) or package_version("pymeshlab")
    return ("MeshLab two-step (pymeshlab)", settings, run, f"pymeshlab {version}")


def package_version(name):
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - only for the report
        return "?"


def parse_sweep(specs):
    """`method:flag=a,b;flag=c` strings -> {method: [(flag, [values])]}."""
    sweep = dict(DEFAULT_BELTRAMI_SWEEP)
    given = {}
    for spec in specs or []:
        method, _, rest = spec.partition(":")
        axes = []
        for part in filter(None, rest.split(";")):
            flag, _, values = part.partition("=")
            axes.append((flag.strip(), [x.strip() for x in values.split(",") if x.strip()]))
        given[method.strip()] = axes
    if given:
        sweep = given
    return sweep


def beltrami_available(exe):
    if not os.path.exists(exe):
        return False, f"{exe} does not exist (cargo build --release)"
    p = subprocess.run([exe, "smooth", "--help"], capture_output=True, text=True)
    if p.returncode != 0:
        first = (p.stderr.strip().splitlines() or ["no message"])[0]
        return False, f"`beltrami smooth` is not available yet ({first})"
    return True, ""


def smoothers_beltrami(exe, template, sweep, extra_flags):
    """One smoother per method, each running the CLI on an OBJ."""
    out = []
    for method, axes in sweep.items():
        flags = [a[0] for a in axes]
        settings = [dict(zip(flags, values)) for values in itertools.product(*[a[1] for a in axes])]

        def run(v, f, s, method=method):
            with tempfile.TemporaryDirectory() as tmp:
                src, dst = os.path.join(tmp, "in.obj"), os.path.join(tmp, "out.obj")
                write_obj(src, v, f)
                flag_text = " ".join(f"{k} {shlex.quote(str(x))}" for k, x in s.items())
                if extra_flags:
                    flag_text += " " + extra_flags
                cmd = template.format(
                    exe=shlex.quote(exe),
                    input=shlex.quote(src),
                    output=shlex.quote(dst),
                    method=method,
                    flags=flag_text,
                )
                p = subprocess.run(shlex.split(cmd), capture_output=True, text=True)
                if p.returncode != 0:
                    tail = " ".join(p.stderr.strip().splitlines()[-3:])
                    raise RuntimeError(f"{cmd}: exit {p.returncode}: {tail[-300:]}")
                w, g = read_obj(dst)
                if not np.array_equal(g, f):
                    raise RuntimeError("the faces changed")
                return checked(v, w)

        out.append((f"Beltrami {method}", settings, run, "beltrami (this repository)"))
    return out


# ---------------------------------------------------------------------------------------------


def evaluate(name, settings, run, vertices, faces, reference):
    """Sweeps `settings`; returns the sweep and the best setting (smallest normal angle) with
    the full metrics."""
    sweep = []
    for s in settings:
        t0 = time.perf_counter()
        try:
            out = run(vertices, faces, s)
        except Exception as e:  # noqa: BLE001 - a failing setting is reported, not fatal
            sweep.append({"setting": s, "error": str(e)})
            continue
        seconds = time.perf_counter() - t0
        sweep.append({"setting": s, "seconds": seconds, **reference.quick(out), "_out": out})
    ok = [r for r in sweep if "error" not in r]
    best = None
    if ok:
        best = min(ok, key=lambda r: r["normal_angle_deg"])
        metrics = reference.full(best["_out"])
        best = {"setting": best["setting"], "seconds": best["seconds"], **metrics}
    for r in sweep:
        r.pop("_out", None)
    errors = [r["error"] for r in sweep if "error" in r]
    return {"name": name, "best": best, "sweep": sweep, "errors": errors[:3]}


def format_setting(s):
    return ", ".join(f"{k.lstrip('-')}={v}" for k, v in s.items())


def print_table(mesh_name, info, rows):
    print(f"\n### {mesh_name}: {info}\n")
    print("| smoother | best setting | mean normal angle (deg) | Hausdorff (% diag) | volume change (%) | time (s) |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        b = r["best"]
        if b is None:
            why = r.get("unavailable") or (r["errors"][0] if r["errors"] else "no result")
            print(f"| {r['name']} | unavailable: {why} | | | | |")
            continue
        print(
            f"| {r['name']} | {format_setting(b['setting'])} | {b['normal_angle_deg']:.2f} | "
            f"{b['hausdorff_pct_diag']:.3f} | {b['volume_change_pct']:+.2f} | {b['seconds']:.3f} |"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--meshes", default="cube,fandisk")
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--samples", type=int, default=400_000, help="surface samples for Hausdorff")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.03, help="noise amplitude (fraction)")
    ap.add_argument("--cube-grid", type=int, default=42, help="points per cube edge")
    ap.add_argument("--quick", action="store_true", help="small sweeps (a smoke test)")
    ap.add_argument("--exe", default=os.path.join(ROOT, "target", "release", "beltrami"))
    ap.add_argument("--beltrami-cmd", default=DEFAULT_BELTRAMI_CMD)
    ap.add_argument("--beltrami-sweep", action="append", help="method:--flag=a,b;--flag=c")
    ap.add_argument("--beltrami-flags", default="", help="extra flags for every Beltrami run")
    args = ap.parse_args()

    missing = [m for m in ("scipy", "trimesh", "open3d", "pymeshlab") if not have(m)]
    if "scipy" in missing:
        sys.exit("scipy is needed for the metrics: pip install scipy")
    out_dir = os.path.join(ROOT, args.out)
    mesh_dir = os.path.join(out_dir, "smooth")
    os.makedirs(mesh_dir, exist_ok=True)

    available, why = beltrami_available(args.exe)
    sweep = parse_sweep(args.beltrami_sweep)
    report = {
        "seed": args.seed,
        "noise": args.noise,
        "samples": args.samples,
        "objective": "smallest mean face-normal angle",
        "beltrami": {"available": available, "why": why, "command": args.beltrami_cmd},
        "missing_packages": missing,
        "meshes": {},
    }
    for mesh_name in args.meshes.split(","):
        if mesh_name == "cube":
            clean_v, faces = grid_cube(args.cube_grid)
            amplitude = args.noise * 1.0
            info = (
                f"unit cube, {args.cube_grid}x{args.cube_grid} grid per face, {len(clean_v)} "
                f"vertices, {len(faces)} triangles, noise +-{100 * args.noise:g} % of the side"
            )
        elif mesh_name == "fandisk":
            if not os.path.exists(FANDISK):
                print(f"\n{FANDISK} not found: fandisk skipped")
                continue
            clean_v, faces = read_obj(FANDISK)
            side = float((clean_v.max(axis=0) - clean_v.min(axis=0)).max())
            amplitude = args.noise * side
            info = (
                f"fandisk, {len(clean_v)} vertices, {len(faces)} triangles, noise "
                f"+-{100 * args.noise:g} % of the longest bounding-box side ({side:.4g})"
            )
        else:
            sys.exit(f"unknown mesh {mesh_name}")
        noisy_v = add_noise(clean_v, faces, amplitude, args.seed)
        write_obj(os.path.join(mesh_dir, f"{mesh_name}-clean.obj"), clean_v, faces)
        write_obj(os.path.join(mesh_dir, f"{mesh_name}-noisy.obj"), noisy_v, faces)
        reference = Reference(clean_v, faces, args.samples, args.seed)

        rows = [
            {
                "name": "noisy input (no smoothing)",
                "best": {"setting": {}, "seconds": 0.0, **reference.full(noisy_v)},
                "sweep": [],
                "errors": [],
            }
        ]
        smoothers = []
        if "trimesh" in missing:
            rows.append({"name": "trimesh", "best": None, "errors": [], "unavailable": "pip install trimesh failed"})
        else:
            smoothers += [
                smoother_trimesh_taubin(args.quick),
                smoother_trimesh_laplacian(args.quick, True),
                smoother_trimesh_laplacian(args.quick, False),
                smoother_trimesh_implicit(args.quick),
            ]
        if "open3d" in missing:
            rows.append({"name": "Open3D", "best": None, "errors": [], "unavailable": "pip install open3d failed"})
        else:
            smoothers.append(smoother_open3d_taubin(args.quick))
        if "pymeshlab" in missing:
            rows.append({"name": "MeshLab", "best": None, "errors": [], "unavailable": "pip install pymeshlab failed"})
        else:
            smoothers.append(smoother_meshlab_two_step(args.quick))
        if available:
            smoothers += smoothers_beltrami(args.exe, args.beltrami_cmd, sweep, args.beltrami_flags)
        else:
            rows.append({"name": "Beltrami", "best": None, "errors": [], "unavailable": why})
        versions = {}
        for name, settings, run, version in smoothers:
            print(f"{mesh_name}: {name}: {len(settings)} settings", file=sys.stderr)
            rows.append(evaluate(name, settings, run, noisy_v, faces, reference))
            versions[name] = version
        print_table(mesh_name, info, rows)
        report["meshes"][mesh_name] = {
            "info": info,
            "vertices": len(clean_v),
            "faces": len(faces),
            "noise_amplitude": amplitude,
            "bbox_diagonal": reference.diagonal,
            "hd_resolution_pct_diag": 100.0 * reference.resolution / reference.diagonal,
            "versions": versions,
            "results": rows,
        }
        print(
            f"\nHausdorff sampling: {args.samples} points per surface, mean spacing "
            f"{100.0 * reference.resolution / reference.diagonal:.3f} % of the diagonal."
        )
    path = os.path.join(out_dir, "smooth_quality.json")
    with open(path, "w") as f:
        json.dump(report, f, indent=1)
    print(f"\nwrote {os.path.relpath(path, ROOT)}")
    if not available:
        print(f"Beltrami: unavailable ({why})")


if __name__ == "__main__":
    main()
