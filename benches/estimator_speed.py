#!/usr/bin/env python3
"""Speed of the curvature estimators (``beltrami curvature --estimator``) on one mesh, in one
run, against the paper's operators and libigl's ``principal_curvature`` (quadric fit).

    python3 benches/estimator_speed.py [--levels 9] [--rounds 1] [--igl-radius 2]
        [--jet-radius R] [--before EXE] [--pairs N]

Generates the unit sphere with ``beltrami generate sphere --levels LEVELS`` (9: 1,048,578
vertices) unless it exists under ``target/bench/``, then times under ``/usr/bin/time -v`` the
whole process ``beltrami curvature SPHERE -o OUT.npz --estimator E`` for ``meyer`` (the full
default analysis), ``icc``, ``jet`` and ``rusinkiewicz`` at their default radii (and ``icc`` at
radius 2), ROUNDS times each in alternation (the best wall time is kept). ``BELTRAMI_EXE``
names another binary than ``target/release/beltrami``; ``--before EXE`` times a second binary
(an earlier build) the same way, each estimator's runs alternating between the two, and adds
its columns. Prints a table with each estimator's ratio to ``meyer`` (of the same binary), by
wall time and by CPU time (user + system), which a busy machine inflates less: libigl is
single-threaded, the CLI uses every core, so under load the wall ratio swings with who gets the
cores.

Then ``jet`` against libigl (``--no-igl`` skips it), three comparisons, best of ROUNDS each:

- *process against process*: the CLI's ``jet`` run above against a Python process that reads
  the same OBJ with ``igl.read_triangle_mesh``, calls ``igl.principal_curvature(V, F,
  radius=IGL_RADIUS)`` and saves its four arrays with ``np.savez`` (the interpreter's start and
  imports included), both under ``/usr/bin/time -v``;
- *function against function*: ``cargo bench --bench jet_function`` (``benches/jet_function.rs``:
  from the in-memory sphere, the topology and ``apply_estimator`` with the default jet, serial
  and on every core) against the ``igl.principal_curvature`` call alone in this process on the
  mesh read beforehand (``time.perf_counter``, ``time.process_time``);
- *the CLI process against libigl's call alone* (the measure until 2026-12-24: the read,
  weld, paper pass and ``.npz`` write on our side only).

and the median neighbourhood sizes of both: the jet's summary's, libigl's the vertices within
IGL_RADIUS rings (its ``getKRing``), counted from the adjacency matrix. ``--jet-radius R`` runs
the jet (the CLI's and the function's) at R mean edge lengths instead of its default 2: on the
octahedron sphere 2 h gathers a median of 17 vertices and 2.1 h 19, as many as libigl's 2-ring.
A ratio whose denominator is below ``/usr/bin/time``'s resolution (10 ms, small meshes) is
printed as ``n/a``. A benchmark, not a test: the numbers depend on the machine and its load.

``--pairs N`` times only the function against function, as N alternated pairs (the best of
two ``igl.principal_curvature`` calls, then ``jet_function``'s best of two rounds), and prints
each pair's ratios and their median and range: on a shared machine whose speed drifts over
minutes, a ratio of two times taken seconds apart is steadier than one of two bests taken
minutes apart.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_libigl import ROOT, time_v  # noqa: E402

EXE = os.environ.get("BELTRAMI_EXE", os.path.join(ROOT, "target", "release", "beltrami"))

# The libigl side of "process against process": read, call, save, as a user's script would.
IGL_PROCESS = """
import sys
import igl
import numpy as np
v, f = igl.read_triangle_mesh(sys.argv[1])
pd1, pd2, pv1, pv2 = igl.principal_curvature(v, f, radius=int(sys.argv[3]))[:4]
np.savez(sys.argv[2], pd1=pd1, pd2=pd2, pv1=pv1, pv2=pv2)
"""


def remove_if_present(path):
    """Deletes ``path`` if it exists (the output of the previous run)."""
    if os.path.exists(path):
        os.remove(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, default=9)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--igl-radius", type=int, default=2, help="libigl's k-ring radius")
    ap.add_argument("--jet-radius", type=float,
                    help="the jet's radius in mean edge lengths (default: its own, 2)")
    ap.add_argument("--no-igl", action="store_true")
    ap.add_argument("--before", help="an earlier beltrami binary to time beside it")
    ap.add_argument("--pairs", type=int, help="only the function against function, in N "
                    "alternated pairs")
    args = ap.parse_args()
    if args.pairs:
        return function_pairs(args.levels, args.igl_radius, args.jet_radius, args.pairs)
    sphere = generated_sphere(args.levels)
    out_dir = os.path.dirname(sphere)
    # (label, flags): every estimator at its default radius, and icc also at 2 h (its default
    # before 2026-12-23), so that builds from either side of that change compare like for like.
    runs = [(e, ["--estimator", e]) for e in ["meyer", "icc", "jet", "rusinkiewicz"]]
    runs.insert(2, ("icc, radius 2", ["--estimator", "icc", "--radius", "2"]))
    if args.jet_radius is not None:
        runs = [(e, f + ["--radius", str(args.jet_radius)] if e == "jet" else f)
                for e, f in runs]
    estimators = [label for label, _ in runs]
    binaries = {"after": EXE}
    if args.before:
        binaries = {"before": args.before, "after": EXE}
    best = {(b, e): (float("inf"), 0.0, 0.0) for b in binaries for e in estimators}
    out = os.path.join(out_dir, "estimator.npz")
    for _ in range(args.rounds):
        for e, flags in runs:
            for b, exe in binaries.items():
                # A fresh file each run: overwriting the last one's pages in the page cache cost
                # `meyer` about 0.5 s more system time (2026-12-24), inflating every ratio's
                # denominator.
                remove_if_present(out)
                wall, rss, _, stderr = time_v([exe, "curvature", sphere, "-o", out] + flags)
                if wall < best[(b, e)][0]:
                    best[(b, e)] = (wall, rss, cpu_seconds(stderr))
    igl_s = igl_cpu = None
    if not args.no_igl:
        import igl
        import numpy as np  # noqa: F401  (igl's arrays)

        igl_out = os.path.join(out_dir, "igl_principal.npz")
        igl_process = (float("inf"), 0.0, 0.0)
        for _ in range(args.rounds):
            remove_if_present(igl_out)
            wall, rss, _, stderr = time_v([sys.executable, "-c", IGL_PROCESS, sphere, igl_out,
                                           str(args.igl_radius)])
            if wall < igl_process[0]:
                igl_process = (wall, rss, cpu_seconds(stderr))
        v, f = igl.read_triangle_mesh(sphere)
        igl_s = igl_cpu = float("inf")
        for _ in range(args.rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            igl.principal_curvature(v, f, radius=args.igl_radius)
            igl_s = min(igl_s, time.perf_counter() - t0)
            igl_cpu = min(igl_cpu, time.process_time() - c0)
        igl_rings = median_ring_size(f, v.shape[0], args.igl_radius)
        function = jet_function(args.levels, args.rounds, args.jet_radius)
    print(f"sphere, {args.levels} levels; {os.cpu_count()} CPUs; best of {args.rounds}; "
          f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())} (1, 5, 15 min)")
    head = "| estimator |" + "".join(
        f" {b}: wall s | {b}: peak RSS MiB | {b}: / meyer | {b}: CPU s | {b}: CPU / meyer |"
        for b in binaries)
    print(head)
    print("|---|" + "---:|---:|---:|---:|---:|" * len(binaries))
    for e in estimators:
        cells = ""
        for b in binaries:
            wall, rss, cpu = best[(b, e)]
            meyer_wall, _, meyer_cpu = best[(b, "meyer")]
            cells += (f" {wall:.2f} | {rss:.0f} | {ratio(wall, meyer_wall, 2)} | {cpu:.2f} "
                      f"| {ratio(cpu, meyer_cpu, 2)} |")
        print(f"| {e} |{cells}")
    if igl_s is not None:
        wall, rss, cpu = igl_process
        print(f"| libigl process (read, principal_curvature(radius={args.igl_radius}), np.savez) "
              f"| {wall:.2f} | {rss:.0f} | | {cpu:.2f} | |")
        print(f"| igl.principal_curvature(radius={args.igl_radius}) call alone | {igl_s:.2f} | | | "
              f"{igl_cpu:.2f} | |")
        for mode, (f_wall, f_cpu, _, _) in function.items():
            print(f"| jet_function, {mode} (topology + apply_estimator) | {f_wall:.2f} | | | "
                  f"{f_cpu:.2f} | |")
        _, _, median_jet, jet_radius = function["parallel"]
        print(f"median neighbourhood: jet radius {jet_radius} h {median_jet} vertices; libigl "
              f"{args.igl_radius} rings {igl_rings} vertices (the centre included in both)")
        for b in binaries:
            wall, _, cpu = best[(b, "jet")]
            print(f"{b}: jet process / libigl process: {ratio(wall, igl_process[0])} by wall, "
                  f"{ratio(cpu, igl_process[2])} by CPU time")
            print(f"{b}: jet CLI process / libigl call alone (the old measure): "
                  f"{ratio(wall, igl_s)} by wall, {ratio(cpu, igl_cpu)} by CPU time")
        for mode, (f_wall, f_cpu, _, _) in function.items():
            print(f"jet function ({mode}, this tree's build) / libigl call: "
                  f"{ratio(f_wall, igl_s)} by wall, {ratio(f_cpu, igl_cpu)} by CPU time")


def generated_sphere(levels):
    """``target/bench/sphere{levels}.obj``, generated by ``beltrami generate`` unless it exists."""
    out_dir = os.path.join(ROOT, "target", "bench")
    os.makedirs(out_dir, exist_ok=True)
    sphere = os.path.join(out_dir, f"sphere{levels}.obj")
    if not os.path.exists(sphere):
        subprocess.run([EXE, "generate", "-o", sphere, "sphere", "--levels", str(levels)],
                       check=True)
    return sphere


def ratio(numerator, denominator, digits=3):
    """``numerator / denominator`` to ``digits`` places, ``n/a`` where the denominator is 0 (a
    time below ``/usr/bin/time``'s 10 ms)."""
    return f"{numerator / denominator:.{digits}f}" if denominator > 0 else "n/a"


def function_pairs(levels, igl_radius, jet_radius, pairs):
    """Prints ``pairs`` alternated timings of ``igl.principal_curvature`` (best of two calls)
    and of ``jet_function`` (best of two rounds, serial and parallel; ``jet_radius`` in ``h``,
    ``None`` for the default) on the generated sphere, each pair's ratios, and their median and
    range."""
    import statistics

    import igl

    v, f = igl.read_triangle_mesh(generated_sphere(levels))
    exe = jet_function_exe()
    print(f"sphere, {levels} levels; {os.cpu_count()} CPUs; {pairs} alternated pairs; load "
          f"average {', '.join(f'{x:.2f}' for x in os.getloadavg())} (1, 5, 15 min)")
    print(f"median neighbourhood: libigl {igl_radius} rings "
          f"{median_ring_size(f, v.shape[0], igl_radius)} vertices (the centre included; the "
          "jet's is in each pair's row)")
    print("| pair | libigl call: wall s | CPU s | jet serial: wall s | / libigl | CPU s | "
          "/ libigl by CPU | jet both cores: wall s | / libigl by wall | CPU s | "
          "/ libigl by CPU | jet radius h, median neighbourhood |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    ratios = {"serial": [], "serial CPU": [], "parallel wall": [], "parallel CPU": []}
    for pair in range(1, pairs + 1):
        igl_wall = igl_cpu = float("inf")
        for _ in range(2):
            t0, c0 = time.perf_counter(), time.process_time()
            igl.principal_curvature(v, f, radius=igl_radius)
            igl_wall = min(igl_wall, time.perf_counter() - t0)
            igl_cpu = min(igl_cpu, time.process_time() - c0)
        jet = jet_function(levels, 2, jet_radius, exe)
        (s_wall, s_cpu, _, _), (p_wall, p_cpu, median, radius) = jet["serial"], jet["parallel"]
        ratios["serial"].append(s_wall / igl_wall)
        ratios["serial CPU"].append(s_cpu / igl_cpu)
        ratios["parallel wall"].append(p_wall / igl_wall)
        ratios["parallel CPU"].append(p_cpu / igl_cpu)
        print(f"| {pair} | {igl_wall:.2f} | {igl_cpu:.2f} | {s_wall:.3f} | "
              f"{s_wall / igl_wall:.3f} | {s_cpu:.3f} | {s_cpu / igl_cpu:.3f} | "
              f"{p_wall:.3f} | {p_wall / igl_wall:.3f} | "
              f"{p_cpu:.3f} | {p_cpu / igl_cpu:.3f} | {radius}, {median} |", flush=True)
    for name, values in ratios.items():
        print(f"jet {name} / libigl: median {statistics.median(values):.3f}, range "
              f"{min(values):.3f} to {max(values):.3f}, at most 0.1 in "
              f"{sum(r <= 0.1 for r in values)} of {len(values)}")


def jet_function_exe():
    """The path of ``benches/jet_function.rs``'s executable, built (release) here."""
    build = subprocess.run(["cargo", "build", "--release", "--bench", "jet_function",
                            "--message-format=json"], check=True, capture_output=True,
                           text=True, cwd=ROOT)
    return next(m["executable"] for m in map(json.loads, build.stdout.splitlines())
                if m.get("reason") == "compiler-artifact" and m.get("executable")
                and m["target"]["name"] == "jet_function")


def jet_function(levels, rounds, radius=None, exe=None):
    """``{mode: (wall s, CPU s, median neighbourhood, radius in h)}`` of
    ``benches/jet_function.rs``, serial and parallel, at ``radius`` (in ``h``; ``None``: the
    jet's default), built (release) and run here (``exe``: already built)."""
    exe = exe or jet_function_exe()
    radius_arg = [] if radius is None else [str(radius)]
    run = subprocess.run([exe, str(levels), str(rounds)] + radius_arg, check=True,
                         capture_output=True, text=True, cwd=ROOT)
    out = {}
    for line in run.stdout.splitlines():
        fields = line.split()
        if fields[:1] == ["jet_function"]:
            values = dict(x.split("=") for x in fields[2:])
            out[fields[1]] = (float(values["wall_s"]), float(values["cpu_s"]),
                              int(values["median_neighbourhood"]), values["radius_h"])
    return out


def median_ring_size(faces, vertex_count, rings):
    """The median count of vertices within ``rings`` edges of a vertex (itself included)."""
    import numpy as np
    import scipy.sparse as sp

    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    adjacency = sp.coo_matrix((np.ones(len(i), dtype=np.int8), (i, j)),
                              shape=(vertex_count, vertex_count)).tocsr()
    adjacency = ((adjacency + adjacency.T) > 0).astype(np.int32)
    reach = sp.identity(vertex_count, dtype=np.int32, format="csr")
    for _ in range(rings):
        reach = ((reach + reach @ adjacency) > 0).astype(np.int32)
    return int(np.median(np.diff(reach.indptr)))


def cpu_seconds(time_v_stderr):
    """User + system seconds from ``/usr/bin/time -v``'s report."""
    user = re.search(r"User time \(seconds\): (\S+)", time_v_stderr).group(1)
    system = re.search(r"System time \(seconds\): (\S+)", time_v_stderr).group(1)
    return float(user) + float(system)


if __name__ == "__main__":
    sys.exit(main())
