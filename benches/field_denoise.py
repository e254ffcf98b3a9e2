#!/usr/bin/env python3
"""Denoising benchmark for the nD Beltrami flows (section 7.3 of Meyer et al. 2002).

    python3 benches/field_denoise.py            # accuracy on two synthetic fields + timings
    python3 benches/field_denoise.py --sweep    # also the parameter sweep used to tune defaults
    python3 benches/field_denoise.py --no-timing

Builds and runs `examples/field_denoise.rs` (the engine's defaults unless stated), and compares
with scikit-image's `denoise_tv_chambolle` and `denoise_bilateral` on the same noisy inputs in
the same run (`pip install scikit-image`).

Fields (seeded, so every run sees the same noise):
- a 256 x 256 piecewise-constant RGB image (rectangles, a disc and a triangle on a background),
  values in [0, 1], plus Gaussian noise of standard deviation 0.1 per channel;
- a 128 x 128 2D vector field like the paper's Fig. 8: a straight unit flow with a vortex of
  radius 32 (unit tangential vectors) embedded in it, plus Gaussian noise of 0.2 per component.

Metrics, against the clean field: PSNR (peak = the clean value range), RMS error over all
samples, over the band of samples within 2 pixels of a discontinuity of the clean field, and
over the rest ("flat"). Timing: one 1024 x 1024 RGB image and one 128^3 scalar volume, per step
as the difference between 4-step and 1-step runs divided by 3 (setup excluded), and setup.
Outputs (arrays, PNGs, summary.json) go to bench-out/field_denoise/.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import warnings

import numpy as np

# skimage's bilateral filter treats a 2-channel field fine but warns that it is not RGB.
warnings.filterwarnings("ignore", message="Input image must be grayscale")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "bench-out", "field_denoise")
EXAMPLE = os.path.join(ROOT, "target", "release", "examples", "field_denoise")


def build():
    subprocess.run(
        ["cargo", "build", "--release", "--example", "field_denoise"], cwd=ROOT, check=True
    )


def colour_image(rng, size=256, noise=0.1):
    y, x = np.mgrid[0:size, 0:size].astype(float)
    img = np.zeros((size, size, 3))
    img[:] = (0.15, 0.2, 0.3)
    img[(x > 30) & (x < 120) & (y > 40) & (y < 150)] = (0.9, 0.3, 0.2)
    img[(x - 170) ** 2 + (y - 90) ** 2 < 55 ** 2] = (0.2, 0.8, 0.3)
    img[(y > 170) & (y < 235) & (x > 60) & (x < 220)] = (0.95, 0.9, 0.25)
    tri = (y > 150) & (y < 250) & (x > 150 + (250 - y) * 0.2) & (x < 250 - (250 - y) * 0.5)
    img[tri] = (0.3, 0.35, 0.9)
    return img, img + rng.normal(0.0, noise, img.shape), discontinuity_band(img), jump_pairs(img)


def vortex_field(rng, size=128, noise=0.2):
    y, x = np.mgrid[0:size, 0:size].astype(float)
    field = np.zeros((size, size, 2))
    field[..., 0] = 1.0  # straight flow along +x
    cx, cy, r = 64.0, 64.0, 32.0
    dx, dy = x - cx, y - cy
    inside = dx * dx + dy * dy < r * r
    norm = np.maximum(np.hypot(dx, dy), 1e-9)
    field[inside, 0] = -dy[inside] / norm[inside]
    field[inside, 1] = dx[inside] / norm[inside]
    # The discontinuity is the vortex boundary (the field is smooth inside and outside).
    band = np.abs(np.hypot(dx, dy) - r) <= 2.0
    return field, field + rng.normal(0.0, noise, field.shape), band, jump_pairs(inside)


def jump_pairs(labels):
    """Horizontal and vertical neighbour pairs whose labels (clean values) differ."""
    if labels.ndim == 2:
        labels = labels[..., None]
    pairs = []
    for axis in (0, 1):
        a = labels.take(range(labels.shape[axis] - 1), axis=axis)
        b = labels.take(range(1, labels.shape[axis]), axis=axis)
        differ = np.nonzero(np.any(a != b, axis=-1))
        first = np.ravel_multi_index(differ, labels.shape[:2])
        step = labels.shape[1] if axis == 0 else 1
        pairs.append(np.stack([first, first + step], 1))
    return np.concatenate(pairs)


def jump_kept(estimate, clean, pairs):
    """How much of the clean jumps across the discontinuity survive: the estimate's
    differences over jump pairs projected on the clean differences (1 = kept, 0 = erased)."""
    flat_e = estimate.reshape(-1, estimate.shape[-1])
    flat_c = clean.reshape(-1, clean.shape[-1])
    de = flat_e[pairs[:, 1]] - flat_e[pairs[:, 0]]
    dc = flat_c[pairs[:, 1]] - flat_c[pairs[:, 0]]
    return float((de * dc).sum() / (dc * dc).sum())


def discontinuity_band(clean, width=2):
    """Samples within `width` pixels of a jump of the clean field."""
    jump = np.zeros(clean.shape[:2], bool)
    diff_y = np.abs(np.diff(clean, axis=0)).sum(-1) > 1e-9
    diff_x = np.abs(np.diff(clean, axis=1)).sum(-1) > 1e-9
    jump[:-1] |= diff_y
    jump[1:] |= diff_y
    jump[:, :-1] |= diff_x
    jump[:, 1:] |= diff_x
    band = jump.copy()
    for _ in range(width - 1):
        grown = band.copy()
        grown[1:] |= band[:-1]
        grown[:-1] |= band[1:]
        grown[:, 1:] |= band[:, :-1]
        grown[:, :-1] |= band[:, 1:]
        band = grown
    return band


def metrics(estimate, clean, band, pairs=None):
    peak = clean.max() - clean.min()
    err = (estimate - clean) ** 2
    mse = err.mean()
    per_sample = err.sum(-1)
    channels = clean.shape[-1]
    return {
        "psnr_db": float(10 * np.log10(peak ** 2 / mse)),
        "rms": float(np.sqrt(mse)),
        "band_rms": float(np.sqrt(per_sample[band].mean() / channels)),
        "flat_rms": float(np.sqrt(per_sample[~band].mean() / channels)),
        "jump_kept": jump_kept(estimate, clean, pairs) if pairs is not None else None,
    }


def run_engine(noisy, name, args=(), volume=False):
    os.makedirs(OUT, exist_ok=True)
    src = os.path.join(OUT, f"{name}_input.npy")
    dst = os.path.join(OUT, f"{name}.npy")
    np.save(src, noisy)
    cmd = [EXAMPLE, src, dst, *args] + (["--volume"] if volume else [])
    start = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    info = json.loads(out.stdout.strip().splitlines()[-1])
    info["process_s"] = wall
    return np.load(dst), info


def skimage_methods(noisy, clean, band, channel_axis=-1):
    from skimage.restoration import denoise_bilateral, denoise_tv_chambolle

    rows = {}
    start = time.perf_counter()
    tv = denoise_tv_chambolle(noisy, channel_axis=channel_axis)
    rows["skimage tv_chambolle (default weight 0.1)"] = (tv, time.perf_counter() - start)
    # The weight that maximises PSNR against the clean field (an oracle choice).
    best = None
    for weight in (0.05, 0.1, 0.15, 0.2, 0.3, 0.45):
        est = denoise_tv_chambolle(noisy, weight=weight, channel_axis=channel_axis)
        score = metrics(est, clean, band)["psnr_db"]
        if best is None or score > best[0]:
            best = (score, weight, est)
    rows[f"skimage tv_chambolle (best weight {best[1]})"] = (best[2], None)
    # Bilateral works on non-negative data; shift and scale into [0, 1] and back.
    lo, hi = noisy.min(), noisy.max()
    scaled = (noisy - lo) / (hi - lo)
    start = time.perf_counter()
    bil = denoise_bilateral(scaled, channel_axis=channel_axis) * (hi - lo) + lo
    rows["skimage bilateral (defaults)"] = (bil, time.perf_counter() - start)
    best = None
    for sigma_color in (0.05, 0.1, 0.2, 0.3):
        for sigma_spatial in (1.0, 2.0, 3.0):
            est = denoise_bilateral(
                scaled, sigma_color=sigma_color, sigma_spatial=sigma_spatial,
                channel_axis=channel_axis,
            ) * (hi - lo) + lo
            score = metrics(est, clean, band)["psnr_db"]
            if best is None or score > best[0]:
                best = (score, (sigma_color, sigma_spatial), est)
    rows[
        f"skimage bilateral (best sigma_color {best[1][0]}, sigma_spatial {best[1][1]})"
    ] = (best[2], None)
    return rows


def save_png(name, field):
    try:
        from PIL import Image
    except ImportError:
        return
    if field.shape[-1] == 2:
        # Vector field: angle as hue-like RGB, magnitude as brightness.
        angle = np.arctan2(field[..., 1], field[..., 0])
        mag = np.clip(np.hypot(field[..., 0], field[..., 1]), 0, 1.5) / 1.5
        rgb = np.stack(
            [0.5 + 0.5 * np.cos(angle), 0.5 + 0.5 * np.cos(angle - 2.094), 0.5 + 0.5 * np.cos(angle + 2.094)],
            -1,
        ) * mag[..., None]
    else:
        rgb = field
    img = (np.clip(rgb, 0, 1) * 255).round().astype(np.uint8)
    Image.fromarray(img).save(os.path.join(OUT, f"{name}.png"))


def accuracy(case, clean, noisy, band, pairs, engine_runs):
    rows = [("noisy input", metrics(noisy, clean, band, pairs), None, None)]
    save_png(f"{case}_clean", clean)
    save_png(f"{case}_noisy", noisy)
    for label, tag, args in engine_runs:
        est, info = run_engine(noisy, f"{case}_{tag}", args)
        rows.append((label, metrics(est, clean, band, pairs), info["flow_s"], info))
        save_png(f"{case}_{tag}", est)
    for label, (est, seconds) in skimage_methods(noisy, clean, band).items():
        rows.append((label, metrics(est, clean, band, pairs), seconds, None))
    print(f"\n{case}: {clean.shape}, band = {band.mean() * 100:.1f} % of the samples")
    save_png(f"{case}_band", np.repeat(band[..., None].astype(float), 3, -1))
    print("| method | PSNR dB | RMS | band RMS | flat RMS | jump kept | time s |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, m, seconds, _ in rows:
        t = f"{seconds:.3f}" if seconds is not None else ""
        print(f"| {label} | {m['psnr_db']:.2f} | {m['rms']:.4f} | {m['band_rms']:.4f} | "
              f"{m['flat_rms']:.4f} | {m['jump_kept']:.3f} | {t} |")
    return [{"method": l, **m, "seconds": s, "engine": i} for l, m, s, i in rows]


def sweep(case, clean, noisy, band, pairs):
    print(f"\nsweep on {case}")
    results = []
    for method in ("isotropic", "anisotropic"):
        for spacings in (2, 4, 8, 16):
            for time_step in (0.5, 1.0, 2.0):
                for steps in (3, 5, 10):
                    kappas = (2.0, 3.0, 4.0) if method == "anisotropic" else (None,)
                    for kappa in kappas:
                        args = ["--method", method, "--range-spacings", str(spacings),
                                "--time-step", str(time_step), "--steps", str(steps)]
                        if kappa:
                            args += ["--threshold", str(kappa)]
                        est, _ = run_engine(noisy, f"{case}_sweep", args)
                        m = metrics(est, clean, band)
                        results.append((method, spacings, time_step, steps, kappa, m))
                        print(f"{method:11s} R={spacings:<3} t={time_step:<4} n={steps:<3} k={kappa} "
                              f"psnr={m['psnr_db']:.2f} band={m['band_rms']:.4f} flat={m['flat_rms']:.4f}",
                              flush=True)
    return results


def timing():
    rng = np.random.default_rng(7)
    rows = []
    image = rng.random((1024, 1024, 3))
    volume = rng.random((128, 128, 128))
    for name, data, vol in (("1024x1024 RGB", image, False), ("128^3 scalar", volume, True)):
        for method in ("isotropic", "anisotropic"):
            times = {}
            for steps in (1, 4):
                _, info = run_engine(data, "timing", ["--method", method, "--steps", str(steps)], volume=vol)
                times[steps] = info
            per_step = (times[4]["flow_s"] - times[1]["flow_s"]) / 3
            setup = times[1]["flow_s"] - per_step
            rows.append({
                "field": name, "method": method, "per_step_s": per_step, "setup_s": setup,
                "grid_s": times[4]["grid_s"], "solver": times[4]["solver"],
                "cg_iterations": times[4]["cg_iterations"], "threads": times[4]["threads"],
            })
            print(f"| {name} | {method} | {per_step:.3f} | {setup:.3f} | {times[4]['grid_s']:.3f} | "
                  f"{times[4]['solver']} {times[4]['cg_iterations'] or ''} |", flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--no-timing", action="store_true")
    args = parser.parse_args()
    build()
    os.makedirs(OUT, exist_ok=True)
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    rng = np.random.default_rng(2002)
    colour = colour_image(rng)
    vortex = vortex_field(rng)
    engine = [("beltrami isotropic", "isotropic", ["--method", "isotropic"]),
              ("beltrami anisotropic", "anisotropic", ["--method", "anisotropic"]),
              ("beltrami isotropic, range = 1 spacing (near-linear diffusion)", "linear",
               ["--method", "isotropic", "--range-spacings", "1"])]
    summary = {
        "colour": accuracy("colour", *colour, engine),
        "vortex": accuracy("vortex", *vortex, engine),
    }
    if args.sweep:
        summary["sweep_colour"] = [list(r[:5]) + [r[5]] for r in sweep("colour", *colour)]
        summary["sweep_vortex"] = [list(r[:5]) + [r[5]] for r in sweep("vortex", *vortex)]
    if not args.no_timing:
        print("\n| field | method | per step s | setup s | grid s | solver |")
        print("|---|---|---:|---:|---:|---|")
        summary["timing"] = timing()
    with open(os.path.join(OUT, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()
