#!/usr/bin/env python3
"""Response compression benchmark: the JSON curvature result of a large sphere fetched as
identity, gzip and zstd from a fresh release server, and ``/healthz`` latency while four
compressed answers of it stream at once.

A benchmark, not a test: it prints a Markdown table and writes the raw figures to
``OUT/compression.json`` (``OUT`` defaults to ``bench-out/``, ignored by git).

The sphere (``--levels``, default 9: 1,048,578 vertices, a 369 MB JSON result) is written by
``beltrami generate sphere`` and submitted once with ``Prefer: respond-async``; its result is
then fetched ``--reps`` times per coding (alternating codings), the compressed bytes read raw
(Python decodes nothing) and timed from the request to the last byte. The goal: gzip at most
2x the identity answer's time. Then four gzip fetches of the same result run at once while a
probe asks ``/healthz`` every 10 ms; the goal is every probe under 50 ms.

Usage: ``python3 benches/compression.py [--levels 9] [--reps 3] [--out bench-out]``
(build first: ``cargo build --release``).
"""

import argparse
import http.client
import json
import os
import statistics
import threading
import time

from release_server import ROOT, generated_mesh, timed_threads
from release_server import start as start_server


def request(port, method, path, body=None, headers=None):
    """(status, headers, body bytes, seconds from the request to the last byte)."""
    start = time.perf_counter()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
    conn.request(method, path, body=body, headers=headers or {})
    r = conn.getresponse()
    data = r.read()
    elapsed = time.perf_counter() - start
    conn.close()
    return r.status, {k.lower(): v for k, v in r.getheaders()}, data, elapsed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, default=9)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench-out"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    body = generated_mesh(args.out, f"sphere{args.levels}.obj",
                          ["sphere", "--levels", str(args.levels)])
    server, port = start_server()
    try:
        status, headers, _, _ = request(port, "POST", "/v1/curvature", body,
                                        {"Content-Type": "model/obj", "Prefer": "respond-async"})
        assert status == 202, status
        location = headers["location"]
        while json.loads(request(port, "GET", location)[2])["status"] in ("queued", "running"):
            time.sleep(0.2)
        result = location + "/result"
        times = {"identity": [], "gzip": [], "zstd": []}
        sizes = {}
        for _ in range(args.reps):
            for coding in times:
                hdrs = {} if coding == "identity" else {"Accept-Encoding": coding}
                status, h, data, seconds = request(port, "GET", result, headers=hdrs)
                assert status == 200, status
                assert h.get("content-encoding", "identity") == coding, h
                times[coding].append(seconds)
                sizes[coding] = len(data)
        # /healthz while four gzip answers stream.
        probes = []
        done = threading.Event()

        def probe():
            while not done.is_set():
                probes.append(request(port, "GET", "/healthz")[3])
                time.sleep(0.01)

        fetchers = [threading.Thread(target=request, args=(port, "GET", result, None,
                                                          {"Accept-Encoding": "gzip"}))
                    for _ in range(4)]
        prober = threading.Thread(target=probe)
        prober.start()
        four = timed_threads(fetchers)
        done.set()
        prober.join()
    finally:
        server.terminate()
        server.wait()
    median = {c: statistics.median(t) for c, t in times.items()}
    print(f"| coding | bytes | ratio | median s ({args.reps} reps) | x identity |")
    print("|---|---:|---:|---:|---:|")
    for c in times:
        print(f"| {c} | {sizes[c]:,} | {sizes[c] / sizes['identity']:.3f} | {median[c]:.2f} | "
              f"{median[c] / median['identity']:.2f} |")
    probes_ms = sorted(p * 1e3 for p in probes)
    p99 = probes_ms[min(len(probes_ms) - 1, int(0.99 * len(probes_ms)))]
    print(f"\n/healthz during 4 concurrent gzip answers ({four:.1f} s): {len(probes_ms)} probes, "
          f"median {statistics.median(probes_ms):.1f} ms, p99 {p99:.1f} ms, max {probes_ms[-1]:.1f} ms")
    with open(os.path.join(args.out, "compression.json"), "w") as f:
        json.dump({"levels": args.levels, "times": times, "sizes": sizes,
                   "healthz_ms": probes_ms, "four_gzip_s": four}, f, indent=1)


if __name__ == "__main__":
    main()
