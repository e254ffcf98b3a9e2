#!/usr/bin/env python3
"""Where a promised job's time goes, per store (issue 22): ``--connections`` (4) keep-alive
connections each run ``--jobs`` (300) async jobs one after another (``Prefer: respond-async``
POST of the 1,026-vertex sphere, polls every 5 ms as ``job_store.py`` does, the result
fetched), timing each step on the client and reading the job's own ``created_at`` /
``started_at`` / ``finished_at``. Prints the means per store (the first 10 jobs of each
connection left out). A benchmark, not a test; build first (``cargo build --release``;
``BELTRAMI_EXE`` names another build). Usage: ``python3 benches/job_phases.py [--jobs 300]
[--connections 4] [memory] [sqlite] [postgres]``"""

import argparse
import datetime
import http.client
import json
import os
import shutil
import statistics
import tempfile
import threading
import time

from job_store import OBJ, Postgres, request
from release_server import ROOT, generated_mesh, start, timed_threads


def seconds(stamp):
    return datetime.datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def run_jobs(port, body, jobs, rows):
    """``jobs`` async jobs in a row on one connection; appends one row of timings (s) each."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    for i in range(jobs + 10):
        t0 = time.perf_counter()
        _, location, _ = request(conn, "POST", "/v1/curvature", body,
                                 {**OBJ, "Prefer": "respond-async"})
        t1, polls = time.perf_counter(), 0
        while True:
            _, _, doc = request(conn, "GET", location)
            polls += 1
            job = json.loads(doc)
            if job["status"] not in ("queued", "running"):
                break
            time.sleep(0.005)
        t2 = time.perf_counter()
        request(conn, "GET", location + "/result", headers={"Accept": "application/json"})
        t3 = time.perf_counter()
        created, started, finished = (seconds(job[k]) for k in
                                      ("created_at", "started_at", "finished_at"))
        if i >= 10:
            rows.append({"post": t1 - t0, "polling": t2 - t1, "fetch": t3 - t2,
                         "polls": polls, "queued": started - created,
                         "running": finished - started})
    conn.close()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=300)
    parser.add_argument("--connections", type=int, default=4)
    parser.add_argument("stores", nargs="*", default=["memory", "sqlite", "postgres"])
    args = parser.parse_args()
    out = os.path.join(ROOT, "bench-out")
    os.makedirs(out, exist_ok=True)
    body = generated_mesh(out, "sphere-4.obj", ["sphere", "--levels", "4"])
    pg = Postgres() if "postgres" in args.stores else None
    scratch = tempfile.mkdtemp(prefix="beltrami-bench-phases-")
    print("| store | POST ms | polling ms | polls | fetch ms | queued ms | running ms "
          "| a job, ms | jobs/s |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    try:
        for store in args.stores:
            flags = {"memory": lambda: [],
                     "sqlite": lambda: ["--data-dir", os.path.join(scratch, "data")],
                     "postgres": lambda: ["--database-url", pg.url("phases")]}[store]()
            server, port = start([*flags, "--max-queued-per-client", "0"])
            rows = []
            threads = [threading.Thread(target=run_jobs, args=(port, body, args.jobs, rows))
                       for _ in range(args.connections)]
            elapsed = timed_threads(threads)
            server.terminate()
            server.wait()
            mean = {k: statistics.mean(r[k] for r in rows) for k in rows[0]}
            ms = {k: v * 1e3 for k, v in mean.items() if k != "polls"}
            print(f"| {store} | {ms['post']:.1f} | {ms['polling']:.1f} | {mean['polls']:.2f} "
                  f"| {ms['fetch']:.1f} | {ms['queued']:.1f} | {ms['running']:.1f} "
                  f"| {ms['post'] + ms['polling'] + ms['fetch']:.1f} "
                  f"| {len(rows) / elapsed:.0f} |", flush=True)
    finally:
        if pg:
            pg.stop()
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
