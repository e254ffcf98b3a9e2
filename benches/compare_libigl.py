#!/usr/bin/env python3
"""Side-by-side speed of the beltrami engine and libigl, same meshes, same run.

For each octahedron sphere (levels 7, 8, 9: 65,538, 262,146 and 1,048,578 vertices) it runs

* ``examples/stage_timings`` (Rust, in-process): weld, topology, the per-vertex pass (mixed
  area, K, normals, H, K_G, k1, k2, e1, e2), summary, the full set of the speed target
  (topology + the per-vertex pass with the stiffness matrix L) and the full analysis the CLI
  runs (weld + topology + per-vertex pass + summary, no L), serial and parallel;
* ``benches/libigl_baseline.py`` on the same mesh written as OBJ: libigl's cotmatrix +
  massmatrix (Voronoi) + per_vertex_normals + gaussian_curvature (its "partial set");

and on the largest sphere the whole processes a user waits for, under ``/usr/bin/time -v``:
``beltrami curvature sphere.obj -o out.json`` against the Python script that reads the OBJ
with libigl and computes its partial set (``--whole-process``).

With ``--rounds N`` it then alternates the two on the largest sphere N more times (our full set
alone, then libigl's partial set, each best of its repeats) and prints each round's ratio and
their median: on a machine whose speed drifts, a ratio taken within one round is the honest one,
and the spread of the rounds shows how far to trust it.

Usage: ``python3 benches/compare_libigl.py [--levels 7,8,9] [--out bench-out] [--principal]
[--rounds N]`` (installs libigl with pip if it is missing). Prints a Markdown table; raw JSON goes to
``OUT/compare.json``. Figures are ratios measured in the same run on the same machine.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT, **kw)


def ensure_libigl():
    try:
        import igl  # noqa: F401
    except ImportError:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "libigl"], check=True)


def time_v(cmd):
    """Wall seconds and peak RSS (MiB) of a command under /usr/bin/time -v."""
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed: {p.stderr[-2000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", p.stderr).group(1)
    parts = [float(x) for x in wall.split(":")]
    seconds = sum(x * 60 ** i for i, x in enumerate(reversed(parts)))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1)) / 1024
    return seconds, rss, p.stdout, p.stderr


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", default="7,8,9")
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--principal", action="store_true", help="also time libigl principal_curvature")
    ap.add_argument("--rounds", type=int, default=0,
                    help="alternate the full set and libigl's partial set N more times on the largest sphere")
    args = ap.parse_args()
    levels = [int(x) for x in args.levels.split(",")]
    out = os.path.join(ROOT, args.out)
    os.makedirs(out, exist_ok=True)
    ensure_libigl()
    run(["cargo", "build", "--release", "--bin", "beltrami", "--example", "stage_timings"])
    exe = os.path.join(ROOT, "target", "release", "beltrami")
    stages_exe = os.path.join(ROOT, "target", "release", "examples", "stage_timings")
    results = []
    for level in levels:
        obj = os.path.join(out, f"sphere{level}.obj")
        if not os.path.exists(obj):
            run([exe, "generate", "sphere", "--levels", str(level), "-o", obj])
        ours = json.loads(run([stages_exe, str(level), "--json"]).stdout)
        cmd = [sys.executable, "benches/libigl_baseline.py", obj, "--json"]
        if args.principal:
            cmd.append("--principal")
        igl = json.loads(run(cmd).stdout)
        results.append({"level": level, "beltrami": ours, "libigl": igl})
    level = levels[-1]
    obj = os.path.join(out, f"sphere{level}.obj")
    json_out = os.path.join(out, f"sphere{level}.json")
    ours_wall, ours_rss, _, ours_err = time_v([exe, "curvature", obj, "-o", json_out, "--timings"])
    npz_out = os.path.join(out, f"sphere{level}.npz")
    npz_wall, npz_rss, _, npz_err = (None, None, None, None)
    if "npz" in run([exe, "curvature", "--help"]).stdout:
        npz_wall, npz_rss, _, npz_err = time_v([exe, "curvature", obj, "-o", npz_out, "--timings"])
    igl_wall, igl_rss, _, _ = time_v([sys.executable, "benches/libigl_baseline.py", "--whole-process", obj])
    whole = {
        "level": level,
        "beltrami_s": ours_wall,
        "beltrami_peak_rss_mib": ours_rss,
        "beltrami_stages": next((l for l in ours_err.splitlines() if l.startswith("read ")), ""),
        "libigl_python_s": igl_wall,
        "libigl_python_peak_rss_mib": igl_rss,
        "output_bytes": os.path.getsize(json_out),
        "beltrami_npz_s": npz_wall,
        "beltrami_npz_peak_rss_mib": npz_rss,
        "beltrami_npz_stages": next((l for l in (npz_err or "").splitlines() if l.startswith("read ")), ""),
    }
    rounds = []
    for _ in range(args.rounds):
        ours = json.loads(run([stages_exe, str(level), "--only", "full_set", "--json"]).stdout)
        igl = json.loads(run([sys.executable, "benches/libigl_baseline.py", obj, "--json"]).stdout)
        rounds.append({
            "libigl_partial_set_s": igl["partial_set_s"],
            "full_set_serial_s": ours["serial"]["full_set_s"],
            "full_set_parallel_s": ours["parallel"]["full_set_s"],
        })
    with open(os.path.join(out, "compare.json"), "w") as f:
        json.dump({"spheres": results, "whole_process": whole, "rounds": rounds}, f, indent=2)

    print("Full set (topology, L, A_mixed, K, normals, H, K_G, k1, k2, e1, e2; the speed target):")
    print()
    print("| vertices | libigl partial set (s) | beltrami full set, serial (s) | parallel (s) | "
          "Mvertices/s serial | parallel | libigl / beltrami parallel | full analysis, parallel (s) | "
          "libigl / full analysis |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in results:
        n = r["beltrami"]["vertices"]
        s = r["beltrami"]["serial"]["full_set_s"]
        p = r["beltrami"]["parallel"]["full_set_s"]
        a = r["beltrami"]["parallel"]["full_analysis_s"]
        igl = r["libigl"]["partial_set_s"]
        print(f"| {n:,} | {igl:.3f} | {s:.3f} | {p:.3f} | {n / s / 1e6:.2f} | {n / p / 1e6:.2f} | "
              f"{igl / p:.1f}x | {a:.3f} | {igl / a:.1f}x |")
    print()
    print("(full analysis: what the CLI and the service run: weld, topology, the per-vertex "
          "pass, summary; no L)")
    last = results[-1]
    print()
    print(f"Stages on {last['beltrami']['vertices']:,} vertices (ms, serial / parallel):")
    for key in ["weld_s", "topology_s", "face_terms_s", "vertex_curvatures_s", "summary_s",
                "full_set_s", "full_analysis_s", "cotan_laplacian_csr_s"]:
        print(f"- {key[:-2]}: {1e3 * last['beltrami']['serial'][key]:.1f} / "
              f"{1e3 * last['beltrami']['parallel'][key]:.1f}")
    igl = last["libigl"]
    print(f"- libigl: cotmatrix {igl['cotmatrix_s']:.3f} s, massmatrix {igl['massmatrix_s']:.3f} s, "
          f"normals {igl['normals_s']:.3f} s, gaussian {igl['gaussian_s']:.3f} s"
          + (f", principal_curvature {igl['principal_s']:.1f} s" if "principal_s" in igl else ""))
    print()
    mesh_mib = last["beltrami"]["mesh_bytes"] / 2**20
    print("Peak heap on the same mesh (the most bytes a stage had in use beyond those before it, "
          f"its outputs included), against the mesh's positions and faces ({mesh_mib:.1f} MiB):")
    for key in ["topology", "vertex_curvatures_and_laplacian", "full_set", "full_analysis"]:
        peak = last["beltrami"]["parallel"][f"{key}_peak_heap_bytes"] / 2**20
        print(f"- {key}: {peak:.1f} MiB, {peak / mesh_mib:.1f}x the mesh")
    print()
    print(f"Whole process on sphere level {level} OBJ: beltrami {whole['beltrami_s']:.2f} s "
          f"(peak {whole['beltrami_peak_rss_mib']:.0f} MiB; {whole['beltrami_stages']}; "
          f"{whole['output_bytes'] / 1e6:.0f} MB JSON) vs libigl+Python {whole['libigl_python_s']:.2f} s "
          f"(peak {whole['libigl_python_peak_rss_mib']:.0f} MiB): "
          f"{whole['libigl_python_s'] / whole['beltrami_s']:.1f}x")
    if npz_wall is not None:
        print(f"Same with .npz output: beltrami {npz_wall:.2f} s (peak {npz_rss:.0f} MiB; "
              f"{whole['beltrami_npz_stages']}): {whole['libigl_python_s'] / npz_wall:.1f}x")
    if rounds:
        print()
        print(f"Alternated rounds on sphere level {level} (full set, then libigl's partial set):")
        print()
        print("| round | libigl partial set (s) | full set serial (s) | parallel (s) | ratio parallel | ratio serial |")
        print("|---:|---:|---:|---:|---:|---:|")
        for i, r in enumerate(rounds, 1):
            igl, s, p = r["libigl_partial_set_s"], r["full_set_serial_s"], r["full_set_parallel_s"]
            print(f"| {i} | {igl:.3f} | {s:.3f} | {p:.3f} | {igl / p:.1f}x | {igl / s:.1f}x |")
        ratios = sorted(r["libigl_partial_set_s"] / r["full_set_parallel_s"] for r in rounds)
        print()
        print(f"Parallel ratio: median {statistics.median(ratios):.1f}x, "
              f"range {ratios[0]:.1f}x to {ratios[-1]:.1f}x over {len(ratios)} rounds")


if __name__ == "__main__":
    main()
