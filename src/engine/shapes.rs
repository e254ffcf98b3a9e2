//! Meshes of analytic surfaces with known curvature, generated in code: for tests, benchmarks
//! and demos. All are wound counter-clockwise seen from the side of the stated normal. Also
//! the noise and the enclosed volume those tests and demos apply and measure.

use hashbrown::HashMap;

use crate::engine::mesh::TriMesh;
use crate::engine::vector::{add, normalized, scale};

/// The unit octahedron's vertices `+x, -x, +y, -y, +z, -z`, in that order: level 0 of
/// [`octahedron_sphere`], for every test that needs the plain octahedron.
pub const OCTAHEDRON_VERTICES: [[f64; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
];

/// A small deterministic random generator (SplitMix64), so that jittered shapes are
/// reproducible from a seed without a dependency.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`; the modulo bias is irrelevant for tests and jitter).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[-a, a)`.
    pub fn symmetric(&mut self, a: f64) -> f64 {
        a * (2.0 * self.unit() - 1.0)
    }
}

/// The unit sphere made by quadrisecting a regular octahedron `levels` times, projecting every
/// vertex to the sphere after each step (the paper's section 6.1 sequence: 4 levels give 1026
/// vertices, 9 give 1,048,578). Outward normals; `#V = 4^levels * 4 + 2`.
pub fn octahedron_sphere(levels: u32) -> TriMesh {
    let mut positions: Vec<[f64; 3]> = OCTAHEDRON_VERTICES.to_vec();
    let mut faces = Vec::with_capacity(8);
    for (sx, x) in [(1.0, 0u32), (-1.0, 1)] {
        for (sy, y) in [(1.0, 2u32), (-1.0, 3)] {
            for (sz, z) in [(1.0, 4u32), (-1.0, 5)] {
                let product: f64 = sx * sy * sz;
                faces.push(if product > 0.0 { [x, y, z] } else { [x, z, y] });
            }
        }
    }
    for _ in 0..levels {
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 3 / 2);
        let mut next = Vec::with_capacity(faces.len() * 4);
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| -> u32 {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let m = scale(&add(&positions[a as usize], &positions[b as usize]), 0.5);
                positions.push(normalized(&m).expect("midpoint of a sphere chord is not 0"));
                (positions.len() - 1) as u32
            })
        };
        for &[a, b, c] in &faces {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        faces = next;
    }
    TriMesh::from_valid_parts(positions, faces)
}

/// A point of the torus with major radius `major` and minor radius `minor` at angles `(u, v)`:
/// `((R + r cos v) cos u, (R + r cos v) sin u, r sin v)`.
pub fn torus_point(major: f64, minor: f64, u: f64, v: f64) -> [f64; 3] {
    let ring = major + minor * v.cos();
    [ring * u.cos(), ring * u.sin(), minor * v.sin()]
}

/// A torus around the z axis triangulated on an `nu x nv` grid of angles, outward normals.
/// With `jitter > 0` every vertex's angles move by a seeded uniform offset of up to `jitter`
/// grid steps (use < 0.5), giving an irregular mesh whose vertices still lie on the torus.
pub fn torus(major: f64, minor: f64, nu: usize, nv: usize, jitter: f64, seed: u64) -> TriMesh {
    let mut rng = SplitMix64::new(seed);
    let (du, dv) = (
        std::f64::consts::TAU / nu as f64,
        std::f64::consts::TAU / nv as f64,
    );
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let u = (i as f64 + rng.symmetric(jitter)) * du;
            let v = (j as f64 + rng.symmetric(jitter)) * dv;
            positions.push(torus_point(major, minor, u, v));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::from_valid_parts(positions, faces)
}

/// A torus whose sampling rate varies smoothly (grid angles `t + 0.5 sin t`, so edges are up to
/// three times longer in some regions than in others) with the diagonals of neighbouring quads
/// alternating: an irregular but well-shaped mesh, like the paper's "regions of different
/// sampling rates".
pub fn torus_graded(major: f64, minor: f64, nu: usize, nv: usize) -> TriMesh {
    let warp = |i: usize, n: usize| {
        let t = std::f64::consts::TAU * i as f64 / n as f64;
        t + 0.5 * t.sin()
    };
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            positions.push(torus_point(major, minor, warp(i, nu), warp(j, nv)));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                faces.extend_from_slice(&[[a, b, c], [a, c, d]]);
            } else {
                faces.extend_from_slice(&[[a, b, d], [b, c, d]]);
            }
        }
    }
    TriMesh::from_valid_parts(positions, faces)
}

/// The height field `z = f(x, y)` sampled on an `n x n` grid over `[-half, half]^2`, normals
/// towards +z. With `jitter > 0`, interior vertices move in x and y by a seeded uniform offset
/// of up to `jitter` grid steps (use < 0.5); `alternate` flips the diagonal of every other
/// square (a "criss-cross" pattern instead of all diagonals parallel).
pub fn height_field(
    f: impl Fn(f64, f64) -> f64,
    n: usize,
    half: f64,
    jitter: f64,
    alternate: bool,
    seed: u64,
) -> TriMesh {
    let mut rng = SplitMix64::new(seed);
    let h = 2.0 * half / (n - 1) as f64;
    let mut positions = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let interior = i > 0 && j > 0 && i + 1 < n && j + 1 < n;
            let (mut x, mut y) = (-half + i as f64 * h, -half + j as f64 * h);
            if interior && jitter > 0.0 {
                x += rng.symmetric(jitter * h);
                y += rng.symmetric(jitter * h);
            }
            positions.push([x, y, f(x, y)]);
        }
    }
    let id = |i: usize, j: usize| (j * n + i) as u32;
    let mut faces = Vec::with_capacity(2 * (n - 1) * (n - 1));
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if alternate && (i + j) % 2 == 1 {
                faces.push([a, b, d]);
                faces.push([b, c, d]);
            } else {
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            }
        }
    }
    TriMesh::from_valid_parts(positions, faces)
}

/// Curvature of a height field `z = f(x, y)` with upward normal, from its derivatives, in the
/// engine's sign convention (`H > 0` where the surface bends away from the normal, as a sphere
/// seen from outside): returns `(H, K)`.
pub fn monge_curvatures(fx: f64, fy: f64, fxx: f64, fxy: f64, fyy: f64) -> (f64, f64) {
    let w2 = 1.0 + fx * fx + fy * fy;
    let k = (fxx * fyy - fxy * fxy) / (w2 * w2);
    let h = -((1.0 + fx * fx) * fyy - 2.0 * fx * fy * fxy + (1.0 + fy * fy) * fxx)
        / (2.0 * w2.powf(1.5));
    (h, k)
}

/// The axis-aligned cube `[-half, half]^3`, each face an `n x n` grid of squares split along one
/// diagonal, welded along the edges (`6 n^2 + 2` vertices, `12 n^2` faces), wound
/// counter-clockwise seen from outside.
pub fn cube(n: usize, half: f64) -> TriMesh {
    assert!(n >= 1, "at least one square per face side");
    let mut index = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut vertex = |p: [i64; 3]| -> u32 {
        *index.entry(p).or_insert_with(|| {
            positions.push(p.map(|c| c as f64 / n as f64 * 2.0 * half - half));
            (positions.len() - 1) as u32
        })
    };
    let n_i = n as i64;
    let mut faces = Vec::with_capacity(12 * n * n);
    // For each face: the fixed axis, its side, and two in-plane axes ordered so that
    // (u, v, outward normal) is right-handed.
    for (axis, side) in [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)] {
        let (mut u, mut v) = ((axis + 1) % 3, (axis + 2) % 3);
        if side == 0 {
            std::mem::swap(&mut u, &mut v);
        }
        let at = |i: i64, j: i64| {
            let mut p = [0i64; 3];
            p[axis] = side * n_i;
            p[u] = i;
            p[v] = j;
            p
        };
        for j in 0..n_i {
            for i in 0..n_i {
                let [a, b, c, d] =
                    [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)].map(&mut vertex);
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            }
        }
    }
    TriMesh::from_valid_parts(positions, faces)
}

/// Moves every vertex of `mesh` along its area-weighted normal by a seeded uniform offset in
/// `[-amplitude, amplitude]` (mesh units): the noise model of the paper's Fig. 7.
pub fn with_normal_noise(mesh: &TriMesh, amplitude: f64, seed: u64) -> TriMesh {
    use crate::engine::vector::{axpy, cross, normalized, sub};
    let p = mesh.positions();
    let mut normals = vec![[0.0; 3]; p.len()];
    for f in mesh.faces() {
        let [a, b, c] = f.map(|i| &p[i as usize]);
        let area_vector = cross(&sub(b, a), &sub(c, a));
        for &v in f {
            axpy(&mut normals[v as usize], 1.0, &area_vector);
        }
    }
    let mut rng = SplitMix64::new(seed);
    let positions = p
        .iter()
        .zip(&normals)
        .map(|(x, n)| {
            let mut x = *x;
            if let Some(n) = normalized(n) {
                axpy(&mut x, rng.symmetric(amplitude), &n);
            }
            x
        })
        .collect();
    TriMesh::from_valid_parts(positions, mesh.faces().to_vec())
}

/// The signed volume that the triangles `faces` of `positions` enclose (coordinate units
/// cubed): the sum of the tetrahedra spanned with the origin, positive for a closed mesh
/// wound outward. A measure for tests and demos (the flows' volume keeper has its own).
pub fn enclosed_volume(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> f64 {
    use crate::engine::vector::{cross, dot};
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| &positions[i as usize]);
            dot(a, &cross(b, c)) / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::mesh::Topology;

    #[test]
    fn octahedron_sphere_counts_match_the_paper() {
        for (levels, v) in [(0, 6), (1, 18), (2, 66), (3, 258), (4, 1026)] {
            let m = octahedron_sphere(levels);
            assert_eq!(m.vertex_count(), v);
            let t = Topology::new(&m);
            assert_eq!(t.counts().euler_characteristic(), 2);
            assert!(t.counts().is_oriented_manifold());
        }
    }

    #[test]
    fn torus_and_height_field_are_manifold() {
        let t = Topology::new(&torus(2.0, 0.5, 24, 12, 0.3, 1));
        assert_eq!(t.counts().euler_characteristic(), 0);
        assert!(t.counts().is_oriented_manifold());
        let t = Topology::new(&height_field(|x, y| x * y, 9, 1.0, 0.3, true, 2));
        assert_eq!(t.counts().euler_characteristic(), 1);
        assert_eq!(t.counts().boundary_loops, 1);
        assert!(t.counts().is_oriented_manifold());
    }
}
