//! The paper's extra pass for feature curves (section 6.3, "a pass of curve smoothing (also using
//! implicit curvature flow) has been added to help straighten the edges").
//!
//! Feature vertices are those the anisotropic weights classify as edge or corner. Mesh edges
//! between two feature vertices form the feature graph; a chain vertex is an edge-class,
//! non-fixed vertex with exactly two feature neighbours `a`, `b`. Chain vertices move by one
//! backward-Euler step of the 1D curvature flow `dx/dt = M_c^-1 L_c x`, with
//! `L_c` the graph Laplacian of weights `1 / |x_i - x_j|` and `M_c = (|x_i - x_a| + |x_i - x_b|) / 2`
//! (the discrete curvature normal of a polyline); corners, junctions and curve ends stay fixed,
//! so a straight feature stays where it is and a wiggly one straightens between its corners.

use crate::engine::linalg::{SolveError, SymmetricSolver};
use crate::engine::mesh::Topology;
use crate::engine::operators::curvature::VertexCurvatures;
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::vector::{dot, norm, scale, sub};

use super::weights::VertexClass;

/// Straightens the feature chains of `positions` in place; returns the number of chain
/// vertices moved. `dt` is in mesh units squared.
pub fn straighten(
    positions: &mut [[f64; 3]],
    topology: &Topology,
    classes: &[VertexClass],
    fixed: &[bool],
    dt: f64,
) -> Result<usize, SolveError> {
    let n = positions.len();
    let is_feature = |v: usize| classes[v] != VertexClass::Flat;
    let feature_neighbors = |v: usize| -> Vec<u32> {
        topology
            .neighbors(v)
            .iter()
            .copied()
            .filter(|&j| is_feature(j as usize))
            .collect()
    };
    // Chain vertices, numbered in vertex order.
    let mut chain_index = vec![u32::MAX; n];
    let mut chain = Vec::new();
    for v in 0..n {
        if classes[v] == VertexClass::Edge && !fixed[v] && feature_neighbors(v).len() == 2 {
            chain_index[v] = chain.len() as u32;
            chain.push(v);
        }
    }
    if chain.is_empty() {
        return Ok(0);
    }
    let mut matrix = CsrMatrix {
        row_offsets: vec![0],
        columns: Vec::new(),
        values: Vec::new(),
    };
    let mut rhs = Vec::with_capacity(chain.len());
    for (row, &v) in chain.iter().enumerate() {
        let x = positions[v];
        let mut entries = vec![(row as u32, 0.0)];
        let mut b = [0.0; 3];
        let mut mass = 0.0;
        for j in feature_neighbors(v) {
            let xj = positions[j as usize];
            let len = norm(&sub(&x, &xj)).max(f64::MIN_POSITIVE);
            mass += 0.5 * len;
            let w = dt / len;
            entries[0].1 += w;
            match chain_index[j as usize] {
                u32::MAX => (0..3).for_each(|k| b[k] += w * xj[k]),
                c => entries.push((c, -w)),
            }
        }
        entries[0].1 += mass;
        for k in 0..3 {
            b[k] += mass * x[k];
        }
        entries.sort_by_key(|e| e.0);
        for (c, value) in entries {
            matrix.columns.push(c);
            matrix.values.push(value);
        }
        matrix.row_offsets.push(matrix.columns.len());
        rhs.push(b);
    }
    SymmetricSolver::new(&matrix)?
        .factor(&matrix.values)?
        .solve(&mut rhs)?;
    for (&v, x) in chain.iter().zip(rhs) {
        positions[v] = x;
    }
    Ok(chain.len())
}

/// Cosine of the widest angle between a neighbour's direction and a vertex's direction of
/// largest curvature for the neighbour to count as lying across the feature (45 degrees).
const ACROSS_COS: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Thins the edge class to one vertex across each feature, as Canny's non-maximum suppression
/// does for image edges: an edge vertex stays an edge only if no neighbour lying across the
/// feature (within 45 degrees of its direction of largest curvature, in its tangent plane) has
/// a larger curvature magnitude `max(|k1|, |k2|)`. `classifier` holds the curvatures and
/// principal directions of `positions` (the mollified surface). Demoted vertices become
/// [`VertexClass::Flat`]; returns how many.
///
/// On a noisy mesh the classification marks a band several vertices wide along each feature;
/// the chains of [`curve_rows`] need the one line of vertices on the crest.
pub fn thin_edges(
    classes: &mut [VertexClass],
    classifier: &VertexCurvatures,
    positions: &[[f64; 3]],
    topology: &Topology,
) -> usize {
    let strength = |v: usize| classifier.k1[v].abs().max(classifier.k2[v].abs());
    let demoted: Vec<usize> = (0..classes.len())
        .filter(|&v| classes[v] == VertexClass::Edge)
        .filter(|&v| {
            let s = strength(v);
            let n = &classifier.normals[v];
            let across = if classifier.k1[v].abs() >= classifier.k2[v].abs() {
                &classifier.principal_directions_1[v]
            } else {
                &classifier.principal_directions_2[v]
            };
            if !(s.is_finite() && across.iter().all(|c| c.is_finite())) {
                return false;
            }
            topology.neighbors(v).iter().any(|&j| {
                let d = sub(&positions[j as usize], &positions[v]);
                let tangent = sub(&d, &scale(n, dot(&d, n)));
                let length = norm(&tangent);
                length > 0.0
                    && dot(&tangent, across).abs() >= ACROSS_COS * length
                    && strength(j as usize) > s
            })
        })
        .collect();
    for &v in &demoted {
        classes[v] = VertexClass::Flat;
    }
    demoted.len()
}

/// The row of a chain vertex in the flow's system, replacing its anisotropic row: one
/// backward-Euler step of the polyline's curvature flow (the module's `M_c`, `L_c`), so that
/// edges are smoothed along their length in every step rather than only in a final pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveRow {
    /// `M_c`, mesh units.
    pub mass: f64,
    /// The two feature neighbours and their weights `1 / |x_i - x_j|` (1 / mesh units); the
    /// system multiplies them by the step's `dt`.
    pub links: [(u32, f64); 2],
}

/// The curve rows of every chain vertex of `positions` (indexed by vertex; `None` elsewhere),
/// and how many there are.
pub fn curve_rows(
    positions: &[[f64; 3]],
    topology: &Topology,
    classes: &[VertexClass],
    fixed: &[bool],
) -> (Vec<Option<CurveRow>>, usize) {
    let is_feature = |v: usize| classes[v] != VertexClass::Flat;
    let mut count = 0;
    let rows = (0..positions.len())
        .map(|v| {
            if classes[v] != VertexClass::Edge || fixed[v] {
                return None;
            }
            let mut feature = topology
                .neighbors(v)
                .iter()
                .copied()
                .filter(|&j| is_feature(j as usize));
            let (Some(a), Some(b), None) = (feature.next(), feature.next(), feature.next()) else {
                return None;
            };
            let length = |j: u32| norm(&sub(&positions[v], &positions[j as usize]));
            let (la, lb) = (length(a), length(b));
            if !(la > 0.0 && lb > 0.0 && la.is_finite() && lb.is_finite()) {
                return None;
            }
            count += 1;
            Some(CurveRow {
                mass: 0.5 * (la + lb),
                links: [(a, 1.0 / la), (b, 1.0 / lb)],
            })
        })
        .collect();
    (rows, count)
}
