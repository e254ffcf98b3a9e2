#!/usr/bin/env python3
"""libigl baseline for the beltrami curvature benchmarks.

Times the libigl (C++, Python bindings from ``pip install libigl``, written
against 2.6.x) versions of the operations our Rust engine implements, on the
same mesh, so that a driver script can compare the two in the same run.

Usage
-----
Benchmark (best of N repeats, each operation timed separately and as a set)::

    python3 benches/libigl_baseline.py MESH.obj [--repeat N] [--principal] [--json]

"The partial set" is, in this order::

    igl.cotmatrix(V, F)
    igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI)
    igl.per_vertex_normals(V, F)
    igl.gaussian_curvature(V, F)

``--principal`` also times ``igl.principal_curvature(V, F)`` once (it is
slow: tens of seconds on a million vertices).  The mesh read
(``igl.read_triangle_mesh``) is timed separately, once.

With ``--json`` stdout carries exactly one JSON object::

    {"vertices", "faces", "read_s", "cotmatrix_s", "massmatrix_s",
     "normals_s", "gaussian_s", "partial_set_s", ["principal_s"]}

and the informational lines (versions, sanity check) go to stderr.
``partial_set_s`` is the best over repeats of the four operations run back
to back; each ``*_s`` for an operation is its own best over repeats.

Whole process (read + partial set once, what a user waits for)::

    /usr/bin/time -v python3 benches/libigl_baseline.py --whole-process MESH.obj

Test mesh (unit sphere from an octahedron quadrisected LEVEL times; level 4
gives 1026 vertices, level 9 gives 1,048,578 vertices / 2,097,152 faces)::

    python3 benches/libigl_baseline.py --make-sphere LEVEL OUT.obj

Sanity check (informational only): mean over vertices of the Gaussian
curvature (angle defect) divided by the Voronoi area, ~1 on a unit sphere.
"""

import argparse
import json
import os
import sys
import time

_T_START = time.perf_counter()

try:
    import numpy as np
except ImportError:  # pragma: no cover - environment problem
    sys.exit("error: numpy is not installed (pip install numpy)")


# --------------------------------------------------------------------------
# Test mesh generation
# --------------------------------------------------------------------------

def octahedron_sphere(level):
    """Unit sphere: regular octahedron quadrisected ``level`` times.

    Each step splits every triangle (a, b, c) into four, (a, ab, ca),
    (ab, b, bc), (ca, bc, c), (ab, bc, ca), with one midpoint vertex per
    edge shared by both neighbouring faces, and then projects all vertices
    onto the unit sphere.  Faces are wound counter-clockwise seen from
    outside.  Returns (V float64 #V x 3, F int64 #F x 3, 0-based).
    """
    if level < 0:
        raise ValueError("level must be >= 0")
    V = np.array([[1, 0, 0], [-1, 0, 0],
                  [0, 1, 0], [0, -1, 0],
                  [0, 0, 1], [0, 0, -1]], dtype=np.float64)
    faces = []
    for sx in (0, 1):          # 0: +x (vertex 0), 1: -x (vertex 1)
        for sy in (2, 3):      # 2: +y, 3: -y
            for sz in (4, 5):  # 4: +z, 5: -z
                negatives = (sx == 1) + (sy == 3) + (sz == 5)
                # (x, y, z) is counter-clockwise from outside in the +++
                # octant; every mirror flips the orientation.
                faces.append((sx, sy, sz) if negatives % 2 == 0 else (sx, sz, sy))
    F = np.array(faces, dtype=np.int64)

    for _ in range(level):
        nv = V.shape[0]
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        # Half-edges ab, bc, ca of every face, keyed by their unordered
        # vertex pair so that the two faces sharing an edge share the key.
        e0 = np.concatenate([a, b, c])
        e1 = np.concatenate([b, c, a])
        key = np.minimum(e0, e1) * nv + np.maximum(e0, e1)
        ukey, inv = np.unique(key, return_inverse=True)
        lo, hi = ukey // nv, ukey % nv
        mid = 0.5 * (V[lo] + V[hi])
        V = np.vstack([V, mid])
        m = inv.reshape(3, -1) + nv
        ab, bc, ca = m[0], m[1], m[2]
        F = np.concatenate([
            np.stack([a, ab, ca], axis=1),
            np.stack([ab, b, bc], axis=1),
            np.stack([ca, bc, c], axis=1),
            np.stack([ab, bc, ca], axis=1),
        ])
        V /= np.linalg.norm(V, axis=1, keepdims=True)
    return V, F


def write_obj(path, V, F, chunk=200_000):
    """Write ``v %.17g %.17g %.17g`` and 1-based ``f a b c`` lines."""
    with open(path, "w") as out:
        for s in range(0, V.shape[0], chunk):
            block = V[s:s + chunk]
            out.write(("v %.17g %.17g %.17g\n" * block.shape[0])
                      % tuple(block.ravel().tolist()))
        F1 = F + 1
        for s in range(0, F1.shape[0], chunk):
            block = F1[s:s + chunk]
            out.write(("f %d %d %d\n" * block.shape[0])
                      % tuple(block.ravel().tolist()))


def make_sphere(level, path):
    t0 = time.perf_counter()
    V, F = octahedron_sphere(level)
    t1 = time.perf_counter()
    write_obj(path, V, F)
    t2 = time.perf_counter()
    print(f"wrote {path}: level {level}, {V.shape[0]} vertices, "
          f"{F.shape[0]} faces (build {t1 - t0:.3f} s, write {t2 - t1:.3f} s)")


# --------------------------------------------------------------------------
# libigl benchmark
# --------------------------------------------------------------------------

def import_igl():
    try:
        import igl  # noqa: F401
    except ImportError:
        sys.exit("error: libigl Python bindings are not installed "
                 "(pip install libigl)")
    return igl


def libigl_version():
    try:
        from importlib.metadata import version
        return version("libigl")
    except Exception:
        import igl
        return getattr(igl, "__version__", "unknown")


def voronoi_type(igl):
    """The Voronoi mass-matrix type, wherever this libigl version keeps it."""
    if hasattr(igl, "MASSMATRIX_TYPE_VORONOI"):            # 2.5.x and 2.6.x
        return igl.MASSMATRIX_TYPE_VORONOI
    enum = getattr(igl, "MassMatrixType", None)
    if enum is not None and hasattr(enum, "MASSMATRIX_TYPE_VORONOI"):
        return enum.MASSMATRIX_TYPE_VORONOI
    sys.exit(f"error: cannot find the Voronoi mass-matrix type in libigl "
             f"{libigl_version()} (expected igl.MASSMATRIX_TYPE_VORONOI)")


def partial_set_ops(igl):
    """(name, callable(V, F)) for the partial set, in timing order."""
    vor = voronoi_type(igl)
    return [
        ("cotmatrix", lambda V, F: igl.cotmatrix(V, F)),
        ("massmatrix", lambda V, F: igl.massmatrix(V, F, vor)),
        ("normals", lambda V, F: igl.per_vertex_normals(V, F)),
        ("gaussian", lambda V, F: igl.gaussian_curvature(V, F)),
    ]


def read_mesh(igl, path):
    if not os.path.isfile(path):
        sys.exit(f"error: no such mesh file: {path}")
    t0 = time.perf_counter()
    V, F = igl.read_triangle_mesh(path)
    read_s = time.perf_counter() - t0
    if V.shape[0] == 0 or F.shape[0] == 0:
        sys.exit(f"error: libigl read an empty mesh from {path}")
    return V, F, read_s


def sanity_k_over_area(results):
    """Mean over vertices of K / voronoi area (informational)."""
    K = results["gaussian"]
    A = results["massmatrix"].diagonal()
    ok = A > 0
    return float(np.mean(K[ok] / A[ok]))


def info_lines(sanity):
    return [
        f"libigl {libigl_version()}, numpy {np.__version__}, "
        f"python {sys.version.split()[0]}, {os.cpu_count()} cpus",
        f"sanity: mean(gaussian_curvature / voronoi area) = {sanity:.6f} "
        f"(~1 on a unit sphere; informational)",
    ]


def partial_set_record(V, F, read_s, seconds, partial_set_s):
    """The JSON record's fields common to both modes, in their printed order: the mesh's size,
    the read's seconds, each operation's (``seconds``: operation name -> seconds) and the
    partial set's total."""
    return {
        "vertices": int(V.shape[0]),
        "faces": int(F.shape[0]),
        "read_s": read_s,
        "cotmatrix_s": seconds["cotmatrix"],
        "massmatrix_s": seconds["massmatrix"],
        "normals_s": seconds["normals"],
        "gaussian_s": seconds["gaussian"],
        "partial_set_s": partial_set_s,
    }


def report(args, record, info, print_rest):
    """With --json, the info lines on stderr and the record as one JSON line on stdout;
    otherwise the mesh line and the info lines, then ``print_rest()``, the mode's own lines."""
    if args.json:
        for line in info:
            print(line, file=sys.stderr)
        print(json.dumps(record))
        return
    print(f"mesh: {args.mesh} ({record['vertices']} vertices, "
          f"{record['faces']} faces)")
    for line in info:
        print(line)
    print_rest()


def run_benchmark(args):
    igl = import_igl()
    ops = partial_set_ops(igl)
    V, F, read_s = read_mesh(igl, args.mesh)

    best = {name: float("inf") for name, _ in ops}
    best_total = float("inf")
    results = {}
    for _ in range(args.repeat):
        total = 0.0
        for name, fn in ops:
            t0 = time.perf_counter()
            results[name] = fn(V, F)
            dt = time.perf_counter() - t0
            best[name] = min(best[name], dt)
            total += dt
        best_total = min(best_total, total)

    record = partial_set_record(V, F, read_s, best, best_total)
    principal_extra = None
    if args.principal:
        t0 = time.perf_counter()
        PD1, PD2, PV1, PV2, bad = igl.principal_curvature(V, F)
        record["principal_s"] = time.perf_counter() - t0
        principal_extra = (
            f"principal: mean k1 = {float(np.mean(PV1)):.6f}, "
            f"mean k2 = {float(np.mean(PV2)):.6f}, "
            f"{len(bad)} bad vertices (informational)")

    info = info_lines(sanity_k_over_area(results))
    if principal_extra:
        info.append(principal_extra)
    report(args, record, info, lambda: print_best_table(args, record))


def print_best_table(args, record):
    """The table of best times, one row per operation (the read and principal once)."""
    print(f"best of {args.repeat} repeat(s) (read and principal: once)")
    rows = [
        ("read_triangle_mesh", "read_s"),
        ("cotmatrix", "cotmatrix_s"),
        ("massmatrix (voronoi)", "massmatrix_s"),
        ("per_vertex_normals", "normals_s"),
        ("gaussian_curvature", "gaussian_s"),
        ("partial set total", "partial_set_s"),
    ]
    if "principal_s" in record:
        rows.append(("principal_curvature", "principal_s"))
    width = max(len(label) for label, _ in rows)
    print(f"{'operation':<{width}}  {'seconds':>10}")
    print(f"{'-' * width}  {'-' * 10}")
    for label, key in rows:
        print(f"{label:<{width}}  {record[key]:>10.4f}")


def run_whole_process(args):
    """Read + partial set once; what a user of the library waits for."""
    igl = import_igl()
    t_imported = time.perf_counter()
    ops = partial_set_ops(igl)
    t0 = time.perf_counter()
    V, F, read_s = read_mesh(igl, args.mesh)
    results = {}
    times = {}
    for name, fn in ops:
        t = time.perf_counter()
        results[name] = fn(V, F)
        times[name] = time.perf_counter() - t
    t_end = time.perf_counter()
    work_s = t_end - t0
    record = partial_set_record(V, F, read_s, times, sum(times.values()))
    record["whole_process_s"] = work_s
    record["import_s"] = t_imported - _T_START
    info = info_lines(sanity_k_over_area(results))
    report(args, record, info, lambda: print(
        f"whole process (once): read {read_s:.4f} s + partial set "
        f"{record['partial_set_s']:.4f} s = {work_s:.4f} s "
        f"(python imports before it: {record['import_s']:.4f} s)"))


# --------------------------------------------------------------------------

def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="libigl baseline timings for the beltrami benchmarks.",
        epilog="Test mesh: --make-sphere LEVEL OUT.obj (no MESH needed).")
    p.add_argument("mesh", nargs="?", metavar="MESH.obj",
                   help="triangle mesh to benchmark (any format "
                        "igl.read_triangle_mesh reads)")
    p.add_argument("--repeat", type=int, default=3, metavar="N",
                   help="repeats per operation, best is reported (default 3)")
    p.add_argument("--principal", action="store_true",
                   help="also time igl.principal_curvature once (slow)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object on stdout instead of a table")
    p.add_argument("--whole-process", action="store_true",
                   help="read + partial set once and print the total "
                        "(run under /usr/bin/time -v)")
    p.add_argument("--make-sphere", nargs=2, metavar=("LEVEL", "OUT.obj"),
                   help="write a unit octahedron sphere subdivided LEVEL "
                        "times and exit")
    args = p.parse_args(argv)
    if args.make_sphere:
        level, out = args.make_sphere
        try:
            args.sphere_level = int(level)
        except ValueError:
            p.error(f"--make-sphere LEVEL must be an integer, got {level!r}")
        if args.sphere_level < 0:
            p.error("--make-sphere LEVEL must be >= 0")
        args.sphere_out = out
    elif args.mesh is None:
        p.error("a MESH.obj is required (or use --make-sphere LEVEL OUT.obj)")
    if args.repeat < 1:
        p.error("--repeat must be >= 1")
    if args.whole_process and args.principal:
        p.error("--principal is not part of --whole-process")
    return args


def main(argv=None):
    args = parse_args(argv)
    if args.make_sphere:
        make_sphere(args.sphere_level, args.sphere_out)
    elif args.whole_process:
        run_whole_process(args)
    else:
        run_benchmark(args)


if __name__ == "__main__":
    main()
