//! The per-face values of the 1-ring sums, computed once per face.
//!
//! Every vertex of a face needs the face's three cotangents (its own corner's for the angle
//! sum, the two others for the Laplacian and the mixed area) and, at obtuse faces, its area.
//! Computing them in each of the three vertices' passes repeats the face's square root and
//! division three times; a parallel pass over the faces computes them once, four faces at a
//! time in vector lanes (about 45 ms for two million faces on one core, 87 instructions per
//! face against 155 one at a time), in the face's own vertex order (canonical: every vertex
//! reads the same bits, which keeps `L` exactly symmetric), and the vertex pass reads them back.
//!
//! Memory: 32 bytes per face (64 MiB for two million faces), one aligned half cache line, so
//! that a corner's read touches one line.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::engine::geometry::{AreaKind, TriangleGeometry};
use crate::engine::memory::{assume_filled, populate_for_write, unfilled};
use crate::engine::mesh::SurfaceMesh;
use crate::engine::operators::curvature::lane_math::{LANES, Lanes, cross3, dot, select};
use crate::engine::simd::avx2_or_portable;

/// Faces per parallel task of [`face_terms`].
const FACE_CHUNK: usize = 8192;

/// The canonical cotangents and twice the area of one triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
pub struct FaceTerms {
    /// `cot` of the angle at corner `k` ([`TriangleGeometry::cot`]); 0 on a degenerate face.
    pub cot: [f64; 3],
    /// Twice the area, mesh units squared; -1 marks a degenerate face.
    double_area: f64,
}

impl FaceTerms {
    /// The terms of the face with geometry `tri`.
    #[inline]
    pub fn new<const N: usize>(tri: &TriangleGeometry<N>) -> Self {
        if tri.degenerate {
            return Self {
                cot: [0.0; 3],
                double_area: -1.0,
            };
        }
        Self {
            cot: [tri.cot(0), tri.cot(1), tri.cot(2)],
            double_area: tri.double_area,
        }
    }

    /// Zero or near-zero area by the scale-invariant test of [`TriangleGeometry::new`]: the
    /// face contributes nothing to the Laplacian or the areas.
    #[inline]
    pub fn is_degenerate(&self) -> bool {
        self.double_area < 0.0
    }

    /// Twice the face's area (mesh units squared); -1 on a degenerate face.
    #[inline]
    pub fn double_area(&self) -> f64 {
        self.double_area
    }

    /// Share of corner `k` in the vertex area of the given kind, as
    /// [`TriangleGeometry::corner_area`]: `len2_next` and `len2_prev` are the squared lengths
    /// of the corner's edges to the face's next and previous vertex (opposite corners `k + 2`
    /// and `k + 1`). The Voronoi share is eq. (7) restricted to the face,
    /// `(|x_k x_{k+1}|^2 cot_{k+2} + |x_k x_{k+2}|^2 cot_{k+1}) / 8`; 0 on a degenerate face.
    #[inline]
    pub fn corner_area(&self, k: usize, kind: AreaKind, len2_next: f64, len2_prev: f64) -> f64 {
        if self.is_degenerate() {
            return 0.0;
        }
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        let voronoi = || (len2_next * self.cot[k2] + len2_prev * self.cot[k1]) * 0.125;
        match kind {
            AreaKind::Barycentric => 0.5 * self.double_area / 3.0,
            AreaKind::Voronoi => voronoi(),
            AreaKind::Mixed => {
                // cot has the sign of the corner's dot product: >= 0 at a non-obtuse corner.
                if self.cot.iter().all(|&c| c >= 0.0) {
                    voronoi()
                } else if self.cot[k] < 0.0 {
                    0.25 * self.double_area
                } else {
                    0.125 * self.double_area
                }
            }
        }
    }
}

/// The terms of every face of `mesh`, in face order (parallel over faces, four faces at a time
/// in vector lanes; see [`group_terms`]).
pub fn face_terms<const N: usize>(
    mesh: &SurfaceMesh<N>,
    degenerate_tolerance: f64,
) -> Vec<FaceTerms> {
    let (positions, faces) = (mesh.positions(), mesh.faces());
    let mut terms = unfilled(faces.len());
    terms
        .par_chunks_mut(FACE_CHUNK)
        .zip(faces.par_chunks(FACE_CHUNK))
        .for_each(|(out, faces)| {
            populate_for_write(out);
            fill_terms(faces, positions, degenerate_tolerance, out)
        });
    // SAFETY: `fill_terms` wrote every element of each chunk, and the chunks cover `terms`.
    unsafe { assume_filled(terms) }
}

/// The terms of `faces` into `out` (same length), four faces at a time.
fn fill_terms<const N: usize>(
    faces: &[[u32; 3]],
    positions: &[[f64; N]],
    degenerate_tolerance: f64,
    out: &mut [MaybeUninit<FaceTerms>],
) {
    avx2_or_portable!(
        fill_terms_avx2,
        fill_terms_portable(faces, positions, degenerate_tolerance, out)
    )
}

/// [`fill_terms_portable`] compiled for AVX2 (no FMA: fused operations would change the bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_terms_avx2<const N: usize>(
    faces: &[[u32; 3]],
    positions: &[[f64; N]],
    degenerate_tolerance: f64,
    out: &mut [MaybeUninit<FaceTerms>],
) {
    fill_terms_portable(faces, positions, degenerate_tolerance, out);
}

#[inline(always)]
fn fill_terms_portable<const N: usize>(
    faces: &[[u32; 3]],
    positions: &[[f64; N]],
    degenerate_tolerance: f64,
    out: &mut [MaybeUninit<FaceTerms>],
) {
    let mut groups = faces.chunks_exact(LANES);
    let mut outs = out.chunks_exact_mut(LANES);
    for (group, out) in (&mut groups).zip(&mut outs) {
        let group: &[[u32; 3]; LANES] = group.try_into().expect("chunks of LANES");
        let terms = group_terms(group, positions, degenerate_tolerance);
        for (o, t) in out.iter_mut().zip(terms) {
            o.write(t);
        }
    }
    for (f, o) in groups.remainder().iter().zip(outs.into_remainder()) {
        let p = f.map(|v| &positions[v as usize]);
        o.write(FaceTerms::new(&TriangleGeometry::new(
            p,
            degenerate_tolerance,
        )));
    }
}

/// `crate::engine::vector::wedge_norm` per lane, same operations.
#[inline(always)]
fn wedge_norm_lanes<const N: usize>(a: &[Lanes; N], b: &[Lanes; N]) -> Lanes {
    if N == 3 {
        let c = cross3(&[a[0], a[1], a[2]], &[b[0], b[1], b[2]]);
        return dot(&c, &c).sqrt();
    }
    let mut s = Lanes::ZERO;
    for p in 0..N {
        for q in p + 1..N {
            let m = a[p] * b[q] - a[q] * b[p];
            s = s + m * m;
        }
    }
    s.sqrt()
}

/// The positions of corner `k` of the four faces of `group`, coordinate by coordinate.
#[inline(always)]
fn corner_lanes<const N: usize>(
    group: &[[u32; 3]; LANES],
    k: usize,
    positions: &[[f64; N]],
) -> [Lanes; N] {
    let p: [&[f64; N]; LANES] = std::array::from_fn(|l| &positions[group[l][k] as usize]);
    std::array::from_fn(|c| Lanes::from_fn(|l| p[l][c]))
}

/// [`FaceTerms::new`]`(&`[`TriangleGeometry::new`]`(..))` for four faces, one per lane: the
/// same operations in the same order, so the same bits as one face at a time (a test checks).
/// Four faces' square roots and divisions share one vector instruction each.
#[inline(always)]
fn group_terms<const N: usize>(
    group: &[[u32; 3]; LANES],
    positions: &[[f64; N]],
    degenerate_tolerance: f64,
) -> [FaceTerms; LANES] {
    // Named functions, not closures: a closure may be compiled apart, without the caller's AVX2.
    let p0 = corner_lanes(group, 0, positions);
    let p1 = corner_lanes(group, 1, positions);
    let p2 = corner_lanes(group, 2, positions);
    let e0: [Lanes; N] = std::array::from_fn(|c| p2[c] - p1[c]);
    let e1: [Lanes; N] = std::array::from_fn(|c| p0[c] - p2[c]);
    let e2: [Lanes; N] = std::array::from_fn(|c| p1[c] - p0[c]);
    let edge_len2 = [dot(&e0, &e0), dot(&e1, &e1), dot(&e2, &e2)];
    let corner_dots = [-dot(&e2, &e1), -dot(&e0, &e2), -dot(&e1, &e0)];
    let double_area = wedge_norm_lanes(&e1, &e2);
    // TriangleMetric::from_metric.
    let longest = edge_len2[0].max(edge_len2[1]).max(edge_len2[2]);
    let inverse_double_area = Lanes::splat(1.0) / double_area;
    let sound = double_area.gt(Lanes::splat(degenerate_tolerance) * longest);
    // A degenerate face's terms: zero cotangents, and -1 for its double area.
    let cot = corner_dots.map(|d| select(sound, d * inverse_double_area, Lanes::ZERO));
    let double_area = select(sound, double_area, Lanes::splat(-1.0));
    std::array::from_fn(|l| FaceTerms {
        cot: cot.map(|c| c.0[l]),
        double_area: double_area.0[l],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE;

    #[test]
    fn corner_areas_match_the_triangle_geometry() {
        // Acute, right, obtuse and degenerate triangles, every corner, every kind.
        let triangles: [[[f64; 3]; 3]; 4] = [
            [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [0.4, 0.9, 0.2]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 0.2, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1e-15, 0.0]],
        ];
        for p in &triangles {
            let tri = TriangleGeometry::new([&p[0], &p[1], &p[2]], 1e-12);
            let terms = FaceTerms::new(&tri);
            assert_eq!(terms.is_degenerate(), tri.degenerate);
            for k in 0..3 {
                let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
                for kind in [AreaKind::Mixed, AreaKind::Voronoi, AreaKind::Barycentric] {
                    let got = terms.corner_area(k, kind, tri.edge_len2[k2], tri.edge_len2[k1]);
                    let want = tri.corner_area(k, kind);
                    assert!(
                        (got - want).abs() <= 1e-15 * tri.area().max(1e-300),
                        "{kind:?} {k}"
                    );
                }
                if !tri.degenerate {
                    assert_eq!(terms.cot[k], tri.cot(k));
                }
            }
        }
    }

    /// One face at a time, the reference for the lane kernel.
    fn face_terms_one_by_one<const N: usize>(mesh: &SurfaceMesh<N>, tol: f64) -> Vec<FaceTerms> {
        let p = mesh.positions();
        mesh.faces()
            .iter()
            .map(|f| FaceTerms::new(&TriangleGeometry::new(f.map(|v| &p[v as usize]), tol)))
            .collect()
    }

    fn assert_bit_equal(got: &[FaceTerms], want: &[FaceTerms], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        for (f, (g, w)) in got.iter().zip(want).enumerate() {
            let bits =
                |t: &FaceTerms| [t.cot[0], t.cot[1], t.cot[2], t.double_area].map(f64::to_bits);
            assert_eq!(bits(g), bits(w), "{what}: face {f}: {g:?} against {w:?}");
        }
    }

    /// Random faces over random points in R^N at scale `scale`, with slivers, collinear and
    /// obtuse faces among them.
    fn random_mesh<const N: usize>(faces: usize, scale: f64, seed: u64) -> SurfaceMesh<N> {
        let mut rng = crate::engine::shapes::SplitMix64::new(seed);
        let vertices = faces + 3;
        let mut positions: Vec<[f64; N]> = (0..vertices)
            .map(|_| std::array::from_fn(|_| rng.symmetric(scale)))
            .collect();
        let mut triangles = Vec::with_capacity(faces);
        for f in 0..faces {
            let a = rng.below(vertices as u64) as u32;
            let b = (a + 1 + rng.below(vertices as u64 - 1) as u32) % vertices as u32;
            let mut c = rng.below(vertices as u64) as u32;
            while c == a || c == b {
                c = (c + 1) % vertices as u32;
            }
            match f % 7 {
                // c on the segment ab (collinear: zero area), or within 1e-13 of it (a sliver).
                0 | 1 => {
                    let (pa, pb) = (positions[a as usize], positions[b as usize]);
                    let t = rng.unit();
                    let off = if f % 7 == 0 { 0.0 } else { 1e-13 * scale };
                    positions[c as usize] =
                        std::array::from_fn(|k| pa[k] + t * (pb[k] - pa[k]) + off);
                }
                // c far beyond the segment's end: obtuse at b.
                2 => {
                    let (pa, pb) = (positions[a as usize], positions[b as usize]);
                    positions[c as usize] =
                        std::array::from_fn(|k| pb[k] + 3.0 * (pb[k] - pa[k]) + 0.1 * scale);
                }
                _ => {}
            }
            triangles.push([a, b, c]);
        }
        SurfaceMesh::new(positions, triangles).expect("valid random mesh")
    }

    #[test]
    fn lane_kernel_matches_one_face_at_a_time_bit_for_bit() {
        // Face counts around the lane width and past one parallel chunk; scales from tiny to
        // huge (where squared lengths overflow to infinity); R^3 and R^5.
        for (faces, scale, seed) in [
            (1, 1.0, 1),
            (3, 1.0, 2),
            (4, 1.0, 3),
            (7, 1.0, 4),
            (4099, 1.0, 5),
            (FACE_CHUNK + 13, 2.5, 6),
            (999, 1e-150, 7),
            (999, 1e150, 8),
            (999, 1e200, 9),
        ] {
            for tol in [DEFAULT_DEGENERATE_TOLERANCE, 0.0, 1e-3] {
                let what = format!("{faces} faces, scale {scale:e}, tolerance {tol:e}");
                let m3 = random_mesh::<3>(faces, scale, seed);
                let want = face_terms_one_by_one(&m3, tol);
                assert_bit_equal(&face_terms(&m3, tol), &want, &what);
                let m5 = random_mesh::<5>(faces, scale, seed);
                let want = face_terms_one_by_one(&m5, tol);
                assert_bit_equal(&face_terms(&m5, tol), &want, &format!("R^5, {what}"));
            }
        }
        // The cases the random meshes must contain for the comparison to mean something.
        let terms = face_terms_one_by_one(&random_mesh::<3>(4099, 1.0, 5), 1e-12);
        assert!(terms.iter().any(FaceTerms::is_degenerate));
        assert!(terms.iter().any(|t| t.cot.iter().any(|&c| c < 0.0)));
    }
}
