//! Per-vertex curvature of a triangle mesh in R^3, every quantity of the paper in one parallel
//! pass over the vertices.
//!
//! For each vertex `i` (Meyer et al. 2002):
//! - `A_i`: the vertex area (mixed by default, section 3.4);
//! - `K_i = (L x)_i / A_i`, the mean curvature normal (eq. 8), length `2|H|`;
//! - `n_i`: unit normal by the rule of [`super::normals`];
//! - `H_i = K_i . n_i / 2`, signed: positive on a sphere wound counter-clockwise from outside;
//! - `angle_defect_i = 2 pi - sum theta_j` and `K_G = angle_defect / A_i` (eq. 9);
//! - `k1, k2 = H +- sqrt(max(0, H^2 - K_G))` (eqs. 10-11);
//! - `e1, e2`: principal directions by the tensor fit of section 5.3.
//!
//! Undefined values are NaN and the vertex's [`VertexStatus`] says why (policy per quantity in
//! ARCHITECTURE.md).

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;

use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::operators::directions::TensorFitter;
use crate::engine::operators::normals::{NormalParams, vertex_normal};
use crate::engine::operators::ring::{RingParams, ring_sums};
use crate::engine::parallel::VERTEX_CHUNK;
use crate::engine::status::VertexStatus;
use crate::engine::vector::{axpy, cross, dot, nan_vec, scale, sub};

/// Options of the curvature pass.
#[derive(Debug, Clone, Copy)]
pub struct CurvatureParams {
    pub ring: RingParams,
    pub normals: NormalParams,
    /// Relative spread `(l1 - l2) / max(|l1|, |l2|)` of the fitted tensor's eigenvalues below
    /// which a vertex is flagged umbilic (dimensionless).
    pub umbilic_tolerance: f64,
    /// Whether to fit principal directions (the only part that needs a second loop).
    pub principal_directions: bool,
}

impl Default for CurvatureParams {
    fn default() -> Self {
        Self {
            ring: RingParams::default(),
            normals: NormalParams::default(),
            umbilic_tolerance: 0.01,
            principal_directions: true,
        }
    }
}

/// Per-vertex results, struct of arrays, one entry per vertex of the analysed mesh. NaN marks an
/// undefined value; `status` always explains it.
#[derive(Debug, Clone, Default)]
pub struct VertexCurvatures {
    /// `A_i`, mesh units squared.
    pub areas: Vec<f64>,
    /// `K_i` of eq. (8), 1 / mesh units.
    pub mean_curvature_normals: Vec<[f64; 3]>,
    /// Unit normals.
    pub normals: Vec<[f64; 3]>,
    /// Signed `H`, 1 / mesh units.
    pub mean_curvatures: Vec<f64>,
    /// `K_G` of eq. (9), 1 / mesh units squared.
    pub gaussian_curvatures: Vec<f64>,
    /// Integrated Gaussian curvature `2 pi - sum theta` (radians); on boundary vertices the
    /// boundary's turning angle `pi - sum theta`, so that the sum over all vertices is
    /// `2 pi chi` (Gauss-Bonnet).
    pub angle_defects: Vec<f64>,
    /// Principal curvatures, `k1 >= k2`, 1 / mesh units.
    pub k1: Vec<f64>,
    pub k2: Vec<f64>,
    /// Unit principal directions; `(e1, e2, n)` is right-handed.
    pub principal_directions_1: Vec<[f64; 3]>,
    pub principal_directions_2: Vec<[f64; 3]>,
    pub status: Vec<VertexStatus>,
}

/// Disjoint mutable views of one chunk of vertices.
struct Chunk<'a> {
    first: usize,
    areas: &'a mut [f64],
    mean_curvature_normals: &'a mut [[f64; 3]],
    normals: &'a mut [[f64; 3]],
    mean_curvatures: &'a mut [f64],
    gaussian_curvatures: &'a mut [f64],
    angle_defects: &'a mut [f64],
    k1: &'a mut [f64],
    k2: &'a mut [f64],
    e1: &'a mut [[f64; 3]],
    e2: &'a mut [[f64; 3]],
    status: &'a mut [VertexStatus],
}

impl VertexCurvatures {
    /// All-undefined arrays for `n` vertices.
    fn undefined(n: usize) -> Self {
        Self {
            areas: vec![0.0; n],
            mean_curvature_normals: vec![nan_vec(); n],
            normals: vec![nan_vec(); n],
            mean_curvatures: vec![f64::NAN; n],
            gaussian_curvatures: vec![f64::NAN; n],
            angle_defects: vec![f64::NAN; n],
            k1: vec![f64::NAN; n],
            k2: vec![f64::NAN; n],
            principal_directions_1: vec![nan_vec(); n],
            principal_directions_2: vec![nan_vec(); n],
            status: vec![VertexStatus::OK; n],
        }
    }

    pub fn len(&self) -> usize {
        self.areas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.areas.is_empty()
    }

    fn chunks(&mut self, size: usize) -> Vec<Chunk<'_>> {
        let mut areas = self.areas.chunks_mut(size);
        let mut kn = self.mean_curvature_normals.chunks_mut(size);
        let mut normals = self.normals.chunks_mut(size);
        let mut h = self.mean_curvatures.chunks_mut(size);
        let mut kg = self.gaussian_curvatures.chunks_mut(size);
        let mut defects = self.angle_defects.chunks_mut(size);
        let mut k1 = self.k1.chunks_mut(size);
        let mut k2 = self.k2.chunks_mut(size);
        let mut e1 = self.principal_directions_1.chunks_mut(size);
        let mut e2 = self.principal_directions_2.chunks_mut(size);
        let mut status = self.status.chunks_mut(size);
        let mut out = Vec::new();
        let mut first = 0;
        while let Some(a) = areas.next() {
            let len = a.len();
            out.push(Chunk {
                first,
                areas: a,
                mean_curvature_normals: kn.next().unwrap(),
                normals: normals.next().unwrap(),
                mean_curvatures: h.next().unwrap(),
                gaussian_curvatures: kg.next().unwrap(),
                angle_defects: defects.next().unwrap(),
                k1: k1.next().unwrap(),
                k2: k2.next().unwrap(),
                e1: e1.next().unwrap(),
                e2: e2.next().unwrap(),
                status: status.next().unwrap(),
            });
            first += len;
        }
        out
    }
}

/// Reused per-task buffers: half-edge weight parts and merged per-neighbour weights.
#[derive(Default)]
struct Scratch {
    parts: Vec<(u32, f64)>,
    weights: Vec<f64>,
}

/// Computes every per-vertex quantity of `mesh` (parallel over vertices).
pub fn vertex_curvatures(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
) -> VertexCurvatures {
    let mut out = VertexCurvatures::undefined(mesh.vertex_count());
    out.chunks(VERTEX_CHUNK).into_par_iter().for_each_init(
        Scratch::default,
        |scratch, mut chunk| {
            for local in 0..chunk.areas.len() {
                vertex(
                    chunk.first + local,
                    local,
                    &mut chunk,
                    scratch,
                    mesh,
                    topology,
                    params,
                );
            }
        },
    );
    out
}

/// The per-vertex body of [`vertex_curvatures`], writing entry `local` of `chunk`.
#[inline]
fn vertex(
    v: usize,
    local: usize,
    out: &mut Chunk<'_>,
    scratch: &mut Scratch,
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
) {
    let mut status = topology.vertex_status()[v];
    let kind = topology.vertex_kind(v);
    if kind == VertexKind::Isolated {
        out.status[local] = status;
        return;
    }
    let positions = mesh.positions();
    let x = &positions[v];
    let mut face_normal_sum = [0.0; 3];
    let mut edge_len2_sum = 0.0;
    let mut edge_uses = 0usize;
    scratch.parts.clear();
    let ring = ring_sums(v, mesh, topology, &params.ring, |c| {
        let tri = &c.triangle;
        let [p0, p1, p2] = c.positions;
        let unit_normal = scale(&cross(&sub(p1, p0), &sub(p2, p0)), 1.0 / tri.double_area);
        axpy(&mut face_normal_sum, c.angle, &unit_normal);
        let (k1, k2) = ((c.k + 1) % 3, (c.k + 2) % 3);
        // Edge (k, k1) is opposite corner k2; edge (k, k2) opposite corner k1.
        edge_len2_sum += tri.edge_len2[k2] + tri.edge_len2[k1];
        edge_uses += 2;
        scratch
            .parts
            .push((c.face[k1], tri.cot(k2) * tri.edge_len2[k2] / 8.0));
        scratch
            .parts
            .push((c.face[k2], tri.cot(k1) * tri.edge_len2[k1] / 8.0));
    });
    out.areas[local] = ring.area;
    if ring.touches_degenerate || !(ring.area > 0.0) {
        status.insert(VertexStatus::DEGENERATE);
    }
    let length_scale = if edge_uses > 0 {
        (edge_len2_sum / edge_uses as f64).sqrt()
    } else {
        0.0
    };

    let laplacian_defined = !status.intersects(VertexStatus::LAPLACIAN_UNDEFINED);
    let mean_curvature_normal = laplacian_defined.then(|| scale(&ring.laplacian, 1.0 / ring.area));
    let normal = vertex_normal(
        mean_curvature_normal.as_ref(),
        &face_normal_sum,
        length_scale,
        &params.normals,
    );
    if let Some(n) = normal {
        out.normals[local] = n;
    }

    let defect = match kind {
        VertexKind::Interior => TAU - ring.angle_sum,
        VertexKind::Boundary => PI - ring.angle_sum,
        _ => f64::NAN,
    };
    out.angle_defects[local] = defect;
    let gaussian = if kind == VertexKind::Interior && ring.area > 0.0 {
        defect / ring.area
    } else {
        f64::NAN
    };
    out.gaussian_curvatures[local] = gaussian;

    if let (Some(k), Some(n)) = (mean_curvature_normal, normal) {
        out.mean_curvature_normals[local] = k;
        let h = 0.5 * dot(&k, &n);
        out.mean_curvatures[local] = h;
        // Eqs. (10)-(11), with the discriminant clamped at 0 (section 5.1).
        let mut discriminant = h * h - gaussian;
        if discriminant < 0.0 {
            status.insert(VertexStatus::CLAMPED);
            discriminant = 0.0;
        }
        let root = discriminant.sqrt();
        out.k1[local] = h + root;
        out.k2[local] = h - root;

        if params.principal_directions {
            let neighbors = topology.neighbors(v);
            scratch.weights.clear();
            scratch.weights.resize(neighbors.len(), 0.0);
            for &(j, w) in &scratch.parts {
                let slot = neighbors
                    .binary_search(&j)
                    .expect("corner neighbour is a neighbour");
                scratch.weights[slot] += w;
            }
            let mut fitter = TensorFitter::new(n, h);
            for (&j, &w) in neighbors.iter().zip(&scratch.weights) {
                fitter.add_edge(&sub(&positions[j as usize], x), w);
            }
            let fit = fitter.solve();
            if fit.is_umbilic(params.umbilic_tolerance, length_scale) {
                status.insert(VertexStatus::UMBILIC);
            }
            out.e1[local] = fit.e1;
            out.e2[local] = fit.e2;
        }
    }
    out.status[local] = status;
}
