#!/usr/bin/env python3
"""Time per smoothing step, direct against iterative solves, and against SciPy solving the
same linear system.

For each sphere level (8: 262,146 vertices; 9: 1,048,578) it runs
`examples/smooth_step_timings` (best of --runs: Beltrami's symbolic analysis, numeric
Cholesky + solve, conjugate gradients on the same system, one full implicit step with the
default solver choice and with each solver forced, one anisotropic step with LU and with
BiCGSTAB, and how far apart the direct and iterative results are), loads the system
`A = M + dt L` and right-hand side it wrote, and times `scipy.sparse.linalg.factorized(A)`
plus the solve of the three coordinate columns (best of --scipy-runs) in the same run.
Prints two tables; writes bench-out/smooth_speed.json.

    python3 benches/smooth_speed.py [--levels 8,9] [--runs 3] [--scipy-runs 3]
                                    [--scipy-timeout 1800]

SciPy runs in a child process with a wall-clock limit per level: where it does not finish,
the table reports the limit as a lower bound of its time (``> T s``) and the ratios as upper
bounds (``< r``), which is what a user waiting that long would see.
"""

import argparse
import json
import os
import subprocess
import time

import numpy as np
import scipy
import scipy.sparse
import scipy.sparse.linalg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "bench-out")


def scipy_solve(out_dir, n, runs=3):
    indptr = np.fromfile(os.path.join(out_dir, "system_indptr.u64"), dtype="<u8").astype(np.int64)
    indices = np.fromfile(os.path.join(out_dir, "system_indices.u32"), dtype="<u4").astype(np.int32)
    data = np.fromfile(os.path.join(out_dir, "system_data.f64"), dtype="<f8")
    rhs = np.fromfile(os.path.join(out_dir, "system_rhs.f64"), dtype="<f8").reshape(n, 3)
    a = scipy.sparse.csc_matrix((data, indices, indptr), shape=(n, n))  # symmetric: CSR = CSC
    best = float("inf")
    residual = None
    for _ in range(runs):
        t = time.perf_counter()
        solve = scipy.sparse.linalg.factorized(a)
        x = np.column_stack([solve(rhs[:, k]) for k in range(3)])
        best = min(best, time.perf_counter() - t)
        residual = float(np.abs(a @ x - rhs).max())
    return best, residual


def _scipy_child(queue, out_dir, n, runs):
    queue.put(scipy_solve(out_dir, n, runs))


def scipy_solve_within(out_dir, n, runs, timeout):
    """(best seconds, residual, finished): SciPy in a child process stopped after `timeout`."""
    import multiprocessing

    queue = multiprocessing.Queue()
    child = multiprocessing.Process(target=_scipy_child, args=(queue, out_dir, n, runs))
    start = time.perf_counter()
    child.start()
    child.join(timeout)
    if child.is_alive():
        child.terminate()
        child.join()
        return time.perf_counter() - start, None, False
    best, residual = queue.get()
    return best, residual, True


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="8,9")
    ap.add_argument("--runs", type=int, default=3, help="best of N for Beltrami's timings")
    ap.add_argument("--scipy-runs", type=int, default=3, help="best of N SciPy runs")
    ap.add_argument("--scipy-timeout", type=float, default=1800.0,
                    help="seconds per level before SciPy is stopped (reported as a bound)")
    args = ap.parse_args()
    subprocess.run(
        ["cargo", "build", "--release", "--example", "smooth_step_timings"], cwd=ROOT, check=True
    )
    exe = os.path.join(ROOT, "target", "release", "examples", "smooth_step_timings")
    try:
        import scikits.umfpack  # noqa: F401

        backend = "UMFPACK"
    except ImportError:
        backend = "SuperLU"
    rows = []
    for level in [int(x) for x in args.levels.split(",")]:
        out_dir = os.path.join(OUT, f"smooth_system_{level}")
        os.makedirs(out_dir, exist_ok=True)
        ours = json.loads(subprocess.run([exe, str(level), out_dir, "--runs", str(args.runs)],
                                         check=True, capture_output=True, text=True).stdout)
        t_scipy, residual, finished = scipy_solve_within(
            out_dir, ours["vertices"], args.scipy_runs, args.scipy_timeout
        )
        ours_linear = ours["symbolic_s"] + ours["factor_solve_s"]
        rows.append({**ours, "scipy_s": t_scipy, "scipy_finished": finished,
                     "scipy_runs": args.scipy_runs, "scipy_residual": residual,
                     "scipy_backend": backend, "scipy_version": scipy.__version__,
                     "ratio_linear_algebra": ours_linear / t_scipy,
                     "ratio_full_step": ours["full_step_s"] / t_scipy})
        print(json.dumps(rows[-1]), flush=True)
    print(f"SciPy {scipy.__version__} factorized ({backend}); Beltrami on "
          f"{rows[0]['threads']} threads; best of 3; the same A = M + dt L and b = M x")
    print("| vertices | Beltrami symbolic + Cholesky + solve | Beltrami full step | SciPy factorized + solve | linear algebra ratio | full step ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        bound, less = ("", "") if r["scipy_finished"] else ("> ", "< ")
        print(f"| {r['vertices']:,} | {r['symbolic_s'] + r['factor_solve_s']:.3f} s "
              f"({r['symbolic_s']:.3f} + {r['factor_solve_s']:.3f}) | {r['full_step_s']:.3f} s | "
              f"{bound}{r['scipy_s']:.3f} s | {less}{r['ratio_linear_algebra']:.3f}x | "
              f"{less}{r['ratio_full_step']:.3f}x |")
    print()
    print("One step, direct (Cholesky / LU) against iterative (CG / BiCGSTAB), best of "
          f"{rows[0]['runs']}; apart: the largest distance between the two results")
    print("| vertices | implicit direct | iterative [CG iterations] | speed-up | apart | "
          "anisotropic direct | iterative [most iterations] | speed-up | apart |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['vertices']:,} | {r['full_step_direct_s']:.3f} s | "
              f"{r['full_step_iterative_s']:.3f} s [{r['cg_iterations']}] | "
              f"{r['full_step_direct_s'] / r['full_step_iterative_s']:.1f}x | "
              f"{r['implicit_apart_h']:.1e} h | {r['anisotropic_step_direct_s']:.3f} s | "
              f"{r['anisotropic_step_iterative_s']:.3f} s [{r['anisotropic_iterations']}] | "
              f"{r['anisotropic_step_direct_s'] / r['anisotropic_step_iterative_s']:.1f}x | "
              f"{r['anisotropic_apart_h']:.1e} h |")
    with open(os.path.join(OUT, "smooth_speed.json"), "w") as f:
        json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
