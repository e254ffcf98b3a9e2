#!/usr/bin/env python3
"""The issue's accuracy goals, counted from a harness run's ``accuracy.json``
(``benches/accuracy/run.py`` writes it):

- the peer goal: on every irregular or noisy mesh (a row of the harness: surface, tessellation,
  noise), for H and for K, the smaller median of ``icc`` and ``jet`` (each at its default
  radius, or the runs named by ``--ours``) is at most the best peer's median (libigl's quadric,
  MeshLab's quadric, MeshLab's Taubin); a cell fails where it is above. Prints the failing
  cells, their count out of all, and the median ratio of ours to the best peer;
- regular meshes: each of ``--ours``' pooled median of H and of K on the regular group, as a
  ratio to ``meyer``'s (the goal: within 2x).

Usage: ``python3 benches/accuracy/goals.py [bench-out/accuracy/accuracy.json] [--ours icc,jet]``.
"""

import argparse
import json

import numpy as np

PEERS = ("libigl quadric", "meshlab quadric", "meshlab taubin")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("json", nargs="?", default="bench-out/accuracy/accuracy.json")
    p.add_argument("--ours", default="icc,jet", help="runs whose best counts (default icc,jet)")
    args = p.parse_args()
    with open(args.json) as f:
        result = json.load(f)
    ours = args.ours.split(",")
    meshes = {}
    for r in result["rows"]:
        key = (r["surface"], r["tessellation"], r["noise"])
        meshes.setdefault(key, {})[r["estimator"]] = r
    cells, failures, ratios = 0, [], []
    for (surface, tessellation, noise), runs in meshes.items():
        if tessellation == "regular" and noise == 0:
            continue
        for q in ["H", "K"]:
            peer = [r[q][0] for name, r in runs.items()
                    if name.startswith(PEERS) and r[q] is not None]
            mine = [runs[name][q][0] for name in ours if name in runs and runs[name][q]]
            if not peer or not mine:
                continue
            cells += 1
            best, got = min(peer), min(mine)
            ratios.append(got / best if best > 0 else np.inf)
            if got > best:
                failures.append(f"{surface} {tessellation} noise {100 * noise:g} % {q}: "
                                f"{100 * got:.3g} % against {100 * best:.3g} %")
    for line in failures:
        print("fails:", line)
    print(f"peer goal ({'/'.join(ours)}): {len(failures)} of {cells} cells fail; median ratio "
          f"to the best peer {np.median(ratios):.2f}")
    regular = {e["estimator"]: e for e in result["summary"] if e["group"] == "regular"}
    if "meyer" in regular:
        for name in ours:
            if name in regular:
                h = regular[name]["H"][0] / regular["meyer"]["H"][0]
                k = regular[name]["K"][0] / regular["meyer"]["K"][0]
                print(f"regular: {name} / meyer, pooled median H {h:.2f}x, K {k:.2f}x")


if __name__ == "__main__":
    main()
