//! Tuning aid for the smoothing defaults: the paper's Fig. 7 experiment on a synthetic cube.
//!
//! `cargo run --release --example smooth_cube -- [n] [noise] [key=value ...]` smooths a cube of
//! side 1 with `n x n` squares per face and uniform normal noise of `noise` (fraction of the
//! side), and prints the mean angle between face normals and the clean cube's, the volume
//! change and the largest distance from the clean cube, for implicit and anisotropic flow.

use beltrami::engine::mesh::Topology;
use beltrami::engine::shapes::{cube, enclosed_volume, with_normal_noise};
use beltrami::engine::smoothing::{SmoothMethod, SmoothParams, smooth_surface};
use beltrami::engine::vector::{cross, dot, normalized, sub};

fn face_normals(p: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<[f64; 3]> {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| &p[i as usize]);
            normalized(&cross(&sub(b, a), &sub(c, a))).unwrap_or([0.0; 3])
        })
        .collect()
}

fn mean_angle_deg(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| dot(x, y).clamp(-1.0, 1.0).acos().to_degrees())
        .sum::<f64>()
        / a.len() as f64
}

/// Distance from a point to the surface of the cube [-0.5, 0.5]^3.
fn cube_distance(x: &[f64; 3]) -> f64 {
    let q = x.map(|c| c.abs() - 0.5);
    let outside = q.map(|c| c.max(0.0));
    let inside = q[0].max(q[1]).max(q[2]).min(0.0);
    (outside.iter().map(|c| c * c).sum::<f64>()).sqrt() + inside.abs()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(41);
    let noise: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(0.03);
    let clean = cube(n, 0.5);
    let noisy = with_normal_noise(&clean, noise, 7);
    let clean_normals = face_normals(clean.positions(), clean.faces());
    let v0 = enclosed_volume(clean.positions(), clean.faces());
    let report = |name: &str, p: &[[f64; 3]]| {
        let err = mean_angle_deg(&face_normals(p, clean.faces()), &clean_normals);
        let dv = (enclosed_volume(p, clean.faces()) / v0 - 1.0) * 100.0;
        let dmax = p.iter().map(cube_distance).fold(0.0, f64::max);
        let dmean = p.iter().map(cube_distance).sum::<f64>() / p.len() as f64;
        // Split the error: faces within 2 edge lengths of a cube edge against the rest.
        let h = 1.0 / n as f64;
        let near: Vec<bool> = clean
            .faces()
            .iter()
            .map(|f| {
                f.iter().any(|&v| {
                    let x = clean.positions()[v as usize];
                    x.iter().filter(|c| 0.5 - c.abs() < 2.0 * h + 1e-9).count() >= 2
                })
            })
            .collect();
        let normals = face_normals(p, clean.faces());
        let part = |want: bool| {
            let (sum, count) = normals
                .iter()
                .zip(&clean_normals)
                .zip(&near)
                .filter(|(_, nr)| **nr == want)
                .fold((0.0, 0), |(s, c), ((a, b), _)| {
                    (s + dot(a, b).clamp(-1.0, 1.0).acos().to_degrees(), c + 1)
                });
            sum / count as f64
        };
        println!(
            "    near edges {:.3} deg, elsewhere {:.3} deg",
            part(true),
            part(false)
        );
        println!(
            "{name:<28} normal error {err:7.3} deg  volume {dv:+7.3} %  max dist {dmax:.4}  mean dist {dmean:.5}"
        );
    };
    println!("cube n={n} vertices={} noise={noise}", clean.vertex_count());
    report("noisy", noisy.positions());
    if let Ok(m) = std::env::var("SMOOTH_DIAG") {
        diagnose(&noisy, m.parse().unwrap());
        diagnose(&clean, m.parse().unwrap());
        return;
    }
    let topology = Topology::new(&noisy);
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let mut params = SmoothParams {
            method,
            ..Default::default()
        };
        for kv in &args[2.min(args.len())..] {
            let (k, v) = kv.split_once('=').expect("key=value");
            let f: f64 = v.parse().expect("number");
            match k {
                "steps" => params.steps = f as u32,
                "dt" => params.time_step = f,
                "threshold" => params.weights.threshold = f,
                "mollify" => params.weights.mollify = f,
                "min_weight" => params.weights.min_weight = f,
                "rebuild" => params.rebuild_operator = f != 0.0,
                "volume" => params.preserve_volume = f != 0.0,
                "features" => params.straighten_features = f != 0.0,
                _ => panic!("unknown key {k}"),
            }
        }
        let t = std::time::Instant::now();
        let out = smooth_surface(&noisy, &topology, &params, &()).expect("smooth");
        let name = format!("{method:?} ({:.2}s)", t.elapsed().as_secs_f64());
        report(&name, &out.positions);
        println!("    {:?}", out.report.class_counts);
    }
}

/// `SMOOTH_DIAG=mollify` prints percentiles of `h |k|` on the mollified noisy cube by true class.
#[allow(dead_code)]
pub fn diagnose(noisy: &beltrami::engine::TriMesh, mollify: f64) {
    use beltrami::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
    use beltrami::engine::smoothing::{SmoothParams, smooth_surface};
    let topology = Topology::new(noisy);
    let h = noisy.mean_edge_length();
    let params = SmoothParams {
        steps: 1,
        time_step: mollify,
        preserve_volume: false,
        ..Default::default()
    };
    let mollified = smooth_surface(noisy, &topology, &params, &())
        .unwrap()
        .positions;
    let mut probe = noisy.clone();
    probe.set_positions(mollified).unwrap();
    let c = vertex_curvatures(
        &probe,
        &topology,
        &CurvatureParams {
            principal_directions: false,
            ..Default::default()
        },
    );
    let mut classes: [Vec<(f64, f64)>; 3] = Default::default();
    let clean = cube(
        ((noisy.vertex_count() - 2) as f64 / 6.0).sqrt().round() as usize,
        0.5,
    );
    for (v, x) in clean.positions().iter().enumerate() {
        let on = x.iter().filter(|c| (c.abs() - 0.5).abs() < 1e-9).count();
        let (a, b) = (c.k1[v].abs() * h, c.k2[v].abs() * h);
        classes[on - 1].push((a.max(b), a.min(b)));
    }
    for (name, list) in ["face", "edge", "corner"].iter().zip(&mut classes) {
        let mut big: Vec<f64> = list.iter().map(|p| p.0).collect();
        let mut small: Vec<f64> = list.iter().map(|p| p.1).collect();
        big.sort_by(f64::total_cmp);
        small.sort_by(f64::total_cmp);
        let pct = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p) as usize];
        println!(
            "{name:<7} n={:5}  max|k|h p10 {:.3} p50 {:.3} p90 {:.3} p99 {:.3}   min|k|h p10 {:.3} p50 {:.3} p90 {:.3}",
            list.len(),
            pct(&big, 0.1),
            pct(&big, 0.5),
            pct(&big, 0.9),
            pct(&big, 0.99),
            pct(&small, 0.1),
            pct(&small, 0.5),
            pct(&small, 0.9)
        );
    }
}
