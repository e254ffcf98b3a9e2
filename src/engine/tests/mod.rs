//! Engine-level tests that span several modules: accuracy on analytic surfaces, invariants as
//! property tests, and robustness on messy meshes.

pub(crate) mod accuracy;
mod invariants;
mod robustness;

use crate::engine::shapes::SplitMix64;
use crate::engine::status::VertexStatus;
use crate::engine::{AnalysisParams, CurvatureAnalysis, TriMesh, analyze_curvature};

/// The unit square's corners in the plane `z = 0`, counter-clockwise from the origin: the
/// start of the small hand-made meshes.
pub(crate) const UNIT_SQUARE: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// `mesh` with every coordinate moved by a uniform random amount in `[-amplitude, amplitude]`
/// (the stream of `SplitMix64::new(seed)`, coordinate by coordinate).
pub(crate) fn jittered(mesh: TriMesh, amplitude: f64, seed: u64) -> TriMesh {
    let mut rng = SplitMix64::new(seed);
    let (positions, faces) = mesh.into_parts();
    let positions = positions
        .into_iter()
        .map(|p| p.map(|c| c + rng.symmetric(amplitude)))
        .collect();
    TriMesh::new(positions, faces).unwrap()
}

/// Analyses with default parameters.
pub(crate) fn analyze(mesh: &TriMesh) -> CurvatureAnalysis {
    analyze_curvature(mesh.clone(), &AnalysisParams::default()).expect("valid mesh")
}

/// Mean of `|estimate - exact| / scale` over the vertices whose status has none of `excluded`.
pub(crate) fn mean_relative_error(
    a: &CurvatureAnalysis,
    estimate: impl Fn(usize) -> f64,
    exact: impl Fn(usize) -> f64,
    scale: impl Fn(usize) -> f64,
    excluded: VertexStatus,
) -> (f64, usize) {
    let mut sum = 0.0;
    let mut count = 0;
    for v in 0..a.vertices.len() {
        if a.vertices.status[v].intersects(excluded) {
            continue;
        }
        let e = estimate(v);
        assert!(
            e.is_finite(),
            "vertex {v}: estimate {e} with status {:?}",
            a.vertices.status[v]
        );
        sum += (e - exact(v)).abs() / scale(v);
        count += 1;
    }
    (sum / count as f64, count)
}
