//! The estimators' shared inputs: vertex normals by angle, and each vertex's neighbourhood,
//! the vertices within a Euclidean ball reached through the mesh (a geodesic-ish ball: a
//! vertex joins when it lies in the ball and shares an edge with one that does, so a sheet
//! passing near the ball but not connected to it inside the ball stays out), grown by whole
//! rings when a fit needs more points.

use crate::engine::estimators::visit::{VisitOrder, per_vertex_values};
use crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE;
use crate::engine::memory::collect_populated;
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::curvature::angle_weighted_normal_sum;
use crate::engine::vector::{nan_vec, norm2, normalized, sub};

/// Unit vertex normals, the angle-weighted sum of the incident faces' unit normals (Thürmer
/// and Wüthrich), oriented by the faces' winding; NaN where the sum vanishes (isolated or
/// folded). The estimators fit against these rather than the paper's `K / |K|`, which is
/// noisy exactly where they are meant to help (irregular rings).
pub fn vertex_normals_by_angle(mesh: &TriMesh, topology: &Topology) -> Vec<[f64; 3]> {
    collect_populated(mesh.vertex_count(), |v| {
        vertex_normal_by_angle(mesh, topology, v)
    })
}

/// [`vertex_normals_by_angle`], the vertices visited in `order` ([`super::visit`]).
pub(crate) fn vertex_normals_by_angle_in(
    mesh: &TriMesh,
    topology: &Topology,
    order: &VisitOrder,
) -> Vec<[f64; 3]> {
    per_vertex_values(
        order,
        || (),
        |_, v| vertex_normal_by_angle(mesh, topology, v),
    )
}

/// The unit angle-weighted normal of vertex `v` (see [`vertex_normals_by_angle`]).
fn vertex_normal_by_angle(mesh: &TriMesh, topology: &Topology, v: usize) -> [f64; 3] {
    let sum = angle_weighted_normal_sum(v, mesh, topology, DEFAULT_DEGENERATE_TOLERANCE);
    normalized(&sum).unwrap_or(nan_vec())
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
        for &v in &self.vertices {
            self.members[v as usize / 64] &= !(1 << (v % 64));
        }
        self.vertices.clear();
        self.push(centre);
        let c = &mesh.positions()[centre as usize];
        if radius == 0.0 {
            for &j in topology.neighbors(centre as usize) {
                self.push(j);
            }
            return;
        }
        let r2 = radius * radius;
        let mut next = 0;
        while next < self.vertices.len() {
            let v = self.vertices[next] as usize;
            next += 1;
            for &j in topology.neighbors(v) {
                // Members first: most neighbours of a ball vertex are in the ball already.
                if !self.contains(j) && norm2(&sub(&mesh.positions()[j as usize], c)) <= r2 {
                    self.push(j);
                }
            }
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
        let (word, bit) = (&mut self.members[v as usize / 64], 1 << (v % 64));
        if *word & bit == 0 {
            *word |= bit;
            self.vertices.push(v);
        }
    }
}
