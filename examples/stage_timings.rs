//! Where the time goes: wall time of each stage of the curvature analysis on one octahedron
//! sphere, serial and parallel, best of a few runs. `cargo run --release --example
//! stage_timings -- 9` (levels; 9 gives 1,048,578 vertices). The criterion benchmark
//! (`cargo bench --bench curvature`) gives the same stages with statistics.

use std::time::Instant;

use beltrami::engine::mesh::weld::weld;
use beltrami::engine::mesh::{Topology, WeldMode};
use beltrami::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
use beltrami::engine::operators::laplacian::cotan_laplacian;
use beltrami::engine::operators::summary::mesh_summary;
use beltrami::engine::shapes::octahedron_sphere;
use beltrami::engine::{AnalysisParams, analyze_curvature};

fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> f64 {
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let levels: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(9);
    let runs = 5;
    let mesh = octahedron_sphere(levels);
    let n = mesh.vertex_count();
    let topology = Topology::new(&mesh);
    let params = CurvatureParams::default();
    let vertices = vertex_curvatures(&mesh, &topology, &params);
    println!("{n} vertices, {} faces, best of {runs}", mesh.face_count());
    for threads in [1, 0] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let label = if threads == 1 {
            "serial".to_string()
        } else {
            format!("parallel ({} threads)", pool.current_num_threads())
        };
        pool.install(|| {
            let stages: [(&str, f64); 6] = [
                (
                    "weld (exact)",
                    best(runs, || weld(mesh.clone(), WeldMode::Exact).unwrap()),
                ),
                ("topology", best(runs, || Topology::new(&mesh))),
                (
                    "vertex curvatures",
                    best(runs, || vertex_curvatures(&mesh, &topology, &params)),
                ),
                (
                    "summary",
                    best(runs, || mesh_summary(&mesh, &topology, &vertices, 1e-12)),
                ),
                (
                    "full analysis",
                    best(runs, || {
                        analyze_curvature(mesh.clone(), &AnalysisParams::default()).unwrap()
                    }),
                ),
                (
                    "cotan L (CSR)",
                    best(runs, || cotan_laplacian(&mesh, &topology, &params.ring)),
                ),
            ];
            println!("{label}:");
            for (name, t) in stages {
                println!(
                    "  {name:<20} {:>8.1} ms  {:>6.2} M vertices/s",
                    1e3 * t,
                    n as f64 / t / 1e6
                );
            }
        });
    }
}
