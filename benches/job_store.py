#!/usr/bin/env python3
"""Job-store benchmark (issue 22): the in-memory store against ``--data-dir`` (SQLite) and
``--database-url`` (PostgreSQL), in one run, against fresh release servers.

A benchmark, not a test: prints Markdown tables and writes the raw figures to
``OUT/job_store.json`` (``OUT`` defaults to ``bench-out/``, ignored by git).

- **Throughput**: ``--connections`` (4) keep-alive connections POST the 1,026-vertex sphere
  (``beltrami generate sphere --levels 4``, 88 kB OBJ) to ``/v1/curvature`` for ``--seconds``
  (10) per store: *sync* (answered 200 within the wait: no store write) and *async*
  (``Prefer: respond-async``: recorded before the 202, then polled every 5 ms until it
  finished, then its result fetched); jobs per second, and each store's ratio to the memory
  store's figure of the same run (goals: 0.8x sync, 0.5x async).
- **Recovery**: ``--jobs`` (1000) jobs submitted async to a server whose jobs sleep 60 s
  first (the hidden ``--debug-job-delay-ms``), the server ``kill -9``'d, a fresh one started
  on the same store: the seconds until it answers ``/healthz`` (the store read back) and until
  every job reads ``succeeded`` (the restarted server keeps the replica name, so it takes the
  interrupted jobs back at once).
- **Takeover** (PostgreSQL, two replicas): a job running on replica ``a`` (its jobs sleep 60 s),
  ``a`` ``kill -9``'d, replica ``b`` (started after the job is running) on the same database:
  the seconds from the kill until ``b`` reports the job running on ``b``, and until it
  succeeded, with ``--lease-s`` ``--lease-s`` (5; goal: the lease + at most 2 s).

PostgreSQL 15 from Debian is started in a temporary directory (as the ``postgres`` user when
run as root), with ``fsync`` on, as a production server would run it. Usage:
``python3 benches/job_store.py [--seconds 10] [--connections 4] [--jobs 1000] [--lease-s 5]
[--out bench-out]``
(build first: ``cargo build --release``; ``BELTRAMI_EXE`` names another build to measure, e.g.
a baseline copied aside). Load generator, server and database share the machine.
"""

import argparse
import glob
import http.client
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time

from release_server import EXE, ROOT, free_port, generated_mesh, start

OBJ = {"Content-Type": "model/obj", "Accept": "application/json"}


def as_postgres(args):
    return (["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []) + args


class Postgres:
    """A PostgreSQL server in a temporary directory on a free port; ``url(name)`` creates a
    database and names it."""

    def __init__(self):
        found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
        if not found:
            raise SystemExit("PostgreSQL is missing: apt-get install postgresql")
        self.bin = os.path.dirname(found[-1])
        self.dir = tempfile.mkdtemp(prefix="beltrami-bench-pg-")
        if os.geteuid() == 0:
            shutil.chown(self.dir, "postgres", "postgres")
        data = os.path.join(self.dir, "data")
        subprocess.run(as_postgres([f"{self.bin}/initdb", "-D", data, "-U", "postgres",
                                    "-A", "trust", "-E", "UTF8"]),
                       check=True, stdout=subprocess.DEVNULL)
        self.port = free_port()
        options = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1"
        subprocess.run(as_postgres([f"{self.bin}/pg_ctl", "-D", data, "-l",
                                    os.path.join(self.dir, "log"), "-o", options, "-w",
                                    "start"]), check=True, stdout=subprocess.DEVNULL)
        self.data = data

    def url(self, name):
        subprocess.run([f"{self.bin}/createdb", "-h", "127.0.0.1", "-p", str(self.port),
                        "-U", "postgres", name], check=True)
        return f"postgres://postgres@127.0.0.1:{self.port}/{name}"

    def stop(self):
        subprocess.run(as_postgres([f"{self.bin}/pg_ctl", "-D", self.data, "-m", "fast",
                                    "stop"]), stdout=subprocess.DEVNULL)
        shutil.rmtree(self.dir, ignore_errors=True)


def request(conn, method, path, body=None, headers=None):
    conn.request(method, path, body=body, headers=headers or {})
    r = conn.getresponse()
    return r.status, r.getheader("location"), r.read()


def run_async_job(conn, body):
    status, location, _ = request(conn, "POST", "/v1/curvature", body,
                                  {**OBJ, "Prefer": "respond-async"})
    if status != 202:
        return status
    while True:
        _, _, doc = request(conn, "GET", location)
        state = json.loads(doc)["status"]
        if state not in ("queued", "running"):
            break
        time.sleep(0.005)
    status, _, _ = request(conn, "GET", location + "/result", headers={"Accept": "application/json"})
    return status


def throughput(port, body, mode, seconds, connections):
    """Jobs answered 200 per second over ``seconds``, and the other statuses seen."""
    stop = threading.Event()
    lock = threading.Lock()
    counts = {}

    def loop():
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        while not stop.is_set():
            if mode == "sync":
                status, _, _ = request(conn, "POST", "/v1/curvature", body, OBJ)
            else:
                status = run_async_job(conn, body)
            with lock:
                counts[status] = counts.get(status, 0) + 1
        conn.close()

    threads = [threading.Thread(target=loop) for _ in range(connections)]
    began = time.perf_counter()
    for t in threads:
        t.start()
    time.sleep(seconds)
    stop.set()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - began
    return counts.get(200, 0) / elapsed, {k: v for k, v in counts.items() if k != 200}


def wait_healthy(port, server, limit_s=600):
    began = time.perf_counter()
    while time.perf_counter() - began < limit_s:
        if server.poll() is not None:
            raise RuntimeError("the server exited")
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            if request(conn, "GET", "/healthz")[0] == 200:
                return
        except OSError:
            time.sleep(0.02)
    raise RuntimeError("the server did not answer /healthz")


def recovery(flags, body, jobs):
    """Seconds to answer /healthz and to finish every one of ``jobs`` recovered jobs."""
    base = ["--queue-capacity", str(jobs + 10), "--max-queued-per-client", "0",
            "--max-memory-bytes", str(64 << 30), "--replica-name", "bench", *flags]
    server, port = start([*base, "--debug-job-delay-ms", "60000"])
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    locations = []
    for _ in range(jobs):
        status, location, _ = request(conn, "POST", "/v1/curvature", body,
                                      {**OBJ, "Prefer": "respond-async"})
        assert status == 202, status
        locations.append(location)
    server.send_signal(signal.SIGKILL)
    server.wait()
    port = free_port()
    began = time.perf_counter()
    server = subprocess.Popen([EXE, "serve",
                               "--bind", f"127.0.0.1:{port}", *base],
                              stderr=subprocess.DEVNULL)
    wait_healthy(port, server)
    serving = time.perf_counter() - began
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    for location in locations:
        while json.loads(request(conn, "GET", location)[2])["status"] != "succeeded":
            time.sleep(0.01)
    finished = time.perf_counter() - began
    server.terminate()
    server.wait()
    return serving, finished


def job(port, location):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    return json.loads(request(conn, "GET", location)[2])


def takeover(url, body, lease_s):
    """Seconds from ``kill -9`` of the replica running a job until another replica reports it
    running there, and until it succeeded."""
    flags = ["--database-url", url, "--lease-s", str(lease_s)]
    a, port_a = start([*flags, "--replica-name", "a", "--debug-job-delay-ms", "60000"])
    conn = http.client.HTTPConnection("127.0.0.1", port_a, timeout=60)
    status, location, _ = request(conn, "POST", "/v1/curvature", body,
                                  {**OBJ, "Prefer": "respond-async"})
    assert status == 202, status
    while job(port_a, location)["status"] != "running":
        time.sleep(0.01)
    b, port_b = start([*flags, "--replica-name", "b"])
    try:
        a.send_signal(signal.SIGKILL)
        a.wait()
        killed = time.perf_counter()
        running = None
        while True:
            doc = job(port_b, location)
            if running is None and doc["replica"] == "b":
                running = time.perf_counter() - killed
            if doc["status"] == "succeeded":
                return running, time.perf_counter() - killed, doc["attempt"]
            time.sleep(0.01)
    finally:
        b.terminate()
        b.wait()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=10)
    parser.add_argument("--connections", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=1000)
    parser.add_argument("--lease-s", type=int, default=5)
    parser.add_argument("--out", default=os.path.join(ROOT, "bench-out"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    body = generated_mesh(args.out, "sphere-4.obj", ["sphere", "--levels", "4"])
    pg = Postgres()
    scratch = tempfile.mkdtemp(prefix="beltrami-bench-store-")
    figures = {"load_average_before": os.getloadavg(), "throughput": {}, "recovery": {}}
    try:
        stores = {
            "memory": lambda name: [],
            "sqlite": lambda name: ["--data-dir", os.path.join(scratch, name)],
            "postgres": lambda name: ["--database-url", pg.url(name)],
        }
        for mode in ("sync", "async"):
            for store, flags in stores.items():
                server, port = start([*flags(f"t_{mode}"), "--max-queued-per-client", "0"])
                try:
                    rate, others = throughput(port, body, mode, args.seconds, args.connections)
                finally:
                    server.terminate()
                    server.wait()
                figures["throughput"][f"{store} {mode}"] = {"jobs_per_s": rate, "others": others}
        for store in ("sqlite", "postgres"):
            serving, finished = recovery(stores[store]("t_recovery"), body, args.jobs)
            figures["recovery"][store] = {"serving_s": serving, "all_finished_s": finished}
        running, finished, attempt = takeover(pg.url("t_takeover"), body, args.lease_s)
        figures["takeover"] = {"lease_s": args.lease_s, "running_s": running,
                               "finished_s": finished, "attempt": attempt}
    finally:
        pg.stop()
        shutil.rmtree(scratch, ignore_errors=True)
    figures["load_average_after"] = os.getloadavg()
    with open(os.path.join(args.out, "job_store.json"), "w") as f:
        json.dump(figures, f, indent=2)
    print(f"load average before {figures['load_average_before']}, "
          f"after {figures['load_average_after']}")
    print("\n| store | mode | jobs/s | ratio to memory | other statuses |\n|---|---|---:|---:|---|")
    for mode in ("sync", "async"):
        base = figures["throughput"][f"memory {mode}"]["jobs_per_s"]
        for store in stores:
            f = figures["throughput"][f"{store} {mode}"]
            ratio = f["jobs_per_s"] / base if base else float("nan")
            print(f"| {store} | {mode} | {f['jobs_per_s']:.1f} | {ratio:.2f}x | {f['others'] or ''} |")
    print(f"\n| store | {args.jobs} queued jobs: serving after | all succeeded after |\n|---|---:|---:|")
    for store, f in figures["recovery"].items():
        print(f"| {store} | {f['serving_s']:.2f} s | {f['all_finished_s']:.2f} s |")
    t = figures["takeover"]
    print(f"\n| takeover, --lease-s {t['lease_s']} | running on the survivor after | succeeded after "
          f"| attempt |\n|---|---:|---:|---:|")
    print(f"| kill -9 of the replica running the job | {t['running_s']:.2f} s "
          f"| {t['finished_s']:.2f} s | {t['attempt']} |")


if __name__ == "__main__":
    main()
