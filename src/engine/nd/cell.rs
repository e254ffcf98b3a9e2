//! Per-cell geometry in R^n from dot products: what each triangle or tetrahedron contributes to
//! the stiffness `L` and the mass `M`.
//!
//! **Triangles** (section 7.1, appendix B): the squared edge lengths and corner dot products
//! make a [`TriangleMetric`], whose cotangents `cot = u.v / |u ∧ v|` and mixed area shares are
//! the 3D path's own formulas. `|u ∧ v| = sqrt(|u|^2 |v|^2 - (u.v)^2)` (eq. 13) is evaluated
//! as `|u| |v - (u.v / u.u) u|`, the length of `v`'s residual after Gram-Schmidt: equal in exact
//! arithmetic, but without the cancellation of the difference of squares on slivers.
//!
//! **Tetrahedra** (section 7.2, appendix C): with `a, b, c` the edges from corner 0 and
//! `G = [a b c]^T [a b c]` their Gram matrix, `det G = 36 V^2`. The gradient of the 1-ring
//! volume gives the cotangent formula on dihedral angles,
//! `w_ij = (l_kl / 6) cot(theta_kl)` for the edge `ij` whose opposite edge is `kl`, and by
//! Lagrange's identity (appendix C) `(l_kl / 6) cot(theta_kl) = ((a.b)(e.e) - (a.e)(b.e)) / (36 V)`
//! with `a = x_i - x_k`, `b = x_j - x_k`, `e = x_l - x_k`: a cofactor of the Gram matrix. So all
//! six weights are `-adj(G)_ij / (36 V)` for `i, j` in `1..4` and the negated row sums for the
//! edges at corner 0: the P1 finite-element stiffness `V grad(l_i) . grad(l_j)`, computed in
//! any dimension without cross products. `V` itself comes from Gram-Schmidt residuals
//! (`6 V = |a| |b'| |c''|`), like the triangle's area.
//!
//! Every cell's terms are computed in the cell's own vertex order whichever vertex asks, so the
//! two ends of an edge add bit-identical weights and the assembled `L` is exactly symmetric.

// Coordinate loops index the corners of a cell side by side (`p[1][k] - p[0][k]`).
#![allow(clippy::needless_range_loop)]

use crate::engine::geometry::TriangleMetric;
use crate::engine::mesh::Topology;
use crate::engine::operators::ring::RingParams;

use super::complex::{Complex, TetComplex, TriangleComplex};
use super::topology::{TetTopology, VertexAdjacency};

/// What one cell contributes to the operators.
#[derive(Debug, Clone, Copy)]
pub struct CellTerms<const K: usize> {
    /// Zero or near-zero measure by the scale-invariant test: the cell contributes nothing.
    pub degenerate: bool,
    /// Area or volume (coordinate units squared or cubed).
    pub measure: f64,
    /// `weights[a][b]`: the edge weight `w_ab` between corners `a` and `b` (symmetric, zero
    /// diagonal); the cell's stiffness is `L_ab = -w_ab`, `L_aa = sum_b w_ab`.
    pub weights: [[f64; K]; K],
    /// Each corner's share of the cell in the mass `M`.
    pub masses: [f64; K],
}

/// Complexes whose cells the operators know: triangles and tetrahedra.
pub trait Simplicial<const K: usize>: Sync {
    /// The connectivity type the operators read.
    type Topology: VertexAdjacency + Send;

    /// Builds the connectivity (depends on the cells only: build it once per complex).
    fn topology(&self) -> Self::Topology;

    /// The terms of cell `c`. `params.area` picks the mass of triangles (`Voronoi` shares can be
    /// negative); tetrahedra always take barycentric masses `V / 4`.
    fn cell_terms(&self, c: usize, params: &RingParams) -> CellTerms<K>;
}

impl Simplicial<3> for TriangleComplex {
    type Topology = Topology;

    fn topology(&self) -> Topology {
        Topology::from_faces(self.cells(), self.vertex_count())
    }

    #[inline]
    fn cell_terms(&self, c: usize, params: &RingParams) -> CellTerms<3> {
        let tri = triangle_metric(self.cell_points(c), params.degenerate_tolerance);
        let mut terms = CellTerms {
            degenerate: tri.degenerate,
            measure: tri.area(),
            weights: [[0.0; 3]; 3],
            masses: [0.0; 3],
        };
        if !tri.degenerate {
            for k in 0..3 {
                let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                let w = 0.5 * tri.cot(k);
                terms.weights[a][b] = w;
                terms.weights[b][a] = w;
                terms.masses[k] = tri.corner_area(k, params.area);
            }
        }
        terms
    }
}

impl Simplicial<4> for TetComplex {
    type Topology = TetTopology;

    fn topology(&self) -> TetTopology {
        TetTopology::new(self.cells(), self.vertex_count())
    }

    #[inline]
    fn cell_terms(&self, c: usize, params: &RingParams) -> CellTerms<4> {
        tet_terms(self.cell_points(c), params.degenerate_tolerance)
    }
}

/// The metric of the triangle `p` in R^n, in the 3D path's canonical order: `edges[k]` opposite
/// corner `k` is `p_{k+2} - p_{k+1}`, `corner_dots[k] = (p_{k+1} - p_k) . (p_{k+2} - p_k)`.
#[inline]
pub fn triangle_metric(p: [&[f64]; 3], degenerate_tolerance: f64) -> TriangleMetric {
    let (mut l0, mut l1, mut l2) = (0.0, 0.0, 0.0);
    let (mut d21, mut d02, mut d10) = (0.0, 0.0, 0.0);
    for k in 0..p[0].len() {
        let e0 = p[2][k] - p[1][k];
        let e1 = p[0][k] - p[2][k];
        let e2 = p[1][k] - p[0][k];
        l0 += e0 * e0;
        l1 += e1 * e1;
        l2 += e2 * e2;
        d21 += e2 * e1;
        d02 += e0 * e2;
        d10 += e1 * e0;
    }
    // Corner 0's edges u = p1 - p0 = e2 and v = p2 - p0 = -e1, u . v = -(e2 . e1).
    let uv = -d21;
    let double_area = if l2 > 0.0 {
        let mu = uv / l2;
        let mut residual = 0.0;
        for k in 0..p[0].len() {
            let r = (p[2][k] - p[0][k]) - mu * (p[1][k] - p[0][k]);
            residual += r * r;
        }
        (l2 * residual).sqrt()
    } else {
        0.0
    };
    TriangleMetric::from_metric(
        [l0, l1, l2],
        [uv, -d02, -d10],
        double_area,
        degenerate_tolerance,
    )
}

/// The terms of the tetrahedron `p` in R^n (module docs): cofactor weights, volume from
/// Gram-Schmidt residuals, barycentric masses `V / 4`. Degenerate when `6 V` is at most
/// `degenerate_tolerance` times the cube of the longest edge.
#[inline]
pub fn tet_terms(p: [&[f64]; 4], degenerate_tolerance: f64) -> CellTerms<4> {
    let n = p[0].len();
    // Gram matrix of a = p1 - p0, b = p2 - p0, c = p3 - p0, and the other squared edges.
    let (mut aa, mut bb, mut cc, mut ab, mut ac, mut bc) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..n {
        let (a, b, c) = (p[1][k] - p[0][k], p[2][k] - p[0][k], p[3][k] - p[0][k]);
        aa += a * a;
        bb += b * b;
        cc += c * c;
        ab += a * b;
        ac += a * c;
        bc += b * c;
    }
    // |b - a|^2 etc. from the Gram entries.
    let longest = aa
        .max(bb)
        .max(cc)
        .max(aa + bb - 2.0 * ab)
        .max(aa + cc - 2.0 * ac)
        .max(bb + cc - 2.0 * bc);
    let six_volume = gram_schmidt_volume(p, aa, ab, ac);
    let mut terms = CellTerms {
        degenerate: !(six_volume > degenerate_tolerance * longest * longest.sqrt()),
        measure: six_volume / 6.0,
        weights: [[0.0; 4]; 4],
        masses: [0.0; 4],
    };
    if terms.degenerate {
        return terms;
    }
    // Cofactors of the symmetric G (the adjugate's entries), over 36 V = 6 * six_volume.
    let scale = 1.0 / (6.0 * six_volume);
    let adj = [
        [bb * cc - bc * bc, ac * bc - ab * cc, ab * bc - ac * bb],
        [ac * bc - ab * cc, aa * cc - ac * ac, ab * ac - aa * bc],
        [ab * bc - ac * bb, ab * ac - aa * bc, aa * bb - ab * ab],
    ];
    // Stiffness S_ij = adj_ij / (36 V) for i, j in 1..4; w_ij = -S_ij; w_0j = sum_i S_ij.
    let w = &mut terms.weights;
    for i in 0..3 {
        for j in i + 1..3 {
            let wij = -adj[i][j] * scale;
            w[i + 1][j + 1] = wij;
            w[j + 1][i + 1] = wij;
        }
        let w0 = (adj[0][i] + adj[1][i] + adj[2][i]) * scale;
        w[0][i + 1] = w0;
        w[i + 1][0] = w0;
    }
    terms.masses = [terms.measure / 4.0; 4];
    terms
}

/// `6 V = |a| |b'| |c''|` with `b'`, `c''` the Gram-Schmidt residuals of `b = p2 - p0` and
/// `c = p3 - p0` against `a = p1 - p0` and `b'`: two extra passes over the coordinates, no
/// storage.
#[inline]
fn gram_schmidt_volume(p: [&[f64]; 4], aa: f64, ab: f64, ac: f64) -> f64 {
    if !(aa > 0.0) {
        return 0.0;
    }
    let n = p[0].len();
    let (mu_b, mu_c) = (ab / aa, ac / aa);
    let (mut b2, mut cb) = (0.0, 0.0);
    for k in 0..n {
        let a = p[1][k] - p[0][k];
        let b = (p[2][k] - p[0][k]) - mu_b * a;
        let c = (p[3][k] - p[0][k]) - mu_c * a;
        b2 += b * b;
        cb += c * b;
    }
    if !(b2 > 0.0) {
        return 0.0;
    }
    let nu = cb / b2;
    let mut c2 = 0.0;
    for k in 0..n {
        let a = p[1][k] - p[0][k];
        let b = (p[2][k] - p[0][k]) - mu_b * a;
        let c = (p[3][k] - p[0][k]) - mu_c * a - nu * b;
        c2 += c * c;
    }
    (aa * b2 * c2).sqrt()
}

/// `Complex` methods shared by both cell kinds.
impl<const K: usize> Complex<K>
where
    Complex<K>: Simplicial<K>,
{
    /// Total measure (area or volume) of the non-degenerate cells.
    pub fn total_measure(&self, params: &RingParams) -> f64 {
        use rayon::prelude::*;
        const CHUNK: usize = 4096;
        let cells = self.cell_count();
        // Fixed chunks summed in order: the same total whatever the thread count.
        let partial: Vec<f64> = (0..cells.div_ceil(CHUNK))
            .into_par_iter()
            .map(|chunk| {
                (chunk * CHUNK..((chunk + 1) * CHUNK).min(cells))
                    .map(|c| {
                        let t = self.cell_terms(c, params);
                        if t.degenerate { 0.0 } else { t.measure }
                    })
                    .sum::<f64>()
            })
            .collect();
        partial.iter().sum()
    }

    /// Mean length over all cell edges (each cell's 3 or 6 edges, so an edge shared by several
    /// cells counts once per cell), coordinate units: for triangles the 3D meshes' natural
    /// length scale ([`crate::engine::mesh::SurfaceMesh::mean_edge_length`], the same sum);
    /// 0 only if every cell is collapsed to a point.
    pub fn mean_edge_length(&self) -> f64 {
        use rayon::prelude::*;
        const CHUNK: usize = 4096;
        let cells = self.cells();
        let partial: Vec<f64> = cells
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut sum = 0.0;
                for cell in chunk {
                    for a in 0..K {
                        for b in a + 1..K {
                            let (p, q) =
                                (self.point(cell[a] as usize), self.point(cell[b] as usize));
                            sum += p
                                .iter()
                                .zip(q)
                                .map(|(x, y)| (x - y) * (x - y))
                                .sum::<f64>()
                                .sqrt();
                        }
                    }
                }
                sum
            })
            .collect();
        partial.iter().sum::<f64>() / (cells.len() * K * (K - 1) / 2) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_right_tetrahedron() {
        let p: [&[f64]; 4] = [
            &[0.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0],
            &[0.0, 1.0, 0.0],
            &[0.0, 0.0, 1.0],
        ];
        let t = tet_terms(p, 1e-12);
        assert!(!t.degenerate);
        assert!((t.measure - 1.0 / 6.0).abs() < 1e-15);
        // Gradients e_x, e_y, e_z and -(1,1,1): S_ij = V g_i . g_j.
        // Edges between the axis corners are orthogonal gradients: weight 0. Edges from the
        // origin: -S_0i = V (1) = 1/6.
        for i in 1..4 {
            assert!((t.weights[0][i] - 1.0 / 6.0).abs() < 1e-15);
            for j in 1..4 {
                assert!(t.weights[i][j].abs() < 1e-15);
            }
        }
        let flat: [&[f64]; 4] = [
            &[0.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0],
            &[0.0, 1.0, 0.0],
            &[1.0, 1.0, 1e-14],
        ];
        assert!(tet_terms(flat, 1e-12).degenerate);
    }

    #[test]
    fn triangle_metric_matches_the_3d_geometry() {
        use crate::engine::geometry::TriangleGeometry;
        let p = [[0.3, -1.0, 2.0], [1.7, 0.4, 2.2], [0.1, 0.9, -0.5]];
        let g = TriangleGeometry::new([&p[0], &p[1], &p[2]], 1e-12);
        let m = triangle_metric([&p[0], &p[1], &p[2]], 1e-12);
        assert_eq!(g.edge_len2, m.edge_len2);
        assert_eq!(g.corner_dots, m.corner_dots);
        assert!((g.double_area - m.double_area).abs() < 1e-15 * g.double_area);
    }
}
