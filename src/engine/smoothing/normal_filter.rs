//! The feature-preserving pre-mollifier of the anisotropic flow's classification.
//!
//! Section 6.3 classifies each vertex by its principal curvatures and says that, the flow being
//! ill-posed, "pre-mollification techniques \[PR99\] ... should be used". A linear mollifier (one
//! isotropic implicit step) blurs a sharp edge as much as the noise around it: with noise larger
//! than an edge length (the quality benchmark's ±3 %), the classification of the linearly
//! mollified fandisk finds only about 65 % of the true feature vertices, and one vertex in two
//! that it calls a feature is not one. This mollifier keeps the features:
//!
//! 1. the guidance: face normals of the linearly mollified surface (`(M + dt_m L) x' = M x`);
//! 2. a joint bilateral filter of the face normals (guided mesh normal filtering, Zhang et al.
//!    2015; bilateral normal filtering, Zheng et al. 2011): each face's normal becomes the
//!    normalised sum over the faces sharing a vertex with it of
//!    `A_j exp(-|c_i - c_j|^2 / 2 s^2) exp(-|g_i - g_j|^2 / 2 r^2) n_j`, with `A_j` the face
//!    area, `c` centroids, `g` the guidance normals, `s` a multiple of the mean centroid
//!    distance and `r` dimensionless (a difference of unit normals); the first pass averages
//!    the actual normals, later passes the filtered ones (a rolling guidance);
//! 3. the vertex update of Sun et al. 2007: a copy of the vertices moves to fit the filtered
//!    normals, `x_i += 1/|F_i| sum_f n_f (n_f . (c_f - x_i))`, Jacobi iterations.
//!
//! Only the classification reads the result: the flow still moves the actual surface by the
//! paper's weights.

use glam::DVec3;
use rayon::prelude::*;

use crate::engine::mesh::Topology;
use crate::engine::vector::{add, dot, norm, norm2, scale, sub};

/// Options of the filter. Defaults were tuned on the noisy cube and fandisk of
/// `benches/smooth_quality.py` (see the README).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalFilterParams {
    /// Passes of the bilateral normal filter.
    pub normal_iterations: u32,
    /// Range width `r` (a distance between unit normals: 0.3 is about 17 degrees).
    pub range_sigma: f64,
    /// Spatial width `s` as a multiple of the mean distance between the centroids of faces
    /// that share a vertex.
    pub spatial_scale: f64,
    /// Jacobi iterations of the vertex update.
    pub vertex_iterations: u32,
}

impl Default for NormalFilterParams {
    fn default() -> Self {
        Self {
            normal_iterations: 20,
            range_sigma: 0.3,
            spatial_scale: 2.0,
            vertex_iterations: 20,
        }
    }
}

/// The most faces one face's neighbourhood holds. A regular mesh's neighbourhoods have about 13;
/// around a vertex of valence `k` they have about `k`, and the filter's cost and memory grow with
/// the sum of their sizes, `k^2` for one such vertex: an 8,000-face fan took 8 s and 1 GB per
/// step before this bound.
pub const MAX_NEIGHBOURHOOD: usize = 64;

/// For every face, the faces that share at least one vertex with it (itself included), sorted:
/// a CSR list built once per topology. Where there are more than [`MAX_NEIGHBOURHOOD`], the
/// face keeps itself, then the faces that share an edge with it, then the others, in face
/// order, up to that many.
#[derive(Debug, Clone)]
pub struct FaceNeighbourhoods {
    offsets: Vec<usize>,
    faces: Vec<u32>,
}

impl FaceNeighbourhoods {
    pub fn new(faces: &[[u32; 3]], topology: &Topology) -> Self {
        let lists: Vec<Vec<u32>> = (0..faces.len())
            .into_par_iter()
            .map(|f| neighbourhood(f, faces, topology))
            .collect();
        let mut offsets = Vec::with_capacity(faces.len() + 1);
        offsets.push(0);
        for list in &lists {
            offsets.push(offsets.last().unwrap() + list.len());
        }
        Self {
            offsets,
            faces: lists.concat(),
        }
    }

    fn of(&self, f: usize) -> &[u32] {
        &self.faces[self.offsets[f]..self.offsets[f + 1]]
    }
}

/// Face `f`'s neighbourhood ([`FaceNeighbourhoods`]).
fn neighbourhood(f: usize, faces: &[[u32; 3]], topology: &Topology) -> Vec<u32> {
    let face = faces[f];
    let corners = |v: u32| topology.corners(v as usize).iter().map(|c| c / 3);
    let total: usize = face
        .iter()
        .map(|&v| topology.corners(v as usize).len())
        .sum();
    if total <= 2 * MAX_NEIGHBOURHOOD {
        let mut list: Vec<u32> = face.iter().flat_map(|&v| corners(v)).collect();
        list.sort_unstable();
        list.dedup();
        if list.len() <= MAX_NEIGHBOURHOOD {
            return list;
        }
    }
    // A high-valence neighbourhood: itself, the faces across its edges, then the rest, each
    // found by walking one vertex's corners, so the cost is linear in the valences.
    let mut list = vec![f as u32];
    let push = |list: &mut Vec<u32>, g: u32| {
        if list.len() < MAX_NEIGHBOURHOOD && !list.contains(&g) {
            list.push(g);
        }
    };
    for k in 0..3 {
        let (a, b) = (face[k], face[(k + 1) % 3]);
        let (walk, other) =
            if topology.corners(a as usize).len() <= topology.corners(b as usize).len() {
                (a, b)
            } else {
                (b, a)
            };
        for g in corners(walk) {
            if faces[g as usize].contains(&other) {
                push(&mut list, g);
            }
        }
    }
    for &v in &face {
        for g in corners(v) {
            push(&mut list, g);
        }
    }
    list.sort_unstable();
    list
}

/// Area vectors (`(b - a) x (c - a) / 2`, length = area), centroids of `faces`.
fn face_geometry(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    faces
        .par_iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| DVec3::from_array(positions[i as usize]));
            let area_vector = (b - a).cross(c - a) * 0.5;
            let centroid = (a + b + c) * (1.0 / 3.0);
            (area_vector.to_array(), centroid.to_array())
        })
        .unzip()
}

/// Unit normal of an area vector; zero for a degenerate face (it then carries no weight).
fn unit(area_vector: &[f64; 3]) -> [f64; 3] {
    let v = DVec3::from_array(*area_vector);
    let length = v.length();
    if length > 0.0 && length.is_finite() {
        (v * (1.0 / length)).to_array()
    } else {
        [0.0; 3]
    }
}

/// Filtered unit face normals of `positions`, guided by the face normals of `guide`
/// (same faces). Shape: one normal per face; degenerate faces get the guidance normal.
pub fn filter_normals(
    positions: &[[f64; 3]],
    guide: &[[f64; 3]],
    faces: &[[u32; 3]],
    hoods: &FaceNeighbourhoods,
    params: &NormalFilterParams,
) -> Vec<[f64; 3]> {
    let (area_vectors, centroids) = face_geometry(positions, faces);
    let areas: Vec<f64> = area_vectors.iter().map(norm).collect();
    let raw: Vec<[f64; 3]> = area_vectors.iter().map(unit).collect();
    let mut filtered: Vec<[f64; 3]> = face_geometry(guide, faces).0.iter().map(unit).collect();

    let (distance_sum, pairs) = (0..faces.len())
        .into_par_iter()
        .map(|f| {
            let others = hoods.of(f).iter().filter(|&&g| g as usize != f);
            others.fold((0.0, 0usize), |(sum, count), &g| {
                (
                    sum + norm(&sub(&centroids[f], &centroids[g as usize])),
                    count + 1,
                )
            })
        })
        .reduce(|| (0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    if pairs == 0 || !(distance_sum > 0.0) {
        return raw;
    }
    let spatial = params.spatial_scale * distance_sum / pairs as f64;
    let spatial_factor = -0.5 / (spatial * spatial);
    let range = RangeKernel::new(params.range_sigma);
    // The spatial weights do not change between passes.
    let spatial_weights: Vec<f64> = (0..faces.len())
        .into_par_iter()
        .flat_map_iter(|f| {
            let centroids = &centroids;
            let areas = &areas;
            hoods.of(f).iter().map(move |&g| {
                let g = g as usize;
                areas[g] * (spatial_factor * norm2(&sub(&centroids[f], &centroids[g]))).exp()
            })
        })
        .collect();

    for pass in 0..params.normal_iterations {
        let averaged = if pass == 0 { &raw } else { &filtered };
        let next: Vec<[f64; 3]> = (0..faces.len())
            .into_par_iter()
            .map(|f| {
                let guide_f = filtered[f];
                let first = hoods.offsets[f];
                let mut sum = DVec3::ZERO;
                for (k, &g) in hoods.of(f).iter().enumerate() {
                    let g = g as usize;
                    let weight = spatial_weights[first + k]
                        * range.weight(norm2(&sub(&guide_f, &filtered[g])));
                    sum += DVec3::from_array(averaged[g]) * weight;
                }
                let length = sum.length();
                if length > 0.0 && length.is_finite() {
                    (sum * (1.0 / length)).to_array()
                } else {
                    guide_f
                }
            })
            .collect();
        filtered = next;
    }
    filtered
}

/// The range weight `exp(-d2 / 2 r^2)` of a squared distance `d2` between unit normals
/// (`0..=4`), tabulated: the filter evaluates it 20 times per face pair, and `exp` was two
/// thirds of an anisotropic step's time. Linear interpolation over 4096 intervals keeps the
/// relative error below 1e-5 for `r >= 0.25` (it grows as `1 / r^4`).
struct RangeKernel {
    table: Vec<f64>,
    per_unit: f64,
}

impl RangeKernel {
    const INTERVALS: usize = 4096;
    const MAX_D2: f64 = 4.0;

    fn new(sigma: f64) -> Self {
        let factor = -0.5 / (sigma * sigma);
        let step = Self::MAX_D2 / Self::INTERVALS as f64;
        Self {
            table: (0..=Self::INTERVALS)
                .map(|i| (factor * i as f64 * step).exp())
                .collect(),
            per_unit: Self::INTERVALS as f64 / Self::MAX_D2,
        }
    }

    #[inline]
    fn weight(&self, d2: f64) -> f64 {
        let x = (d2 * self.per_unit).clamp(0.0, Self::INTERVALS as f64);
        let i = (x as usize).min(Self::INTERVALS - 1);
        let t = x - i as f64;
        self.table[i] + t * (self.table[i + 1] - self.table[i])
    }
}

/// Moves `positions` (not the `fixed` ones) to fit the unit face `normals` (Sun et al. 2007),
/// `iterations` Jacobi sweeps.
pub fn fit_vertices(
    positions: &mut [[f64; 3]],
    faces: &[[u32; 3]],
    normals: &[[f64; 3]],
    topology: &Topology,
    fixed: &[bool],
    iterations: u32,
) {
    for _ in 0..iterations {
        let centroids = face_geometry(positions, faces).1;
        let current = &*positions;
        let moved: Vec<[f64; 3]> = (0..current.len())
            .into_par_iter()
            .map(|v| {
                let corners = topology.corners(v);
                if fixed[v] || corners.is_empty() {
                    return current[v];
                }
                let x = &current[v];
                let mut shift = [0.0; 3];
                for &c in corners {
                    let f = (c / 3) as usize;
                    let n = &normals[f];
                    shift = add(&shift, &scale(n, dot(n, &sub(&centroids[f], x))));
                }
                add(x, &scale(&shift, 1.0 / corners.len() as f64))
            })
            .collect();
        positions.copy_from_slice(&moved);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::mesh::TriMesh;
    use crate::engine::shapes::{cube, with_normal_noise};
    use crate::engine::vector::normalized;

    #[test]
    fn neighbourhoods_are_bounded_around_high_valence_vertices() {
        // A fan of 3,000 faces around vertex 0, and a regular cube: the fan's neighbourhoods
        // are cut to the bound but keep the faces across each edge; the cube's are exact.
        let k = 3000u32;
        let mut positions = vec![[0.0, 0.0, 0.0]];
        positions.extend((0..k).map(|i| {
            let t = std::f64::consts::TAU * f64::from(i) / f64::from(k);
            [t.cos(), t.sin(), 0.0]
        }));
        let faces: Vec<[u32; 3]> = (0..k).map(|i| [0, i + 1, (i + 1) % k + 1]).collect();
        let fan = TriMesh::new(positions, faces.clone()).unwrap();
        let hoods = FaceNeighbourhoods::new(fan.faces(), &Topology::new(&fan));
        for f in 0..faces.len() {
            let hood = hoods.of(f);
            assert!(hood.len() <= MAX_NEIGHBOURHOOD && hood.is_sorted());
            let (before, after) = ((f + faces.len() - 1) % faces.len(), (f + 1) % faces.len());
            for g in [f, before, after] {
                assert!(hood.contains(&(g as u32)), "face {f} lacks {g}");
            }
        }
        let cube = cube(4, 1.0);
        let hoods = FaceNeighbourhoods::new(cube.faces(), &Topology::new(&cube));
        for (f, face) in cube.faces().iter().enumerate() {
            let mut all: Vec<u32> = (0..cube.faces().len() as u32)
                .filter(|&g| cube.faces()[g as usize].iter().any(|v| face.contains(v)))
                .collect();
            all.sort_unstable();
            assert_eq!(hoods.of(f), all.as_slice());
        }
    }

    fn face_normals(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<[f64; 3]> {
        face_geometry(positions, faces).0.iter().map(unit).collect()
    }

    fn mean_angle_deg(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
        let sum: f64 = a
            .iter()
            .zip(b)
            .map(|(x, y)| dot(x, y).clamp(-1.0, 1.0).acos())
            .sum();
        (sum / a.len() as f64).to_degrees()
    }

    #[test]
    fn the_tabulated_range_weight_matches_exp() {
        for sigma in [0.25, 0.3, 1.0] {
            let kernel = RangeKernel::new(sigma);
            for i in 0..=1000 {
                let d2 = 4.0 * i as f64 / 1000.0;
                let exact = (-0.5 * d2 / (sigma * sigma)).exp();
                let relative = (kernel.weight(d2) - exact).abs() / exact;
                assert!(relative < 1e-5, "sigma {sigma}, d2 {d2}: {relative:e}");
            }
        }
    }

    #[test]
    fn a_clean_cube_passes_through_unchanged() {
        let mesh = cube(8, 0.5);
        let topology = Topology::new(&mesh);
        let hoods = FaceNeighbourhoods::new(mesh.faces(), &topology);
        let p = mesh.positions();
        let normals = filter_normals(p, p, mesh.faces(), &hoods, &NormalFilterParams::default());
        // Across an edge the range weight is exp(-2 / 0.18) ~ 1.5e-5: the faces stay flat.
        assert!(mean_angle_deg(&normals, &face_normals(p, mesh.faces())) < 0.01);
        let mut fitted = p.to_vec();
        let fixed = vec![false; p.len()];
        fit_vertices(&mut fitted, mesh.faces(), &normals, &topology, &fixed, 20);
        let moved = fitted
            .iter()
            .zip(p)
            .map(|(a, b)| norm(&sub(a, b)))
            .fold(0.0, f64::max);
        assert!(moved < 1e-3 / 8.0, "{moved}");
    }

    #[test]
    fn noisy_faces_are_restored_and_edges_kept() {
        let clean = cube(16, 0.5);
        let noisy = with_normal_noise(&clean, 0.02, 9);
        let topology = Topology::new(&noisy);
        let hoods = FaceNeighbourhoods::new(noisy.faces(), &topology);
        let truth = face_normals(clean.positions(), clean.faces());
        let before = mean_angle_deg(&face_normals(noisy.positions(), noisy.faces()), &truth);
        // Guidance: the clean normals would be cheating; a crude average of each face's
        // neighbourhood stands in for the isotropic step.
        let guide: Vec<[f64; 3]> = (0..noisy.vertex_count())
            .map(|v| {
                let ring = topology.neighbors(v);
                let sum = ring.iter().fold(noisy.positions()[v], |acc, &j| {
                    add(&acc, &noisy.positions()[j as usize])
                });
                scale(&sum, 1.0 / (ring.len() + 1) as f64)
            })
            .collect();
        let params = NormalFilterParams::default();
        let normals = filter_normals(noisy.positions(), &guide, noisy.faces(), &hoods, &params);
        assert!(normals.iter().all(|n| normalized(n).is_some()));
        let after = mean_angle_deg(&normals, &truth);
        assert!(
            after < 0.3 * before,
            "before {before:.2}, after {after:.2} degrees"
        );
    }
}
