#!/usr/bin/env python3
"""Speed of the curvature estimators (``beltrami curvature --estimator``) on one mesh, in one
run, against the paper's operators and libigl's ``principal_curvature`` (quadric fit).

    python3 benches/estimator_speed.py [--levels 9] [--rounds 1] [--igl-radius 2] [--before EXE]

Generates the unit sphere with ``beltrami generate sphere --levels LEVELS`` (9: 1,048,578
vertices) unless it exists under ``target/bench/``, then times under ``/usr/bin/time -v`` the
whole process ``beltrami curvature SPHERE -o OUT.npz --estimator E`` for ``meyer`` (the full
default analysis), ``icc``, ``jet`` and ``rusinkiewicz`` at their default radii (and ``icc`` at
radius 2), ROUNDS times
each in alternation (the best wall time is kept), and libigl's
``igl.principal_curvature(V, F, radius=IGL_RADIUS)`` in-process (the call alone, not the read),
best of ROUNDS. ``BELTRAMI_EXE`` names another binary than ``target/release/beltrami``;
``--before EXE`` times a second binary (an earlier build) the same way, each estimator's runs
alternating between the two, and adds its columns. Prints a table with each estimator's ratio to
``meyer`` (of the same binary) and ``jet``'s to libigl, by wall time and by CPU time (user +
system; libigl's call by ``time.process_time``), which a busy machine inflates less: libigl's
call is single-threaded, the CLI uses every core, so under load the wall ratio swings with
who gets the cores. A benchmark, not a test: the numbers depend on the machine and its load.
"""

import argparse
import os
import re
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_libigl import ROOT, time_v  # noqa: E402

EXE = os.environ.get("BELTRAMI_EXE", os.path.join(ROOT, "target", "release", "beltrami"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, default=9)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--igl-radius", type=int, default=2, help="libigl's k-ring radius")
    ap.add_argument("--no-igl", action="store_true")
    ap.add_argument("--before", help="an earlier beltrami binary to time beside it")
    args = ap.parse_args()
    out_dir = os.path.join(ROOT, "target", "bench")
    os.makedirs(out_dir, exist_ok=True)
    sphere = os.path.join(out_dir, f"sphere{args.levels}.obj")
    if not os.path.exists(sphere):
        subprocess.run([EXE, "generate", "-o", sphere, "sphere", "--levels", str(args.levels)],
                       check=True)
    # (label, flags): every estimator at its default radius, and icc also at 2 h (its default
    # before 2026-12-23), so that builds from either side of that change compare like for like.
    runs = [(e, ["--estimator", e]) for e in ["meyer", "icc", "jet", "rusinkiewicz"]]
    runs.insert(2, ("icc, radius 2", ["--estimator", "icc", "--radius", "2"]))
    estimators = [label for label, _ in runs]
    binaries = {"after": EXE}
    if args.before:
        binaries = {"before": args.before, "after": EXE}
    best = {(b, e): (float("inf"), 0.0, 0.0) for b in binaries for e in estimators}
    out = os.path.join(out_dir, "estimator.npz")
    for _ in range(args.rounds):
        for e, flags in runs:
            for b, exe in binaries.items():
                wall, rss, _, stderr = time_v([exe, "curvature", sphere, "-o", out] + flags)
                if wall < best[(b, e)][0]:
                    best[(b, e)] = (wall, rss, cpu_seconds(stderr))
    igl_s = igl_cpu = None
    if not args.no_igl:
        import igl
        import numpy as np  # noqa: F401  (igl's arrays)

        v, f = igl.read_triangle_mesh(sphere)
        igl_s = igl_cpu = float("inf")
        for _ in range(args.rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            igl.principal_curvature(v, f, radius=args.igl_radius)
            igl_s = min(igl_s, time.perf_counter() - t0)
            igl_cpu = min(igl_cpu, time.process_time() - c0)
    print(f"sphere, {args.levels} levels; {os.cpu_count()} CPUs; best of {args.rounds}; "
          f"load average {os.getloadavg()[0]:.1f}")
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
            cells += (f" {wall:.2f} | {rss:.0f} | {wall / meyer_wall:.2f} | {cpu:.2f} "
                      f"| {cpu / meyer_cpu:.2f} |")
        print(f"| {e} |{cells}")
    if igl_s is not None:
        print(f"| igl.principal_curvature(radius={args.igl_radius}) | {igl_s:.2f} | | | "
              f"{igl_cpu:.2f} | |")
        for b in binaries:
            wall, _, cpu = best[(b, "jet")]
            print(f"{b}: jet / libigl principal_curvature: {wall / igl_s:.3f} by wall, "
                  f"{cpu / igl_cpu:.3f} by CPU time")


def cpu_seconds(time_v_stderr):
    """User + system seconds from ``/usr/bin/time -v``'s report."""
    user = re.search(r"User time \(seconds\): (\S+)", time_v_stderr).group(1)
    system = re.search(r"System time \(seconds\): (\S+)", time_v_stderr).group(1)
    return float(user) + float(system)


if __name__ == "__main__":
    sys.exit(main())
