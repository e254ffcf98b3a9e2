"""Beltrami from Python: curvature as NumPy arrays, an async job, a GLB plot.

    python3 docs/clients/quickstart.py http://127.0.0.1:8080 bunny.obj [OUT_DIR]

Needs requests and numpy (trimesh to check the GLB). The test suite runs this very file
against the release server (tests/clients).
"""
import io
import sys
import time

import numpy as np
import requests

base, mesh_path = sys.argv[1], sys.argv[2]
out_dir = sys.argv[3] if len(sys.argv) > 3 else "."
mesh = open(mesh_path, "rb").read()
obj = {"Content-Type": "model/obj"}  # or application/ply, model/stl, model/gltf-binary, ...

# 1. Synchronous: the curvature as .npz, one NumPy array per field, in the file's vertex order.
r = requests.post(f"{base}/v1/curvature", data=mesh,
                  headers={**obj, "Accept": "application/x-npz"})
r.raise_for_status()
assert r.status_code == 200, "202: the job outlived the wait; poll r.headers['Location']"
arrays = np.load(io.BytesIO(r.content))
H = arrays["mean_curvature"]  # float64, shape (V,), NaN where vertex_status says why
print("vertices", H.shape[0], "mean H", np.nanmean(H),
      "statuses", sorted(set(arrays["vertex_status"].astype(str).tolist())))


# 2. Asynchronous: 202 with a job at Location; poll it, waiting Retry-After seconds between polls.
def wait_for(job_url, retry_after):
    while True:
        time.sleep(retry_after)
        poll = requests.get(job_url)
        poll.raise_for_status()
        job = poll.json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        retry_after = float(poll.headers.get("Retry-After", retry_after))


r = requests.post(f"{base}/v1/smooth?method=implicit&steps=3", data=mesh,
                  headers={**obj, "Prefer": "respond-async"})
assert r.status_code == 202, r.text
job_url = requests.compat.urljoin(base, r.headers["Location"])
job = wait_for(job_url, float(r.headers.get("Retry-After", 1)))
assert job["status"] == "succeeded", job["error"]
smoothed = requests.get(f"{job_url}/result", headers={"Accept": "model/obj"})
smoothed.raise_for_status()
open(f"{out_dir}/smooth.obj", "wb").write(smoothed.content)
print("job", job["id"], job["status"], len(smoothed.content), "bytes of OBJ")

# 3. A GLB plot: COLOR_0 shows color_by; every quantity is a custom attribute (_MEAN_CURVATURE).
r = requests.post(f"{base}/v1/curvature?color_by=gaussian_curvature", data=mesh,
                  headers={**obj, "Accept": "model/gltf-binary"})
r.raise_for_status()
assert r.headers["Content-Type"] == "model/gltf-binary", r.headers["Content-Type"]  # not a 202
open(f"{out_dir}/plot.glb", "wb").write(r.content)

import trimesh  # noqa: E402  (only to check the download)

plot = trimesh.load(f"{out_dir}/plot.glb", force="mesh", process=False)
assert len(plot.vertices) == H.shape[0], (len(plot.vertices), H.shape)
print("plot.glb", len(r.content), "bytes,", len(plot.vertices), "vertices")
