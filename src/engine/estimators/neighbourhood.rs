//! The estimators' shared inputs: vertex normals by angle, and each vertex's neighbourhood,
//! the vertices within a Euclidean ball reached through the mesh (a geodesic-ish ball: a
//! vertex joins when it lies in the ball and shares an edge with one that does, so a sheet
//! passing near the ball but not connected to it inside the ball stays out), grown by whole
//! rings when a fit needs more points.

use crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE;
use crate::engine::memory::collect_populated;
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::curvature::angle_weighted_normal_sum;
use crate::engine::vector::{cross, dot, nan_vec, norm2, normalized, sub};

/// Unit vertex normals, the angle-weighted sum of the incident faces' unit normals (Thürmer
/// and Wüthrich), oriented by the faces' winding; NaN where the sum vanishes (isolated or
/// folded). The estimators fit against these rather than the paper's `K / |K|`, which is
/// noisy exactly where they are meant to help (irregular rings).
pub fn vertex_normals_by_angle(mesh: &TriMesh, topology: &Topology) -> Vec<[f64; 3]> {
    collect_populated(mesh.vertex_count(), |v| {
        vertex_normal_by_angle(mesh, topology, v)
    })
}

/// The unit angle-weighted normal of vertex `v` (see [`vertex_normals_by_angle`]).
pub(crate) fn vertex_normal_by_angle(mesh: &TriMesh, topology: &Topology, v: usize) -> [f64; 3] {
    let sum = angle_weighted_normal_sum(v, mesh, topology, DEFAULT_DEGENERATE_TOLERANCE);
    normalized(&sum).unwrap_or(nan_vec())
}

/// The squared cosine of the widest angle a face's normal may make with a direction for
/// [`side_by_every_face`]: a little above `0.5^2`, a margin of 1e-6 over 60 degrees that covers
/// the rounding (about 1e-15) of the face normals and of the angle-weighted sum.
const WITHIN_60_DEGREES_COS2: f64 = 0.25 + 1e-6;

/// Which side of the plane normal to the unit vector `direction` the angle-weighted normal `n`
/// of vertex `v` ([`vertex_normals_by_angle`]) lies on, decided from the faces around `v`
/// alone, without `n`'s angles: `Some(1.0)` where every face's normal is within 60 degrees
/// (less the margin of [`WITHIN_60_DEGREES_COS2`]) of `direction`, `Some(-1.0)` where every
/// one is within 60 degrees of `-direction`; `None` where neither holds, where `v` has no face
/// and where its first face is not surely non-degenerate (twice over the test of
/// [`crate::engine::geometry::TriangleGeometry::new`]). Where it is `Some(side)`, `n` is
/// defined and `side * dot(direction, n)` is above 0.5, as computed: `n` is the normalised sum
/// of the unit normals of `v`'s non-degenerate faces (the first one at least) weighted by
/// their positive angles at `v`, so its dot with `side * direction` is at least their least
/// cosine times the sum of the weights, while its length is at most that sum. Cheaper than
/// `n`: no angles, no square roots.
pub(crate) fn side_by_every_face(
    mesh: &TriMesh,
    topology: &Topology,
    v: usize,
    direction: &[f64; 3],
) -> Option<f64> {
    let (positions, faces) = (mesh.positions(), mesh.faces());
    let corners = topology.corners(v);
    let (mut above, mut below) = (true, true);
    for &corner in corners {
        let [p0, p1, p2] = faces[corner as usize / 3].map(|i| &positions[i as usize]);
        // `TriangleGeometry`'s `area_vector`.
        let normal = cross(&sub(p0, p2), &sub(p1, p0));
        let (along, normal2) = (dot(direction, &normal), norm2(&normal));
        let within = along * along >= WITHIN_60_DEGREES_COS2 * normal2;
        above &= within & (along > 0.0);
        below &= within & (along < 0.0);
    }
    let &first = corners.first()?;
    let [p0, p1, p2] = faces[first as usize / 3].map(|i| &positions[i as usize]);
    let (e0, e1, e2) = (sub(p2, p1), sub(p0, p2), sub(p1, p0));
    let longest = norm2(&e0).max(norm2(&e1)).max(norm2(&e2));
    // Twice the area, squared, against twice the degenerate bound, squared.
    let bound = 2.0 * DEFAULT_DEGENERATE_TOLERANCE * longest;
    if !(norm2(&cross(&e1, &e2)) > bound * bound) {
        return None;
    }
    if above {
        Some(1.0)
    } else if below {
        Some(-1.0)
    } else {
        None
    }
}

/// A vertex's neighbourhood, reused from vertex to vertex by one rayon task.
pub(crate) struct Neighbourhood {
    /// The vertices, the centre first, then in the order reached (breadth first).
    pub vertices: Vec<u32>,
    /// One bit per mesh vertex, set for the members of `vertices`: membership in a few
    /// instructions, and cleared through `vertices` rather than whole (a hash set per vertex
    /// was a third of `icc`'s time on a million vertices).
    members: Vec<u64>,
}

impl Neighbourhood {
    /// An empty neighbourhood for the vertices `0..vertex_count` (`vertex_count / 8` bytes).
    pub fn new(vertex_count: usize) -> Self {
        Self {
            vertices: Vec::new(),
            members: vec![0; vertex_count.div_ceil(64)],
        }
    }

    /// Gathers the vertices of `mesh` within `radius` (mesh units) of `centre`, reached from
    /// it through edges between vertices in the ball. `radius` 0 gives the one-ring: the
    /// centre and its neighbours.
    pub fn gather_ball(&mut self, mesh: &TriMesh, topology: &Topology, centre: u32, radius: f64) {
        // The fields apart, so that the loop keeps their pointers in registers (through
        // `self`, each store to `vertices` made the compiler reload `members`).
        let Self { vertices, members } = self;
        for &v in vertices.iter() {
            members[v as usize / 64] &= !(1 << (v % 64));
        }
        vertices.clear();
        Self::insert(vertices, members, centre);
        if radius == 0.0 {
            for &j in topology.neighbors(centre as usize) {
                Self::insert(vertices, members, j);
            }
            return;
        }
        let positions = mesh.positions();
        let c = positions[centre as usize];
        let r2 = radius * radius;
        // The bit set as a slice and the list's length in a local: through the `Vec`s, each
        // push made the compiler reload both from memory (its store might have aliased them).
        let members: &mut [u64] = members;
        let (mut next, mut len) = (0, vertices.len());
        while next < len {
            let v = vertices[next];
            next += 1;
            let neighbours = topology.neighbors(v as usize);
            // Room for every neighbour, so that the writes below need no capacity test.
            vertices.reserve(neighbours.len());
            let spare = vertices.spare_capacity_mut();
            let mut taken = 0;
            for &j in neighbours {
                let (word, bit) = (&mut members[j as usize / 64], 1 << (j % 64));
                // Members first: most neighbours of a ball vertex are in the ball already.
                if *word & bit == 0 && norm2(&sub(&positions[j as usize], &c)) <= r2 {
                    *word |= bit;
                    spare[taken].write(j);
                    taken += 1;
                }
            }
            len += taken;
            // SAFETY: the first `taken` spare slots were written just above.
            unsafe { vertices.set_len(len) };
        }
    }

    /// Adds whole rings (every neighbour of the current vertices) until there are at least
    /// `min_count` vertices or the component is exhausted; `false` in the latter case with
    /// fewer than `min_count`.
    pub fn grow_to(&mut self, topology: &Topology, min_count: usize) -> bool {
        let mut frontier_start = 0;
        while self.vertices.len() < min_count {
            let frontier_end = self.vertices.len();
            for k in frontier_start..frontier_end {
                let v = self.vertices[k] as usize;
                for &j in topology.neighbors(v) {
                    self.push(j);
                }
            }
            if self.vertices.len() == frontier_end {
                return false;
            }
            // The first pass scans every vertex (the ball's edges out of it were not followed);
            // later ones only the ring just added.
            frontier_start = frontier_end;
        }
        true
    }

    /// Whether `v` is in the neighbourhood.
    #[inline]
    pub fn contains(&self, v: u32) -> bool {
        self.members[v as usize / 64] & (1 << (v % 64)) != 0
    }

    #[inline]
    fn push(&mut self, v: u32) {
        Self::insert(&mut self.vertices, &mut self.members, v);
    }

    /// Adds `v` to `vertices` and its bit to `members` unless it is there already.
    #[inline(always)]
    fn insert(vertices: &mut Vec<u32>, members: &mut [u64], v: u32) {
        let (word, bit) = (&mut members[v as usize / 64], 1 << (v % 64));
        if *word & bit == 0 {
            *word |= bit;
            vertices.push(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::shapes::{height_field, octahedron_sphere, torus};

    /// The ball by its definition, without the bit set or the reserved writes: breadth first
    /// from `centre`, a neighbour taken when it is within `radius` and not yet taken.
    fn reference_ball(mesh: &TriMesh, topology: &Topology, centre: u32, radius: f64) -> Vec<u32> {
        let positions = mesh.positions();
        let c = positions[centre as usize];
        let mut ball = vec![centre];
        let mut next = 0;
        while next < ball.len() {
            let v = ball[next];
            next += 1;
            for &j in topology.neighbors(v as usize) {
                let inside = radius == 0.0 && v == centre
                    || norm2(&sub(&positions[j as usize], &c)) <= radius * radius;
                if inside && !ball.contains(&j) {
                    ball.push(j);
                }
            }
            if radius == 0.0 {
                break;
            }
        }
        ball
    }

    /// One neighbourhood reused over every vertex of a closed, a jittered and an open mesh
    /// (boundary vertices, a sheet's edge) at the one-ring and at radii from below an edge to
    /// several rings: the vertices and their order are the reference's, and the bit set holds
    /// exactly them.
    #[test]
    fn the_ball_is_the_breadth_first_ball_in_its_order() {
        let meshes = [
            octahedron_sphere(3),
            torus(3.0, 1.0, 30, 12, 0.3, 11),
            height_field(|x, y| 0.3 * x * x - 0.2 * x * y, 10, 1.0, 0.3, true, 5),
        ];
        for mesh in &meshes {
            let topology = Topology::new(mesh);
            let h = mesh.mean_edge_length();
            let mut ball = Neighbourhood::new(mesh.vertex_count());
            for radius in [0.0, 0.5 * h, 2.0 * h, 4.5 * h] {
                for centre in 0..mesh.vertex_count() as u32 {
                    ball.gather_ball(mesh, &topology, centre, radius);
                    let expected = reference_ball(mesh, &topology, centre, radius);
                    assert_eq!(ball.vertices, expected, "centre {centre}, radius {radius}");
                    let members = (0..mesh.vertex_count() as u32)
                        .filter(|&v| ball.contains(v))
                        .count();
                    assert_eq!(members, expected.len(), "centre {centre}, radius {radius}");
                }
            }
        }
    }
}
