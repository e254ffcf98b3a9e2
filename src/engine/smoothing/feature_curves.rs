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
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::vector::{norm, sub};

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
