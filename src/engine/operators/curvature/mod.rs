//! Per-vertex curvature of a triangle mesh in R^3, every quantity of the paper in one parallel
//! pass over the vertices.
//!
//! For each vertex `i` (Meyer et al. 2002):
//! - `A_i`: the vertex area (mixed by default, section 3.4);
//! - `K_i = (L x)_i / A_i`, the mean curvature normal (eq. 8), length `2|H|`;
//! - `n_i`: unit normal by the rule of [`super::normals`];
//! - `H_i = +-|K_i| / 2`, signed by `K_i . n_i`: positive on a sphere wound counter-clockwise
//!   from outside;
//! - `angle_defect_i = 2 pi - sum theta_j` and `K_G = angle_defect / A_i` (eq. 9);
//! - `k1, k2 = H +- sqrt(max(0, H^2 - K_G))` (eqs. 10-11);
//! - `e1, e2`: principal directions by the tensor fit of section 5.3.
//!
//! Undefined values are NaN and the vertex's [`VertexStatus`] says why (policy per quantity in
//! ARCHITECTURE.md).

pub(crate) mod lane_atan;
pub(crate) mod lane_math;
mod lanes;
mod types;

#[cfg(test)]
mod tests;

use std::f64::consts::{PI, TAU};

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::engine::geometry::TriangleGeometry;
use crate::engine::memory::{assume_filled, populate_for_write, unfilled};
use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::operators::directions::TensorFitter;
use crate::engine::operators::face_terms::{FaceTerms, face_terms};
use crate::engine::operators::laplacian::{
    CsrMatrix, UnfilledCsr, write_laplacian_row_and_columns,
};
use crate::engine::operators::normals::vertex_normal;
use crate::engine::operators::ring::{RingScratch, prefetch_ring, ring_sums};
use crate::engine::parallel::{VERTEX_CHUNK, split_rows_mut};
use crate::engine::status::VertexStatus;
use crate::engine::vector::{add, axpy, cross, dot, norm, scale};
use lanes::{GroupOutput, LanePlan, MAX_LANE_VALENCE, PassInputs, group_curvatures, lane_valence};
use types::VertexRecord;

pub use types::CurvatureParams;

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

/// Disjoint mutable views of one chunk of vertices, unwritten until the pass stores them.
struct Chunk<'a> {
    first: usize,
    areas: &'a mut [MaybeUninit<f64>],
    mean_curvature_normals: &'a mut [MaybeUninit<[f64; 3]>],
    normals: &'a mut [MaybeUninit<[f64; 3]>],
    mean_curvatures: &'a mut [MaybeUninit<f64>],
    gaussian_curvatures: &'a mut [MaybeUninit<f64>],
    angle_defects: &'a mut [MaybeUninit<f64>],
    k1: &'a mut [MaybeUninit<f64>],
    k2: &'a mut [MaybeUninit<f64>],
    e1: &'a mut [MaybeUninit<[f64; 3]>],
    e2: &'a mut [MaybeUninit<[f64; 3]>],
    status: &'a mut [MaybeUninit<VertexStatus>],
}

impl Chunk<'_> {
    /// Maps the chunk's pages of every output array before the pass writes them (see
    /// [`crate::engine::memory`]).
    fn populate(&mut self) {
        populate_for_write(self.areas);
        populate_for_write(self.mean_curvature_normals);
        populate_for_write(self.normals);
        populate_for_write(self.mean_curvatures);
        populate_for_write(self.gaussian_curvatures);
        populate_for_write(self.angle_defects);
        populate_for_write(self.k1);
        populate_for_write(self.k2);
        populate_for_write(self.e1);
        populate_for_write(self.e2);
        populate_for_write(self.status);
    }

    /// Writes one vertex's values at `local` (its index in the chunk).
    #[inline]
    fn store(&mut self, local: usize, record: VertexRecord) {
        self.areas[local] = MaybeUninit::new(record.area);
        self.mean_curvature_normals[local] = MaybeUninit::new(record.mean_curvature_normal);
        self.normals[local] = MaybeUninit::new(record.normal);
        self.mean_curvatures[local] = MaybeUninit::new(record.mean_curvature);
        self.gaussian_curvatures[local] = MaybeUninit::new(record.gaussian_curvature);
        self.angle_defects[local] = MaybeUninit::new(record.angle_defect);
        self.k1[local] = MaybeUninit::new(record.k1);
        self.k2[local] = MaybeUninit::new(record.k2);
        self.e1[local] = MaybeUninit::new(record.e1);
        self.e2[local] = MaybeUninit::new(record.e2);
        self.status[local] = MaybeUninit::new(record.status);
    }
}

impl VertexCurvatures {
    pub fn len(&self) -> usize {
        self.areas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.areas.is_empty()
    }
}

/// The pass's output arrays before it has written them: allocated, not filled. Zero-filled
/// arrays are free only when the allocator maps fresh pages; arrays it serves from memory an
/// earlier analysis freed (the usual case in a long-running process) it must clear first, on
/// the calling thread, before the parallel pass: about 5 % of the parallel full set at 1M
/// vertices (`perf`, benches/SPEED_LOG.md). Every entry is written exactly once by the pass.
struct Unfilled {
    areas: Vec<MaybeUninit<f64>>,
    mean_curvature_normals: Vec<MaybeUninit<[f64; 3]>>,
    normals: Vec<MaybeUninit<[f64; 3]>>,
    mean_curvatures: Vec<MaybeUninit<f64>>,
    gaussian_curvatures: Vec<MaybeUninit<f64>>,
    angle_defects: Vec<MaybeUninit<f64>>,
    k1: Vec<MaybeUninit<f64>>,
    k2: Vec<MaybeUninit<f64>>,
    principal_directions_1: Vec<MaybeUninit<[f64; 3]>>,
    principal_directions_2: Vec<MaybeUninit<[f64; 3]>>,
    status: Vec<MaybeUninit<VertexStatus>>,
}

impl Unfilled {
    fn new(n: usize) -> Self {
        Self {
            areas: unfilled(n),
            mean_curvature_normals: unfilled(n),
            normals: unfilled(n),
            mean_curvatures: unfilled(n),
            gaussian_curvatures: unfilled(n),
            angle_defects: unfilled(n),
            k1: unfilled(n),
            k2: unfilled(n),
            principal_directions_1: unfilled(n),
            principal_directions_2: unfilled(n),
            status: unfilled(n),
        }
    }

    /// The arrays as results.
    ///
    /// # Safety
    /// Every entry of every array must have been written (by [`Chunk::store`]).
    unsafe fn assume_filled(self) -> VertexCurvatures {
        // SAFETY: forwarded to the caller.
        unsafe {
            VertexCurvatures {
                areas: assume_filled(self.areas),
                mean_curvature_normals: assume_filled(self.mean_curvature_normals),
                normals: assume_filled(self.normals),
                mean_curvatures: assume_filled(self.mean_curvatures),
                gaussian_curvatures: assume_filled(self.gaussian_curvatures),
                angle_defects: assume_filled(self.angle_defects),
                k1: assume_filled(self.k1),
                k2: assume_filled(self.k2),
                principal_directions_1: assume_filled(self.principal_directions_1),
                principal_directions_2: assume_filled(self.principal_directions_2),
                status: assume_filled(self.status),
            }
        }
    }

    fn chunks(&mut self, size: usize) -> Vec<Chunk<'_>> {
        let areas = self.areas.chunks_mut(size);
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
        for a in areas {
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

/// How many vertices ahead the pass prefetches a ring: about one memory latency of work.
const PREFETCH_DISTANCE: usize = 2;

/// Computes every per-vertex quantity of `mesh` (parallel over vertices).
pub fn vertex_curvatures(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
) -> VertexCurvatures {
    curvature_pass(mesh, topology, params, None)
}

/// [`vertex_curvatures`] computed one vertex at a time, without the lane kernel of
/// [`lanes`]: the same bits, more slowly. The reference the benchmarks compare with.
pub fn vertex_curvatures_one_by_one(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
) -> VertexCurvatures {
    curvature_pass_with(mesh, topology, params, None, false)
}

/// [`vertex_curvatures`] and the cotangent stiffness matrix `L` of
/// [`crate::engine::operators::laplacian`] (pattern of `laplacian_pattern`, values equal to
/// `fill_cotan_laplacian`'s bit for bit), in the same pass: the edge weights of `L` are the
/// ones the direction fit already sums, so the matrix costs little more than writing it.
pub fn vertex_curvatures_and_laplacian(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
) -> (VertexCurvatures, CsrMatrix) {
    // The pattern's columns are written with the values, in the pass (one walk of the rows).
    let mut laplacian = UnfilledCsr::new(topology.vertex_count(), |v| topology.neighbors(v).len());
    let vertices = curvature_pass(mesh, topology, params, Some(&mut laplacian));
    // SAFETY: the pass wrote every vertex (each chunk asserts it), and each vertex's whole
    // row (`write_laplacian_row_and_columns` asserts it); the rows cover the matrix.
    (vertices, unsafe { laplacian.assume_filled() })
}

/// The pass behind both entry points: per chunk of vertices, the curvatures and, with a
/// matrix (holding `L`'s pattern), the chunk's rows of `L`. Vertices that the lane kernel takes
/// ([`lanes`]) are computed four at a time, the others (and lanes it hands back) one by one; both
/// give the same bits.
fn curvature_pass(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
    laplacian: Option<&mut UnfilledCsr>,
) -> VertexCurvatures {
    curvature_pass_with(
        mesh,
        topology,
        params,
        laplacian,
        lanes::lanes_apply(params),
    )
}

/// [`curvature_pass`], with the lane kernel or without it (`use_lanes`: the tests compare both).
fn curvature_pass_with(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
    laplacian: Option<&mut UnfilledCsr>,
    use_lanes: bool,
) -> VertexCurvatures {
    let faces = face_terms(mesh, params.ring.degenerate_tolerance);
    let mut out = Unfilled::new(mesh.vertex_count());
    let chunks = out.chunks(VERTEX_CHUNK);
    let (row_offsets, rows): (&[usize], Vec<Option<ChunkRows<'_>>>) = match laplacian {
        Some(UnfilledCsr {
            row_offsets,
            values,
            columns,
        }) => (
            row_offsets,
            split_rows_mut(values, row_offsets, VERTEX_CHUNK)
                .into_iter()
                .zip(split_rows_mut(columns, row_offsets, VERTEX_CHUNK))
                .map(|((_, values), (_, columns))| Some((values, columns)))
                .collect(),
        ),
        None => (&[], chunks.iter().map(|_| None).collect()),
    };
    let pass = PassInputs {
        mesh,
        topology,
        faces: &faces,
        params,
    };
    chunks.into_par_iter().zip(rows).for_each_init(
        || (RingScratch::default(), GroupOutput::default()),
        |(scratch, group_out), (mut chunk, mut rows)| {
            let (first, end) = (chunk.first, chunk.first + chunk.areas.len());
            chunk.populate();
            if let Some((values, columns)) = &mut rows {
                populate_for_write(values);
                populate_for_write(columns);
            }
            let mut writer = ChunkWriter {
                chunk,
                rows,
                row_offsets,
                topology,
                written: 0,
            };
            let mut scalar = |v: usize, writer: &mut ChunkWriter<'_, '_>| {
                let record = vertex(v, scratch, mesh, topology, &faces, params);
                writer.write(v, record, scratch.weights.iter().copied());
            };
            let mut plan = LanePlan::new();
            for v in first..end {
                if v + PREFETCH_DISTANCE < end {
                    prefetch_ring(mesh, topology, &faces, v + PREFETCH_DISTANCE);
                }
                let Some(valence) = use_lanes.then(|| lane_valence(topology, v)).flatten() else {
                    scalar(v, &mut writer);
                    continue;
                };
                let Some(group) = plan.push(v as u32, valence) else {
                    continue;
                };
                group_curvatures(&group, valence, pass, group_out);
                for (lane, &member) in group.iter().enumerate() {
                    match group_out.record(lane) {
                        Some(record) => {
                            let mut sorted = [0.0; MAX_LANE_VALENCE];
                            let weights = if writer.rows.is_some() {
                                let slots = topology.corner_slots(member as usize);
                                group_out.sorted_weights(lane, slots, &mut sorted)
                            } else {
                                &[]
                            };
                            writer.write(member as usize, record, weights.iter().copied())
                        }
                        None => scalar(member as usize, &mut writer),
                    }
                }
            }
            for v in plan.leftovers() {
                scalar(v as usize, &mut writer);
            }
            // Each vertex of the chunk is written once (in order, or in its lane group, or
            // among the leftovers), so `end - first` writes cover the chunk.
            assert_eq!(
                writer.written,
                end - first,
                "the pass left vertices unwritten"
            );
        },
    );
    // SAFETY: every chunk asserted that each of its vertices was written, and the chunks
    // cover the arrays.
    unsafe { out.assume_filled() }
}

/// One chunk's rows of `L`, unwritten until the pass stores them: `(values, columns)`.
type ChunkRows<'a> = (&'a mut [MaybeUninit<f64>], &'a mut [MaybeUninit<u32>]);

/// Writes one chunk's vertices: their values and, with a matrix, their rows of `L`.
struct ChunkWriter<'a, 'b> {
    chunk: Chunk<'a>,
    /// The chunk's rows of `L`'s values and columns (the rows of `chunk.first..`), if `L` is
    /// wanted.
    rows: Option<ChunkRows<'a>>,
    row_offsets: &'b [usize],
    topology: &'b Topology,
    /// Vertices stored so far (each vertex is stored once).
    written: usize,
}

impl ChunkWriter<'_, '_> {
    /// Stores vertex `v`'s values and, with a matrix, its row of `L` (columns, and values from
    /// the edge weights `weights`, in `Topology::neighbors(v)` order).
    #[inline]
    fn write(&mut self, v: usize, record: VertexRecord, weights: impl IntoIterator<Item = f64>) {
        let first = self.chunk.first;
        self.chunk.store(v - first, record);
        self.written += 1;
        if let Some((values, columns)) = &mut self.rows {
            let start = self.row_offsets[v] - self.row_offsets[first];
            let end = self.row_offsets[v + 1] - self.row_offsets[first];
            let neighbors = self.topology.neighbors(v);
            write_laplacian_row_and_columns(
                v,
                neighbors,
                weights,
                &mut values[start..end],
                &mut columns[start..end],
            );
        }
    }
}

/// The per-vertex body of [`vertex_curvatures`]. Leaves the vertex's edge weights `w_ij` in
/// `scratch.weights` (in `topology.neighbors(v)` order; empty at an isolated vertex).
#[inline]
fn vertex(
    v: usize,
    scratch: &mut RingScratch<3>,
    mesh: &TriMesh,
    topology: &Topology,
    faces: &[FaceTerms],
    params: &CurvatureParams,
) -> VertexRecord {
    let mut status = topology.vertex_status()[v];
    let kind = topology.vertex_kind(v);
    if kind == VertexKind::Isolated {
        scratch.weights.clear();
        return VertexRecord::undefined(status);
    }
    let mut face_normal_sum = [0.0; 3];
    let mut edge_len2_sum = 0.0;
    let mut edge_uses = 0usize;
    let ring = ring_sums(v, mesh, topology, faces, &params.ring, scratch, |c| {
        face_normal_sum = add(&face_normal_sum, &cross(&c.edges[0], &c.edges[1]));
        edge_len2_sum += c.edge_len2[0] + c.edge_len2[1];
        edge_uses += 2;
    });
    let mut record = VertexRecord::undefined(status);
    record.area = ring.area;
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
        || angle_weighted_normal_sum(v, mesh, topology, params.ring.degenerate_tolerance),
    );
    match normal {
        Some(n) => record.normal = n,
        // With no non-degenerate face at all, DEGENERATE already says why.
        None if edge_uses > 0 => status.insert(VertexStatus::FOLDED),
        None => {}
    }

    let defect = match kind {
        VertexKind::Interior => TAU - ring.angle_sum,
        VertexKind::Boundary => PI - ring.angle_sum,
        _ => f64::NAN,
    };
    record.angle_defect = defect;
    let gaussian = if kind == VertexKind::Interior && ring.area > 0.0 {
        defect / ring.area
    } else {
        f64::NAN
    };
    record.gaussian_curvature = gaussian;

    if let (Some(k), Some(n)) = (mean_curvature_normal, normal) {
        record.mean_curvature_normal = k;
        // The paper's H = |K| / 2 (section 3.5: K = 2 H n), on the normal's side: so |K| = 2|H|
        // holds at every vertex, also where the normal comes from the faces.
        let h = (0.5 * norm(&k)).copysign(dot(&k, &n));
        record.mean_curvature = h;
        // Eqs. (10)-(11), with the discriminant clamped at 0 (section 5.1).
        let mut discriminant = h * h - gaussian;
        if discriminant < 0.0 {
            status.insert(VertexStatus::CLAMPED);
            discriminant = 0.0;
        }
        let root = discriminant.sqrt();
        record.k1 = h + root;
        record.k2 = h - root;

        if params.principal_directions {
            let mut fitter = TensorFitter::new(n, h, params.direction_fit);
            // In the topology's sum order, as the lane kernel sums.
            for p in topology.neighbor_sum_order(v) {
                let (edge, len2) = (&scratch.edges[p], scratch.edge_len2[p]);
                // Eq. (12)'s quadrature weight (cot a + cot b) |x_i - x_j|^2 / 8.
                let weight = 0.25 * scratch.weights[p] * len2;
                fitter.add_edge_with_len2(edge, len2, params.direction_fit.weight(weight));
            }
            let fit = fitter.solve(params.direction_fit);
            if fit.is_umbilic(params.umbilic_tolerance, length_scale) {
                status.insert(VertexStatus::UMBILIC);
            }
            record.e1 = fit.e1;
            record.e2 = fit.e2;
        }
    }
    record.status = status;
    record
}

/// Sum over the non-degenerate faces of `v` of the angle at `v` times the unit face normal.
pub(crate) fn angle_weighted_normal_sum(
    v: usize,
    mesh: &TriMesh,
    topology: &Topology,
    degenerate_tolerance: f64,
) -> [f64; 3] {
    let mut sum = [0.0; 3];
    for &corner in topology.corners(v) {
        let face = &mesh.faces()[corner as usize / 3];
        let p = face.map(|i| &mesh.positions()[i as usize]);
        let tri = TriangleGeometry::new(p, degenerate_tolerance);
        if !tri.degenerate {
            let normal = tri.area_vector();
            axpy(
                &mut sum,
                tri.angle(corner as usize % 3) * tri.inverse_double_area,
                &normal,
            );
        }
    }
    sum
}
