#!/usr/bin/env python3
"""Load benchmark: the probe's load of issue 26 against a fresh release server, in rounds.

A benchmark, not a test: prints a Markdown table and writes the raw figures to
``OUT/load.json`` (``OUT`` defaults to ``bench-out/``, ignored by git).

``--connections`` (16) keep-alive connections each POST to ``/v1/curvature`` in a loop, for
``--seconds`` (20) per round, ``--rounds`` (3) rounds: small meshes (the 1,026-vertex sphere,
``beltrami generate sphere --levels 4``, 88 kB OBJ), and every ``--large-every``-th request
of a connection (50) a 102,400-vertex torus (``beltrami generate torus --nu 320 --nv 320``,
about 9 MB OBJ); JSON results, read whole. Per round: requests/s (answered 200), the p50 and
p99 latency of the small requests, the statuses that were not 200, and the server's RSS
(``VmRSS`` of ``/proc/PID/status``) at the end of the round; after the last round the server
idles ``--idle`` seconds (10) and its RSS is read again. The goal: every round within 10 % of
the first (a fresh server) and RSS back near its baseline after idle.

Usage: ``python3 benches/load.py [--rounds 3] [--seconds 20] [--connections 16]
[--large-every 50] [--idle 10] [--out bench-out] [-- SERVER FLAGS...]`` (build first:
``cargo build --release``). Load generator and server share the machine.
"""

import argparse
import http.client
import json
import os
import sys
import threading
import time

from release_server import ROOT, generated_mesh, rss_bytes, start


def connection_loop(port, small, large, large_every, stop, record):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
    n = 0
    while not stop.is_set():
        n += 1
        is_large = large_every > 0 and n % large_every == 0
        body = large if is_large else small
        start = time.perf_counter()
        try:
            conn.request("POST", "/v1/curvature", body=body,
                         headers={"Content-Type": "model/obj", "Accept": "application/json"})
            r = conn.getresponse()
            r.read()
            status = r.status
            if r.getheader("connection", "").lower() == "close":
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
        except (OSError, http.client.HTTPException):
            status = "error"
            conn.close()
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
        record(is_large, status, time.perf_counter() - start)
    conn.close()


def round_once(port, small, large, args):
    lock = threading.Lock()
    results = []

    def record(is_large, status, seconds):
        with lock:
            results.append((is_large, status, seconds))

    stop = threading.Event()
    threads = [threading.Thread(target=connection_loop,
                                args=(port, small, large, args.large_every, stop, record))
               for _ in range(args.connections)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    time.sleep(args.seconds)
    stop.set()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - start
    ok = [r for r in results if r[1] == 200]
    small_times = sorted(s for large_, st, s in results if st == 200 and not large_)
    others = {}
    for _, st, _ in results:
        if st != 200:
            others[str(st)] = others.get(str(st), 0) + 1
    p = lambda q: small_times[min(len(small_times) - 1, int(q * len(small_times)))] * 1e3
    return {
        "seconds": elapsed,
        "ok": len(ok),
        "large_ok": sum(1 for r in ok if r[0]),
        "rps": len(ok) / elapsed,
        "p50_ms": p(0.5) if small_times else None,
        "p99_ms": p(0.99) if small_times else None,
        "not_200": others,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20)
    ap.add_argument("--connections", type=int, default=16)
    ap.add_argument("--large-every", type=int, default=50)
    ap.add_argument("--idle", type=float, default=10)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench-out"))
    ap.add_argument("server_flags", nargs="*")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    small = generated_mesh(args.out, "sphere4.obj", ["sphere", "--levels", "4"])
    large = generated_mesh(args.out, "torus320.obj", ["torus", "--nu", "320", "--nv", "320"])
    server, port = start(args.server_flags)
    rounds = []
    try:
        baseline = rss_bytes(server.pid)
        for i in range(args.rounds):
            r = round_once(port, small, large, args)
            r["rss_bytes"] = rss_bytes(server.pid)
            r["hwm_bytes"] = rss_bytes(server.pid, "VmHWM")
            rounds.append(r)
            print(f"round {i + 1}: {r['rps']:.0f} requests/s, p99 {r['p99_ms']:.1f} ms, "
                  f"RSS {r['rss_bytes'] / 2**20:.0f} MiB", file=sys.stderr)
        time.sleep(args.idle)
        idle_rss = rss_bytes(server.pid)
    finally:
        server.terminate()
        server.wait()
    first = rounds[0]["rps"]
    print(f"Server flags: {' '.join(args.server_flags) or '(defaults)'}; {args.connections} "
          f"connections, {args.seconds:.0f} s rounds, 1 in {args.large_every} requests a "
          f"102,400-vertex torus. RSS at start {baseline / 2**20:.0f} MiB.\n")
    print("| round | requests/s (200) | vs round 1 | large answered | p50 small | p99 small | "
          "not 200 | RSS after | peak RSS |")
    print("|---:|---:|---:|---:|---:|---:|---|---:|---:|")
    for i, r in enumerate(rounds):
        print(f"| {i + 1} | {r['rps']:.0f} | {r['rps'] / first:.2f} | {r['large_ok']} | "
              f"{r['p50_ms']:.1f} ms | {r['p99_ms']:.1f} ms | {r['not_200'] or '-'} | "
              f"{r['rss_bytes'] / 2**20:.0f} MiB | {r['hwm_bytes'] / 2**20:.0f} MiB |")
    print(f"\nRSS after {args.idle:.0f} s idle: {idle_rss / 2**20:.0f} MiB "
          f"(start {baseline / 2**20:.0f} MiB).")
    with open(os.path.join(args.out, "load.json"), "w") as f:
        json.dump({"args": vars(args), "baseline_rss": baseline, "idle_rss": idle_rss,
                   "rounds": rounds}, f, indent=1)


if __name__ == "__main__":
    main()
