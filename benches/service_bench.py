#!/usr/bin/env python3
"""Service benchmark: the engine, the CLI and the HTTP service on the same files, same run.

A benchmark, not a test: it prints Markdown tables and writes the raw figures to
``OUT/service_bench.json`` (``OUT`` defaults to ``bench-out/``, which git ignores).

1. Engine vs CLI. For each file (the octahedron sphere of ``--levels``, by default 9 levels =
   1,048,578 vertices, written by ``beltrami generate sphere`` as OBJ, and converted by
   ``beltrami curvature sphere.obj -o sphere.glb`` to a GLB):
   ``examples/stage_timings --mesh FILE --json`` gives the engine's in-process time (weld,
   topology, per-vertex pass, summary; best of 5, file read before timing) and that of the
   whole request without HTTP (read + analyse + ``.npz``), and
   ``target/release/beltrami curvature FILE -o OUT.npz`` the whole process under
   ``/usr/bin/time -v`` (wall time and peak RSS). The difference is parsing, writing the
   ``.npz`` and process start.
2. HTTP vs CLI. The same files POSTed to ``/v1/curvature`` of the release server (started on a
   free loopback port) with ``curl --data-binary @FILE``, ``Content-Type: model/gltf-binary``
   (or ``model/obj``) and ``Accept: application/x-npz``, written to a file like the CLI's
   output; CLI and HTTP runs alternate. The server's own metrics split each request into the
   job (read + analyse), the rest of the handler (body collection, hand-off, rendering) and
   the transfer of the result. Both outputs are compared byte for byte.
3. Throughput. ``wrk`` (``apt-get install wrk``) with many connections POSTing a small sphere
   (``--small-level``, default 4: 1,026 vertices, 2,048 faces) as OBJ, JSON result; load
   generator and server share the machine. Reports requests/s, latency percentiles, and every
   error and non-200 response (counted by the server) and the server's CPU time per request,
   against what the cores could do in-process on the same mesh (``stage_timings``: cores /
   serial time, of the analysis alone and of read + analyse + JSON) and sequential CLI runs.

Usage: ``python3 benches/service_bench.py [--levels 9] [--reps 5] [--connections 16,64,256]
[--duration 10] [--parts large,throughput] [--out bench-out] [--no-build]``.
"""

import argparse
import json
import os
import platform
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(ROOT, "target", "release", "beltrami")
STAGES = os.path.join(ROOT, "target", "release", "examples", "stage_timings")

WRK_SCRIPT = r"""
-- POSTs one mesh file. No response() callback: it would copy every body into Lua and take
-- CPU from the server on a 2-core machine; statuses are counted by the server's metrics.
local path = os.getenv("BELTRAMI_BENCH_BODY")
local f = assert(io.open(path, "rb"))
wrk.method = "POST"
wrk.body = f:read("*a")
f:close()
wrk.headers["Content-Type"] = os.getenv("BELTRAMI_BENCH_TYPE") or "model/obj"
wrk.headers["Accept"] = "application/json"

function done(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'WRK_JSON {"requests": %d, "duration_us": %d, "bytes": %d, ' ..
    '"errors": {"connect": %d, "read": %d, "write": %d, "status": %d, "timeout": %d}, ' ..
    '"latency_us": {"mean": %.1f, "p50": %d, "p90": %d, "p99": %d, "p999": %d, "max": %d}}\n',
    summary.requests, summary.duration, summary.bytes,
    e.connect, e.read, e.write, e.status, e.timeout,
    latency.mean, latency:percentile(50), latency:percentile(90), latency:percentile(99),
    latency:percentile(99.9), latency.max))
end
"""


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT, **kw)


def machine():
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), "")
        with open("/proc/meminfo") as f:
            mem_kib = int(next(l for l in f if l.startswith("MemTotal")).split()[1])
    except (OSError, StopIteration, ValueError):
        mem_kib = 0
    return {
        "cpus": os.cpu_count(),
        "cpu": cpu,
        "memory_gib": round(mem_kib / 1024 / 1024, 1),
        "kernel": platform.release(),
        "loadavg_at_start": os.getloadavg(),
    }


def timed(cmd, env=None):
    """Wall seconds (perf_counter around the process) and peak RSS (MiB, /usr/bin/time -v)."""
    start = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True, cwd=ROOT,
                       env=env)
    wall = time.perf_counter() - start
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed: {p.stderr[-2000:]}")
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1)) / 1024
    return wall, rss, p.stdout


def stats(xs):
    return {"min": min(xs), "median": statistics.median(xs), "max": max(xs), "runs": xs}


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """The release binary as `beltrami serve` on a free loopback port."""

    def __init__(self, flags, log_path):
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.flags = ["--bind", f"127.0.0.1:{self.port}"] + flags
        self.log = open(log_path, "w")
        self.proc = subprocess.Popen([EXE, "serve"] + self.flags, stdout=self.log,
                                     stderr=subprocess.STDOUT, cwd=ROOT)
        deadline = time.time() + 30
        while True:
            try:
                with urllib.request.urlopen(self.base + "/readyz", timeout=1) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if self.proc.poll() is not None or time.time() > deadline:
                raise RuntimeError(f"server did not start; see {log_path}")
            time.sleep(0.05)

    def metrics_text(self):
        """The body of GET /metrics (the Prometheus text format)."""
        with urllib.request.urlopen(self.base + "/metrics", timeout=10) as r:
            return r.read().decode()

    def metric_matches(self, pattern):
        """The `re.match` of `pattern` on each line of /metrics that it matches, in order."""
        matches = (re.match(pattern, line) for line in self.metrics_text().splitlines())
        return [m for m in matches if m]

    def metrics(self):
        """Every `*_seconds_sum` and `*_seconds_count`: (name, labels) -> value."""
        pattern = r'^(beltrami_\w+_seconds_(?:sum|count))\{([^}]*)\} (\S+)$'
        return {(m.group(1), m.group(2)): float(m.group(3)) for m in self.metric_matches(pattern)}

    def post_statuses(self):
        """Responses to POST /v1/curvature so far, by status (the server's own count)."""
        out = {}
        for m in self.metric_matches(r'^beltrami_http_requests_total\{([^}]*)\} (\S+)$'):
            labels = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
            if labels.get("method") == "POST" and labels.get("route") == "/v1/curvature":
                out[labels["status"]] = out.get(labels["status"], 0) + int(float(m.group(2)))
        return out

    def wait_idle(self, timeout=60):
        """Waits until no job is queued (requests a finished load run left behind)."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            depth = re.search(r"^beltrami_queue_depth (\S+)$", self.metrics_text(), re.M)
            if depth is None or float(depth.group(1)) == 0:
                time.sleep(0.5)  # and the last running jobs finish
                return
            time.sleep(0.1)

    def cpu_s(self):
        """User + system CPU seconds the server has used so far."""
        with open(f"/proc/{self.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def peak_rss_mib(self):
        with open(f"/proc/{self.proc.pid}/status") as f:
            return int(next(l for l in f if l.startswith("VmHWM")).split()[1]) / 1024

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


def metric_delta(before, after, name, labels):
    key_sum, key_count = (name + "_sum", labels), (name + "_count", labels)
    n = after.get(key_count, 0) - before.get(key_count, 0)
    return (after.get(key_sum, 0) - before.get(key_sum, 0)) / n if n else None


def http_post(base, path, body_file, content_type, out_file):
    """Wall seconds of one curl POST (the whole client process, like the CLI's)."""
    cmd = ["curl", "-sS", "--fail", "-o", out_file, "-w", "%{http_code}",
           "--data-binary", "@" + body_file, "-H", "Content-Type: " + content_type,
           "-H", "Accept: application/x-npz", base + path]
    start = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    if p.returncode != 0 or p.stdout.strip() != "200":
        raise RuntimeError(f"POST failed ({p.stdout.strip()}): {p.stderr[-500:]}")
    return wall


def same_bytes(a, b):
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            x, y = fa.read(1 << 20), fb.read(1 << 20)
            if x != y:
                return False
            if not x:
                return True


def ensure_wrk():
    if shutil.which("wrk"):
        return True
    print("wrk not found: trying apt-get install -y wrk", file=sys.stderr)
    subprocess.run(["apt-get", "install", "-y", "-qq", "wrk"], capture_output=True)
    return shutil.which("wrk") is not None


def wrk(base, body_file, connections, duration, script_path, threads=2):
    env = dict(os.environ, BELTRAMI_BENCH_BODY=body_file, BELTRAMI_BENCH_TYPE="model/obj")
    cmd = ["wrk", "-t", str(min(threads, connections)), "-c", str(connections), "-d",
           f"{duration}s", "--timeout", "30s", "--latency", "-s", script_path,
           base + "/v1/curvature"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    if p.returncode != 0:
        raise RuntimeError(f"wrk failed: {p.stderr[-1000:]}")
    line = next(l for l in p.stdout.splitlines() if l.startswith("WRK_JSON "))
    result = json.loads(line[len("WRK_JSON "):])
    result["requests_per_s"] = result["requests"] / (result["duration_us"] / 1e6)
    result["command"] = " ".join(cmd)
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, default=9, help="sphere levels of the large files")
    ap.add_argument("--small-level", type=int, default=4, help="sphere levels of the wrk mesh")
    ap.add_argument("--reps", type=int, default=5, help="alternating CLI / HTTP runs per file")
    ap.add_argument("--connections", default="16,64,256", help="wrk connection counts")
    ap.add_argument("--duration", type=int, default=10, help="seconds per wrk run")
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--parts", default="large,throughput",
                    help="which parts to run: large (engine, CLI, HTTP on the big files), throughput")
    ap.add_argument("--no-build", action="store_true")
    args = ap.parse_args()
    out = os.path.join(ROOT, args.out)
    os.makedirs(out, exist_ok=True)
    if not args.no_build:
        run(["cargo", "build", "--release", "--bin", "beltrami", "--example", "stage_timings"])
    info = {"machine": machine(), "levels": args.levels, "reps": args.reps}

    # The files.
    level = args.levels
    obj = os.path.join(out, f"sphere{level}.obj")
    glb = os.path.join(out, f"sphere{level}.glb")
    small = os.path.join(out, f"sphere{args.small_level}.obj")
    for lv, path in [(level, obj), (args.small_level, small)]:
        if not os.path.exists(path):
            run([EXE, "generate", "sphere", "--levels", str(lv), "-o", path])
    if not os.path.exists(glb):
        # POSITION, NORMAL, _MEAN_CURVATURE and COLOR_0, u32 indices: a typical viewer GLB.
        run([EXE, "curvature", obj, "-o", glb, "--quantities", "mean_curvature"])
    files = [("GLB", glb, "model/gltf-binary"), ("OBJ", obj, "model/obj")]

    parts = set(args.parts.split(","))
    info["large"], info["throughput"] = {}, {}
    if "large" in parts:
        large_part(info, out, files, args.reps)
    if "throughput" in parts:
        throughput_part(info, out, args, small)
    info["machine"]["loadavg_at_end"] = os.getloadavg()
    with open(os.path.join(out, "service_bench.json"), "w") as f:
        json.dump(info, f, indent=2)
    report(info)


def large_part(info, out, files, reps):
    # 1. Engine in-process on each file.
    engine = {}
    for name, path, _ in files:
        engine[name] = json.loads(run([STAGES, "--mesh", path, "--json"]).stdout)
    info["loadavg_before_large"] = os.getloadavg()

    # 2. CLI and HTTP, alternating, on the same files.
    server_flags = ["--body-limit-bytes", str(1 << 30), "--max-vertices", "20000000",
                    "--max-faces", "40000000", "--result-memory-bytes", str(2 << 30)]
    server = Server(server_flags, os.path.join(out, "service_bench_server.log"))
    large = {}
    try:
        for name, path, content_type in files:
            cli_out = os.path.join(out, f"cli_{name.lower()}.npz")
            http_out = os.path.join(out, f"http_{name.lower()}.npz")
            cli, rss, http, job, handler = [], [], [], [], []
            for _ in range(reps):
                wall, peak, _ = timed([EXE, "curvature", path, "-o", cli_out])
                cli.append(wall)
                rss.append(peak)
                before = server.metrics()
                http.append(http_post(server.base, "/v1/curvature", path, content_type, http_out))
                after = server.metrics()
                job.append(metric_delta(before, after, "beltrami_job_duration_seconds",
                                        'outcome="succeeded"'))
                handler.append(metric_delta(before, after, "beltrami_http_request_duration_seconds",
                                            'method="POST",route="/v1/curvature"'))
            e = engine[name]
            large[name] = {
                "file": os.path.relpath(path, ROOT),
                "file_bytes": os.path.getsize(path),
                "output_bytes": os.path.getsize(cli_out),
                "vertices": e["vertices"],
                "faces": e["faces"],
                "engine_parallel_s": e["parallel"]["full_analysis_s"],
                "engine_serial_s": e["serial"]["full_analysis_s"],
                "request_npz_parallel_s": e["parallel"]["request_npz_s"],
                "cli_s": stats(cli),
                "cli_peak_rss_mib": max(rss),
                "http_s": stats(http),
                "server_job_s": stats(job),
                "server_handler_s": stats(handler),
                "same_output": same_bytes(cli_out, http_out),
                "cli_command": f"target/release/beltrami curvature {os.path.relpath(path, ROOT)} "
                               f"-o {os.path.relpath(cli_out, ROOT)}",
                "http_command": f"curl -sS -o {os.path.relpath(http_out, ROOT)} --data-binary "
                                f"@{os.path.relpath(path, ROOT)} -H 'Content-Type: {content_type}' "
                                f"-H 'Accept: application/x-npz' {server.base}/v1/curvature",
            }
        large_server_rss = server.peak_rss_mib()
    finally:
        server.stop()
    info["server_flags"] = server_flags
    info["large"] = large
    info["large_server_peak_rss_mib"] = large_server_rss



def throughput_part(info, out, args, small):
    # 3. Throughput on the small mesh.
    small_engine = json.loads(run([STAGES, "--mesh", small, "--json"]).stdout)
    small_out = os.path.join(out, "cli_small.json")
    cli_small = [timed([EXE, "curvature", small, "-o", small_out])[0] for _ in range(10)]
    load = {"file": os.path.relpath(small, ROOT), "file_bytes": os.path.getsize(small),
            "vertices": small_engine["vertices"], "faces": small_engine["faces"],
            "engine_serial_s": small_engine["serial"]["full_analysis_s"],
            "engine_parallel_s": small_engine["parallel"]["full_analysis_s"],
            "cli_s": stats(cli_small), "runs": []}
    cores = os.cpu_count() or 1
    load["engine_rate_per_s"] = cores / load["engine_serial_s"]
    load["cli_rate_per_s"] = 1 / load["cli_s"]["median"]
    # What a request computes without HTTP (read + analyse + JSON), on one thread; `cores` of
    # them at once is the most a server could answer.
    load["request_serial_s"] = small_engine["serial"]["request_json_s"]
    load["request_rate_per_s"] = cores / load["request_serial_s"]
    if ensure_wrk():
        script = os.path.join(out, "service_bench_post.lua")
        with open(script, "w") as f:
            f.write(WRK_SCRIPT)
        connections = [int(c) for c in args.connections.split(",") if c]
        # Default settings first; then, where the default queue (64) is smaller than the number
        # of clients, a server sized for them: every client has at most one request in flight,
        # so a queue of `connections` jobs never overflows.
        configs = [("default", [])]
        big = max(connections)
        if big > 64:
            configs.append((f"--queue-capacity {big}", ["--queue-capacity", str(big)]))
        for label, flags in configs:
            server = Server(flags, os.path.join(out, "service_bench_wrk_server.log"))
            try:
                for c in connections:
                    if label != "default" and c <= 64:
                        continue
                    server.wait_idle()
                    before, cpu0 = server.post_statuses(), server.cpu_s()
                    r = wrk(server.base, small, c, args.duration, script)
                    after, cpu1 = server.post_statuses(), server.cpu_s()
                    server.wait_idle()
                    settled = server.post_statuses()
                    # Answers during the run, and those still in flight when wrk stopped.
                    r["server_statuses"] = {k: after.get(k, 0) - before.get(k, 0)
                                            for k in after if after.get(k, 0) != before.get(k, 0)}
                    r["not_200"] = sum(v for k, v in r["server_statuses"].items() if k != "200")
                    ok = r["server_statuses"].get("200", 0)
                    r["ok_per_s"] = ok / (r["duration_us"] / 1e6)
                    r["server_cpu_ms_per_ok"] = 1e3 * (cpu1 - cpu0) / ok if ok else None
                    r["loadavg_1m_after"] = os.getloadavg()[0]
                    r["after_stop_statuses"] = {k: settled.get(k, 0) - after.get(k, 0)
                                                for k in settled
                                                if settled.get(k, 0) != after.get(k, 0)}
                    r.update({"connections": c, "server": label})
                    load["runs"].append(r)
                load.setdefault("server_peak_rss_mib", {})[label] = server.peak_rss_mib()
            finally:
                server.stop()
    else:
        print("wrk is not available: skipping the throughput runs", file=sys.stderr)
    info["throughput"] = load


def report(info):
    m = info["machine"]
    print(f"Machine: {m['cpus']} vCPU ({m['cpu']}), {m['memory_gib']} GiB; load average at "
          f"start {m['loadavg_at_start'][0]:.2f}, at end {m['loadavg_at_end'][0]:.2f}")
    print()
    if info["large"]:
        report_large(info)
    if info["throughput"]:
        report_throughput(info)


def report_large(info):
    print("| file | vertices | engine | read + engine + .npz in-process | CLI whole process | "
          "CLI / engine | CLI peak RSS | HTTP round trip | HTTP / CLI | same bytes |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, r in info["large"].items():
        cli, http = r["cli_s"]["median"], r["http_s"]["median"]
        print(f"| {name} {r['file_bytes'] / 1e6:.0f} MB | {r['vertices']:,} | "
              f"{r['engine_parallel_s']:.3f} s | {r['request_npz_parallel_s']:.3f} s | {cli:.3f} s | "
              f"{cli / r['engine_parallel_s']:.2f}x | {r['cli_peak_rss_mib']:.0f} MiB | "
              f"{http:.3f} s | {http / cli:.2f}x | {'yes' if r['same_output'] else 'NO'} |")
    print()
    print(f"Medians of {info['reps']} alternating runs (min: "
          + "; ".join(f"{n} CLI {r['cli_s']['min']:.3f} s, HTTP {r['http_s']['min']:.3f} s, "
                      f"{r['http_s']['min'] / r['cli_s']['min']:.2f}x"
                      for n, r in info["large"].items()) + ").")
    for name, r in info["large"].items():
        job, handler, http = (r["server_job_s"]["median"], r["server_handler_s"]["median"],
                              r["http_s"]["median"])
        print(f"- {name}: server job (read + analyse) {job:.3f} s, rest of the handler (body, "
              f"hand-off, .npz rendering) {handler - job:.3f} s, result transfer and client "
              f"{http - handler:.3f} s; {r['output_bytes'] / 1e6:.0f} MB of .npz")
    print(f"- server peak RSS {info['large_server_peak_rss_mib']:.0f} MiB "
          f"(flags: {' '.join(info['server_flags'])})")


def report_throughput(info):
    t = info["throughput"]
    print()
    print(f"Throughput: {t['file']} ({t['vertices']:,} vertices, {t['faces']:,} faces, "
          f"{t['file_bytes'] / 1e3:.0f} kB OBJ), JSON result. Baselines (same run): engine "
          f"{t['engine_serial_s'] * 1e3:.2f} ms serial -> {t['engine_rate_per_s']:.0f} analyses/s "
          f"on {info['machine']['cpus']} cores; in-process request (read + analyse + JSON) "
          f"{t['request_serial_s'] * 1e3:.2f} ms serial -> {t['request_rate_per_s']:.0f}/s; "
          f"CLI {t['cli_s']['median'] * 1e3:.1f} ms per process -> {t['cli_rate_per_s']:.0f}/s "
          f"sequential.")
    print()
    print("| server | connections | 200s/s | vs in-process | vs engine | vs CLI | p50 | p90 | p99 | "
          "max | errors | non-200 | server CPU per 200 | load avg |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in t["runs"]:
        lat = r["latency_us"]
        errors = sum(r["errors"][k] for k in ("connect", "read", "write", "timeout"))
        cpu = r["server_cpu_ms_per_ok"]
        print(f"| {r['server']} | {r['connections']} | {r['ok_per_s']:.0f} | "
              f"{r['ok_per_s'] / t['request_rate_per_s']:.2f}x | "
              f"{r['ok_per_s'] / t['engine_rate_per_s']:.2f}x | "
              f"{r['ok_per_s'] / t['cli_rate_per_s']:.1f}x | {lat['p50'] / 1e3:.1f} ms | "
              f"{lat['p90'] / 1e3:.1f} ms | {lat['p99'] / 1e3:.1f} ms | {lat['max'] / 1e3:.1f} ms | "
              f"{errors} | {r['not_200']} {r['server_statuses'] if r['not_200'] else ''} | "
              f"{'%.2f ms' % cpu if cpu else '-'} | {r['loadavg_1m_after']:.1f} |")
    if t["runs"]:
        print()
        print("wrk command: " + t["runs"][0]["command"])


if __name__ == "__main__":
    main()
