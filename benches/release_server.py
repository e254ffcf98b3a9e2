"""The fresh release server the service benchmarks start (``compression.py``, ``load.py``):
``target/release/beltrami serve`` on a free loopback port, its readiness and its memory."""

import http.client
import os
import socket
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# ``BELTRAMI_EXE`` names another build to measure (a baseline copied aside, in the same run).
EXE = os.environ.get("BELTRAMI_EXE") or os.path.join(ROOT, "target", "release", "beltrami")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(flags=()):
    """``beltrami serve`` with ``flags`` on a free port, once ``/healthz`` answers 200:
    (the process, its port). Its stderr is discarded."""
    port = free_port()
    server = subprocess.Popen([EXE, "serve", "--bind", f"127.0.0.1:{port}", *flags],
                              stderr=subprocess.DEVNULL)
    for _ in range(100):
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            conn.request("GET", "/healthz")
            if conn.getresponse().status == 200:
                return server, port
        except OSError:
            time.sleep(0.1)
    server.terminate()
    raise RuntimeError("the server did not answer /healthz within 10 s")


def timed_threads(threads):
    """Starts ``threads``, waits for them all and returns the seconds that took."""
    began = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - began


def rss_bytes(pid, key="VmRSS"):
    """``key`` (``VmRSS``, ``VmHWM``) of ``/proc/PID/status``, in bytes."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return 0


def generated_mesh(out, name, args):
    """The bytes of ``OUT/name``, written first by ``beltrami generate ARGS`` if absent."""
    path = os.path.join(out, name)
    if not os.path.exists(path):
        subprocess.run([EXE, "generate", "-o", path, *args], check=True)
    with open(path, "rb") as f:
        return f.read()
