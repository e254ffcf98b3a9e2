//! The `jet` estimator as a function, for the side-by-side with libigl's
//! `igl.principal_curvature(V, F, radius=2)` call (`benches/estimator_speed.py`, "function
//! against function"): from an in-memory octahedron sphere to per-vertex `k1`, `k2` and the
//! principal directions.
//!
//! `cargo bench --bench jet_function -- [LEVELS [ROUNDS [RADIUS]]]` (default 9 levels,
//! 1,048,578 vertices, 3 rounds, the jet's default radius of 2 h; RADIUS is in units of the
//! mean edge length `h`, and 2.1 takes a median of 19 vertices, as many as libigl's 2-ring).
//! Timed, each round: `Topology::new` (the adjacency, as libigl's call builds its own) and
//! `apply_estimator` with the jet of degree 2 at that radius: every vertex's ball, PCA frame
//! (oriented by its faces, or by the angle-weighted normal where they do not decide) and fit,
//! and `H`, `K`, `k1`, `k2`, `e1`, `e2` written over the paper pass's arrays. Not timed: the
//! mesh, the paper pass whose arrays the estimator overwrites (its statuses say which vertices
//! to estimate, its normals are the plane the directions are projected on) and their copy for
//! each round. Once with one rayon thread (libigl's call is single-threaded) and once with the
//! default pool. Prints one line per mode, `jet_function MODE wall_s=W cpu_s=C
//! median_neighbourhood=M vertices=N radius_h=R`, each the best of the rounds; CPU time is the
//! process's (user + system, `getrusage`).

use std::time::Instant;

use beltrami::engine::estimators::{Estimator, EstimatorParams, apply_estimator};
use beltrami::engine::mesh::Topology;
use beltrami::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
use beltrami::engine::shapes::octahedron_sphere;

/// User + system seconds of this process so far.
#[cfg(target_os = "linux")]
fn cpu_seconds() -> f64 {
    // SAFETY: `getrusage` fills the zeroed struct it is given.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

#[cfg(not(target_os = "linux"))]
fn cpu_seconds() -> f64 {
    f64::NAN
}

fn main() {
    // `cargo bench` passes `--bench`; the positional arguments are the numbers.
    let numbers: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    fn number<T: std::str::FromStr>(numbers: &[String], i: usize, name: &str) -> Option<T> {
        numbers.get(i).map(|a| {
            a.parse()
                .unwrap_or_else(|_| panic!("{name} must be a number, not {a:?}"))
        })
    }
    let levels = number(&numbers, 0, "LEVELS").unwrap_or(9);
    let rounds = number(&numbers, 1, "ROUNDS").unwrap_or(3).max(1);
    // `None`: the jet's default radius (2 h).
    let radius: Option<f64> = number(&numbers, 2, "RADIUS");
    let mesh = octahedron_sphere(levels);
    let paper = vertex_curvatures(&mesh, &Topology::new(&mesh), &CurvatureParams::default());
    let params = EstimatorParams {
        estimator: Estimator::Jet,
        radius,
        ..EstimatorParams::default()
    };
    let serial = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let parallel = rayon::ThreadPoolBuilder::new().build().unwrap();
    for (mode, pool) in [("serial", &serial), ("parallel", &parallel)] {
        let (mut best_wall, mut best_cpu, mut median) = (f64::INFINITY, f64::INFINITY, 0);
        for _ in 0..rounds {
            let mut vertices = paper.clone();
            let (start, cpu_start) = (Instant::now(), cpu_seconds());
            let summary = pool.install(|| {
                let topology = Topology::new(&mesh);
                apply_estimator(&mesh, &topology, &mut vertices, &params)
            });
            let (wall, cpu) = (start.elapsed().as_secs_f64(), cpu_seconds() - cpu_start);
            best_wall = best_wall.min(wall);
            best_cpu = best_cpu.min(cpu);
            median = summary
                .and_then(|s| s.neighbourhood_sizes())
                .map_or(0, |(_, m, _)| m);
            std::hint::black_box(&vertices);
        }
        println!(
            "jet_function {mode} wall_s={best_wall:.3} cpu_s={best_cpu:.3} \
             median_neighbourhood={median} vertices={} radius_h={}",
            mesh.vertex_count(),
            params.radius_in_h()
        );
    }
}
