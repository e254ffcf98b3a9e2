//! Runs the full curvature analysis once on an octahedron sphere (default 7 levels, 65,538
//! vertices) on one thread: a fixed workload for instruction counting with
//! `valgrind --tool=callgrind target/release/examples/analyze_once 7`, which is repeatable on a
//! busy machine where wall times are not.

use beltrami::engine::shapes::octahedron_sphere;
use beltrami::engine::{AnalysisParams, analyze_curvature};

fn main() {
    let levels: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    let mesh = octahedron_sphere(levels);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let analysis = pool.install(|| analyze_curvature(mesh, &AnalysisParams::default()).unwrap());
    println!(
        "{} vertices, mean H {}",
        analysis.vertices.len(),
        analysis.vertices.mean_curvatures.iter().sum::<f64>() / analysis.vertices.len() as f64
    );
}
