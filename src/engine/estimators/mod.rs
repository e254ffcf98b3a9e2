//! Curvature estimators beside the paper's operator: per-vertex `H`, `K`, `k1`, `k2` and the
//! principal directions fitted over a neighbourhood, for meshes too irregular for the one-ring
//! cotangent formulas (scans, decimated assets).
//!
//! - [`Estimator::Meyer`] (the default): the paper's operators, exactly as
//!   [`crate::engine::operators::curvature`] computes them; nothing here runs.
//! - [`Estimator::Rusinkiewicz`]: per-face second fundamental forms from normal differences
//!   (Rusinkiewicz 2004), rotated into the vertex frames and averaged with the mixed areas
//!   ([`rusinkiewicz`]).
//! - [`Estimator::Jet`]: an osculating jet of degree 2 to 4 fitted in a PCA frame (Cazals and
//!   Pouget 2005; [`jet`]).
//! - [`Estimator::Icc`]: interpolated corrected curvature measures (Lachaud, Romon, Thibert and
//!   Coeurjolly 2020; [`icc`]).
//!
//! Every estimator replaces only `H`, `K_G`, `k1`, `k2`, `e1`, `e2` and the curvature flags of
//! the analysis: the vertex area, the mean curvature normal `K = (L x) / A`, the normal, the
//! angle defect and `L` stay Meyer's (they are the paper's operator, not an estimate of it).
//!
//! Conventions, as the paper's pass: curvatures in 1 / mesh units, `H > 0` where the surface
//! bends away from its normal (a sphere wound counter-clockwise seen from outside has
//! `H = +1/r`), `k1 >= k2` by signed value, `e1` the unit tangent direction of `k1` in the
//! tangent plane of the output normal and `e2 = n x e1`. The neighbourhood radius is given in
//! units of the mesh's mean edge length `h` ([`EstimatorParams::radius`]); radius 0 is the
//! one-ring. Boundary vertices get values (each estimator is defined there) and keep their
//! `boundary` flag; vertices with no normal (folded, isolated) or no single tangent plane
//! (non-manifold) keep the paper pass's undefined values. Where a neighbourhood has too few
//! points for the fit even after growing through the whole component, the vertex keeps the
//! paper's one-ring values and is flagged [`VertexStatus::SPARSE_NEIGHBOURHOOD`].

mod dense;
pub mod icc;
pub mod jet;
mod jet_lanes;
mod neighbourhood;
pub mod rusinkiewicz;
mod visit;

#[cfg(test)]
mod tests;

use rayon::prelude::*;

use crate::engine::memory::{assume_filled, populate_for_write, unfilled};
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::curvature::VertexCurvatures;
use crate::engine::operators::curvature::lane_math::LANES;
use crate::engine::parallel::VERTEX_CHUNK;
use crate::engine::status::VertexStatus;
use crate::engine::vector::{cross, dot, normalized, tangent_basis};

pub use neighbourhood::vertex_normals_by_angle;

/// Which estimator gives the per-vertex curvatures (names in [`crate::engine::options`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Estimator {
    /// The paper's one-ring operators (Meyer et al. 2002), bit for bit the default pass.
    #[default]
    Meyer,
    /// Per-face second fundamental forms from normal differences (Rusinkiewicz 2004).
    Rusinkiewicz,
    /// Osculating jet fitting (Cazals and Pouget 2005).
    Jet,
    /// Interpolated corrected curvature measures (Lachaud et al. 2020).
    Icc,
}

impl Estimator {
    /// The neighbourhood radius used when none is given, in units of the mean edge length `h`
    /// (chosen from the measurements in docs/accuracy.md).
    pub fn default_radius(self) -> f64 {
        match self {
            Estimator::Meyer | Estimator::Rusinkiewicz => 0.0,
            Estimator::Jet => 2.0,
            Estimator::Icc => 1.0,
        }
    }

    /// Whether the estimator takes a neighbourhood radius (`meyer` is the one-ring operator).
    pub fn takes_radius(self) -> bool {
        self != Estimator::Meyer
    }

    /// What the summary's neighbourhood sizes count: `"faces"` (icc sums face measures) or
    /// `"vertices"` (the others fit over points).
    pub fn neighbourhood_unit(self) -> &'static str {
        match self {
            Estimator::Icc => "faces",
            _ => "vertices",
        }
    }
}

/// The smallest and largest accepted jet degree.
pub const JET_DEGREES: std::ops::RangeInclusive<u8> = 2..=4;
/// The largest accepted radius, in units of the mean edge length.
pub const MAX_RADIUS: f64 = 16.0;
/// The default jet degree.
pub const DEFAULT_JET_DEGREE: u8 = 2;

/// Options of the estimator pass. `None` fields take the estimator's default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorParams {
    pub estimator: Estimator,
    /// Neighbourhood radius in units of the mesh's mean edge length `h`; 0 is the one-ring.
    /// `None`: [`Estimator::default_radius`].
    pub radius: Option<f64>,
    /// Degree of the jet (2 to 4), `jet` only. `None`: [`DEFAULT_JET_DEGREE`].
    pub jet_degree: Option<u8>,
}

impl EstimatorParams {
    /// The radius in units of `h`.
    pub fn radius_in_h(&self) -> f64 {
        self.radius
            .unwrap_or_else(|| self.estimator.default_radius())
    }

    pub fn jet_degree(&self) -> u8 {
        self.jet_degree.unwrap_or(DEFAULT_JET_DEGREE)
    }
}

/// What the estimator pass reports for the result's `summary.estimator`.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSummary {
    pub estimator: Estimator,
    /// The radius in units of `h`.
    pub radius_in_h: f64,
    /// The mean edge length `h` (mesh units).
    pub mean_edge_length: f64,
    /// `histogram[s]`: how many vertices had a neighbourhood of `s` points (or faces, for icc;
    /// [`Estimator::neighbourhood_unit`]); only vertices the estimator computed count.
    pub neighbourhood_histogram: Vec<u64>,
}

impl EstimatorSummary {
    /// The radius in mesh units, `radius_in_h * h`.
    pub fn radius(&self) -> f64 {
        self.radius_in_h * self.mean_edge_length
    }

    /// The neighbourhood sizes' `(min, median, max)` (the lower median), `None` when no vertex
    /// was computed.
    pub fn neighbourhood_sizes(&self) -> Option<(usize, usize, usize)> {
        let total: u64 = self.neighbourhood_histogram.iter().sum();
        if total == 0 {
            return None;
        }
        let min = self.neighbourhood_histogram.iter().position(|&c| c > 0)?;
        let max = self.neighbourhood_histogram.iter().rposition(|&c| c > 0)?;
        let half = total.div_ceil(2);
        let mut seen = 0;
        let median = self
            .neighbourhood_histogram
            .iter()
            .position(|&c| {
                seen += c;
                seen >= half
            })
            .unwrap_or(max);
        Some((min, median, max))
    }

    /// Adds the counts of `other` (a disjoint surface analysed with the same options); `h`
    /// becomes the mean weighted by `weights` (the meshes' edge counts).
    pub fn merge(&mut self, other: &EstimatorSummary, weights: (f64, f64)) {
        let (a, b) = weights;
        self.mean_edge_length = if a + b > 0.0 {
            (self.mean_edge_length * a + other.mean_edge_length * b) / (a + b)
        } else {
            f64::NAN
        };
        let len = self
            .neighbourhood_histogram
            .len()
            .max(other.neighbourhood_histogram.len());
        self.neighbourhood_histogram.resize(len, 0);
        for (s, c) in other.neighbourhood_histogram.iter().enumerate() {
            self.neighbourhood_histogram[s] += c;
        }
    }
}

/// One vertex's estimate, before it is written over the paper pass's values.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Estimate {
    pub mean_curvature: f64,
    pub gaussian_curvature: f64,
    pub k1: f64,
    pub k2: f64,
    /// Unit tangent direction of `k1` (any tangent plane; projected on the output normal's).
    pub e1: [f64; 3],
    /// The principal curvatures are (nearly) equal: `e1` is arbitrary.
    pub umbilic: bool,
    /// `H^2 < K` from independent `H` and `K` estimates: `k1 = k2 = H`.
    pub clamped: bool,
}

/// One vertex's outcome: its estimate (or `None`: too few points) and neighbourhood size.
pub(crate) type VertexOutcome = (Option<Estimate>, usize);

/// Relative spread of `k1 - k2` below which a vertex is flagged umbilic, as the paper pass's
/// tensor fit (`CurvatureParams::umbilic_tolerance`).
const UMBILIC_TOLERANCE: f64 = 0.01;

impl Estimate {
    /// The estimate of a symmetric tangent tensor with eigenvalues `l1 >= l2` and unit
    /// eigenvector `e1` of `l1`: `H` and `K` from its trace and determinant.
    pub(crate) fn from_principal(l1: f64, l2: f64, e1: [f64; 3], length_scale: f64) -> Self {
        Self {
            mean_curvature: 0.5 * (l1 + l2),
            gaussian_curvature: l1 * l2,
            k1: l1,
            k2: l2,
            e1,
            umbilic: is_umbilic(l1, l2, length_scale),
            clamped: false,
        }
    }
}

impl Estimate {
    /// The estimate of independent `H` and `K` estimates, with `k1, k2 = H +- sqrt(H^2 - K)`
    /// (eqs. 10-11 of the paper; flagged `clamped` where `H^2 < K`) and the direction `e1`.
    pub(crate) fn from_mean_and_gaussian(
        mean_curvature: f64,
        gaussian_curvature: f64,
        e1: [f64; 3],
        length_scale: f64,
    ) -> Option<Self> {
        let discriminant = mean_curvature * mean_curvature - gaussian_curvature;
        let root = discriminant.max(0.0).sqrt();
        let (k1, k2) = (mean_curvature + root, mean_curvature - root);
        [mean_curvature, gaussian_curvature]
            .iter()
            .all(|x| x.is_finite())
            .then_some(Self {
                mean_curvature,
                gaussian_curvature,
                k1,
                k2,
                e1,
                umbilic: is_umbilic(k1, k2, length_scale),
                clamped: discriminant < 0.0,
            })
    }
}

/// Whether `k1 - k2` is within [`UMBILIC_TOLERANCE`] of the larger magnitude, or flat at the
/// scale `length_scale` (the paper pass's test).
pub(crate) fn is_umbilic(k1: f64, k2: f64, length_scale: f64) -> bool {
    let spread = k1 - k2;
    spread <= UMBILIC_TOLERANCE * k1.abs().max(k2.abs()) || spread * length_scale <= 1e-10
}

/// The flags of the paper pass that the estimators keep: topology and geometry, not the
/// paper's own fit (`clamped`, `umbilic`, which each estimator sets anew).
const KEPT_FLAGS: VertexStatus = VertexStatus::from_bits(
    VertexStatus::BOUNDARY.bits()
        | VertexStatus::NON_MANIFOLD.bits()
        | VertexStatus::ISOLATED.bits()
        | VertexStatus::DEGENERATE.bits()
        | VertexStatus::FOLDED.bits()
        | VertexStatus::INCONSISTENT_ORIENTATION.bits(),
);

/// Flags under which no estimator computes: no normal or no single tangent plane.
const NOT_ESTIMATED: VertexStatus = VertexStatus::from_bits(
    VertexStatus::NON_MANIFOLD.bits() | VertexStatus::ISOLATED.bits() | VertexStatus::FOLDED.bits(),
);

/// Replaces the curvatures of `vertices` (the paper pass's, for `mesh`) by the estimator's,
/// and returns the summary; `None` for [`Estimator::Meyer`], which changes nothing.
pub fn apply_estimator(
    mesh: &TriMesh,
    topology: &Topology,
    vertices: &mut VertexCurvatures,
    params: &EstimatorParams,
) -> Option<EstimatorSummary> {
    if params.estimator == Estimator::Meyer {
        return None;
    }
    let h = mesh.mean_edge_length();
    let radius_in_h = params.radius_in_h();
    let radius = radius_in_h * h;
    let order = visit::VisitOrder::face_first(mesh);
    // The estimators orient their jets' frames by the angle-weighted normals, and leave out
    // the vertices where those are undefined; but they compute them only where the faces do
    // not orient a frame (`jet::MeshNormal`): no pass over every vertex's.
    let estimable = |v: usize| !vertices.status[v].intersects(NOT_ESTIMATED);
    // Rusinkiewicz's tensors and the corrected measures are built from normal differences
    // along edges: they need fitted normals, not the faces'. Rusinkiewicz's the one-ring jets'
    // (measured there), the corrected measures the more accurate and slower jets through the
    // vertex over two rings (docs/estimators-log.md, "Jets through the vertex and centred
    // weights").
    // Either is undefined (NaN) exactly where the angle-weighted normal is.
    let fitted = match params.estimator {
        Estimator::Rusinkiewicz => jet::fitted_normals_at_scale(mesh, topology, &[], h, &order),
        Estimator::Icc => jet::nested_fitted_normals_at_scale(mesh, topology, &[], h, &order),
        _ => Vec::new(),
    };
    let computed = |v: usize| estimable(v) && fitted[v].iter().all(|c| c.is_finite());
    let input = |normals, computed| EstimatorInput {
        mesh,
        topology,
        normals,
        radius,
        mean_edge_length: h,
        computed,
        order: &order,
    };
    let outcomes: Vec<Option<VertexOutcome>> = match params.estimator {
        Estimator::Meyer => unreachable!("handled above"),
        Estimator::Rusinkiewicz => rusinkiewicz::estimate(&input(&fitted, &computed)),
        Estimator::Jet => jet::estimate(&input(&[], &estimable), params.jet_degree()),
        Estimator::Icc => icc::estimate(&input(&fitted, &computed)),
    };
    // Written back in parallel (each vertex's entries alone), the histogram summed by pieces.
    let histogram = outcomes
        .par_iter()
        .with_min_len(VERTEX_CHUNK)
        .fold(Vec::new, |mut histogram: Vec<u64>, outcome| {
            if let Some((_, size)) = *outcome {
                if histogram.len() <= size {
                    histogram.resize(size + 1, 0);
                }
                histogram[size] += 1;
            }
            histogram
        })
        .reduce(Vec::new, add_histograms);
    (
        outcomes.into_par_iter(),
        vertices.status.par_iter_mut(),
        vertices.mean_curvatures.par_iter_mut(),
        vertices.gaussian_curvatures.par_iter_mut(),
        vertices.k1.par_iter_mut(),
        vertices.k2.par_iter_mut(),
        vertices.normals.par_iter(),
        vertices.principal_directions_1.par_iter_mut(),
        vertices.principal_directions_2.par_iter_mut(),
    )
        .into_par_iter()
        .with_min_len(VERTEX_CHUNK)
        .for_each(|(outcome, status, h, k, k1, k2, normal, e1, e2)| {
            let Some((estimate, _)) = outcome else {
                return;
            };
            let Some(e) = estimate else {
                status.insert(VertexStatus::SPARSE_NEIGHBOURHOOD);
                return;
            };
            let mut flags = status.intersection(KEPT_FLAGS);
            if e.umbilic {
                flags.insert(VertexStatus::UMBILIC);
            }
            if e.clamped {
                flags.insert(VertexStatus::CLAMPED);
            }
            *status = flags;
            (*h, *k, *k1, *k2) = (e.mean_curvature, e.gaussian_curvature, e.k1, e.k2);
            (*e1, *e2) = tangent_frame(normal, &e.e1);
        });
    Some(EstimatorSummary {
        estimator: params.estimator,
        radius_in_h,
        mean_edge_length: h,
        neighbourhood_histogram: histogram,
    })
}

/// The sum of two neighbourhood histograms (as long as the longer).
fn add_histograms(mut a: Vec<u64>, b: Vec<u64>) -> Vec<u64> {
    if a.len() < b.len() {
        return add_histograms(b, a);
    }
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
    a
}

/// `(e1, n x e1)` with `e1` the unit projection of `direction` on the plane of the unit
/// normal `n`, so that `(e1, e2, n)` is right-handed; the tangent basis of `n` when the
/// direction is along `n`.
fn tangent_frame(n: &[f64; 3], direction: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
    let along = dot(direction, n);
    let projected = std::array::from_fn(|k| direction[k] - along * n[k]);
    let e1 = normalized(&projected).unwrap_or_else(|| tangent_basis(n).0);
    (e1, cross(n, &e1))
}

/// What an estimator reads.
pub(crate) struct EstimatorInput<'a> {
    pub mesh: &'a TriMesh,
    pub topology: &'a Topology,
    /// Unit vertex normals, one a vertex: the one-ring jets' ([`jet::fitted_normals`]) for
    /// `rusinkiewicz`, the jets' through the vertex over two rings
    /// ([`jet::nested_fitted_normals`]) for `icc`; for `jet` the angle-weighted ones (its
    /// frames' orientation only) or, as the estimator pass has it, none: `jet` then computes
    /// the few it needs.
    pub normals: &'a [[f64; 3]],
    /// The neighbourhood radius in mesh units (0: the one-ring).
    pub radius: f64,
    /// The mesh's mean edge length `h` (mesh units), the scale of the umbilic test: computed
    /// once (a serial pass over the faces, about 25 ms for a million vertices).
    pub mean_edge_length: f64,
    /// Which vertices get an estimate.
    pub computed: &'a (dyn Fn(usize) -> bool + Sync),
    /// The order in which the per-vertex passes visit the vertices
    /// ([`visit::VisitOrder::face_first`]).
    pub order: &'a visit::VisitOrder,
}

impl EstimatorInput<'_> {
    /// `per_face(corners, corner_normals)` for every face of the mesh, in parallel, in face
    /// order. The output is written once, in chunks whose pages are mapped just before
    /// ([`populate_for_write`]; huge pages where the kernel allows, [`unfilled`]): collected by
    /// rayon, the 144 MB of `icc`'s face measures for a million vertices took a page fault per
    /// 4 KiB.
    pub(crate) fn per_face<T: Send>(
        &self,
        per_face: impl Fn([&[f64; 3]; 3], [&[f64; 3]; 3]) -> T + Sync + Send,
    ) -> Vec<T> {
        /// Faces per parallel piece.
        const FACE_CHUNK: usize = 8192;
        let positions = self.mesh.positions();
        let faces = self.mesh.faces();
        let mut values = unfilled(faces.len());
        values
            .par_chunks_mut(FACE_CHUNK)
            .zip(faces.par_chunks(FACE_CHUNK))
            .for_each(|(slots, faces)| {
                populate_for_write(slots);
                for (slot, f) in slots.iter_mut().zip(faces) {
                    slot.write(per_face(
                        f.map(|i| &positions[i as usize]),
                        f.map(|i| &self.normals[i as usize]),
                    ));
                }
            });
        // SAFETY: the chunks cover every entry, and each was written above.
        unsafe { assume_filled(values) }
    }

    /// [`visit::per_vertex`] over the mesh's vertices in [`Self::order`], each chunk's scratch
    /// made by `init(vertex_count)` when the pool has none.
    pub(crate) fn per_vertex<S: Send>(
        &self,
        init: impl Fn(usize) -> S + Sync + Send,
        per_vertex_outcome: impl Fn(&mut S, usize) -> Option<VertexOutcome> + Sync + Send,
    ) -> Vec<Option<VertexOutcome>> {
        let vertex_count = self.mesh.vertex_count();
        visit::per_vertex(
            self.order,
            self.computed,
            || init(vertex_count),
            per_vertex_outcome,
        )
    }

    /// [`Self::per_vertex`] with the vertices handed over in groups of up to [`LANES`] of the
    /// order ([`visit::per_vertex_groups`]), the ones `computed` rejects left out:
    /// `outcomes(scratch, group)` gives the group's outcomes in its order (entries past its
    /// length are ignored).
    pub(crate) fn per_vertex_groups<S: Send>(
        &self,
        init: impl Fn(usize) -> S + Sync + Send,
        outcomes: impl Fn(&mut S, &[usize]) -> [Option<VertexOutcome>; LANES] + Sync + Send,
    ) -> Vec<Option<VertexOutcome>> {
        let vertex_count = self.mesh.vertex_count();
        visit::per_vertex_groups(
            self.order,
            || init(vertex_count),
            |scratch, group: &[usize]| {
                // The computed vertices of the group, in its order.
                let mut computed = [0; LANES];
                let mut count = 0;
                let accepted: [bool; LANES] = std::array::from_fn(|i| {
                    let accept = group.get(i).is_some_and(|&v| (self.computed)(v));
                    if accept {
                        computed[count] = group[i];
                        count += 1;
                    }
                    accept
                });
                let mut values = outcomes(scratch, &computed[..count]).into_iter();
                let mut out = [None; LANES];
                for (slot, accept) in out.iter_mut().zip(accepted) {
                    if accept {
                        *slot = values.next().flatten();
                    }
                }
                out
            },
        )
    }
}
