//! Triangle meshes: validated vertex positions and faces, their topology and welding.

pub mod scale;
pub mod topology;
pub mod weld;

pub use topology::{Topology, TopologyCounts, VertexKind};
pub use weld::{WeldMode, Welded};

use crate::engine::error::MeshError;

/// Largest vertex or face count the engine accepts: indices are `u32`, and corner ids (`3 *
/// face + k`) must fit too.
pub const MAX_ELEMENTS: usize = (u32::MAX / 3) as usize;

/// A triangle mesh whose vertices live in R^N: `positions` is `#V x N` (f64, the client's units),
/// `faces` is `#F x 3` with 0-based vertex indices, wound counter-clockwise seen from the side
/// the normals should point to.
///
/// Construction validates: at least one vertex and one face, every index in range, every
/// coordinate finite, no face repeating a vertex. Everything downstream relies on that.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceMesh<const N: usize> {
    positions: Vec<[f64; N]>,
    faces: Vec<[u32; 3]>,
}

/// A triangle mesh in R^3, the common case.
pub type TriMesh = SurfaceMesh<3>;

impl<const N: usize> SurfaceMesh<N> {
    /// Validates and wraps the arrays; the error names the first offending face or vertex.
    pub fn new(positions: Vec<[f64; N]>, faces: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if positions.is_empty() || faces.is_empty() {
            return Err(MeshError::Empty {
                vertices: positions.len(),
                faces: faces.len(),
            });
        }
        for (what, count) in [("vertices", positions.len()), ("faces", faces.len())] {
            if count > MAX_ELEMENTS {
                return Err(MeshError::TooLarge {
                    what,
                    count,
                    limit: MAX_ELEMENTS,
                });
            }
        }
        if let Some((vertex, p)) = positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            let axis = p.iter().position(|c| !c.is_finite()).unwrap_or(0);
            return Err(MeshError::NonFiniteCoordinate {
                vertex,
                axis,
                value: p[axis],
            });
        }
        let vertex_count = positions.len();
        for (face, f) in faces.iter().enumerate() {
            for &index in f {
                if index as usize >= vertex_count {
                    return Err(MeshError::IndexOutOfRange {
                        face,
                        index: index as u64,
                        vertex_count,
                    });
                }
            }
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                let vertex = if f[0] == f[1] || f[0] == f[2] {
                    f[0]
                } else {
                    f[1]
                };
                return Err(MeshError::RepeatedVertex { face, vertex });
            }
        }
        Ok(Self { positions, faces })
    }

    /// Wraps arrays that are valid by construction (welding output, generators). Debug builds
    /// still check.
    pub(crate) fn from_valid_parts(positions: Vec<[f64; N]>, faces: Vec<[u32; 3]>) -> Self {
        debug_assert!(Self::new(positions.clone(), faces.clone()).is_ok());
        Self { positions, faces }
    }

    /// `#V x N` vertex positions.
    pub fn positions(&self) -> &[[f64; N]] {
        &self.positions
    }

    /// `#F x 3` vertex indices per face.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Replaces the positions (same count), for flows that move vertices. Returns the first
    /// vertex with a non-finite coordinate as an error and leaves the mesh unchanged then.
    pub fn set_positions(&mut self, positions: Vec<[f64; N]>) -> Result<(), MeshError> {
        assert_eq!(
            positions.len(),
            self.positions.len(),
            "vertex count must not change"
        );
        if let Some(vertex) = positions
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            let axis = positions[vertex]
                .iter()
                .position(|c| !c.is_finite())
                .unwrap_or(0);
            return Err(MeshError::NonFiniteCoordinate {
                vertex,
                axis,
                value: positions[vertex][axis],
            });
        }
        self.positions = positions;
        Ok(())
    }

    pub fn into_parts(self) -> (Vec<[f64; N]>, Vec<[u32; 3]>) {
        (self.positions, self.faces)
    }

    /// Mean edge length over all face edges (each interior edge counted twice), the mesh's
    /// natural length scale; 0 only if every face is collapsed to a point.
    pub fn mean_edge_length(&self) -> f64 {
        use crate::engine::vector::{norm, sub};
        let p = &self.positions;
        let total: f64 = self
            .faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| &p[i as usize]);
                norm(&sub(b, a)) + norm(&sub(c, b)) + norm(&sub(a, c))
            })
            .sum();
        total / (3 * self.faces.len()) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> Vec<[f64; 3]> {
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    }

    #[test]
    fn validation_names_the_culprit() {
        assert_eq!(
            TriMesh::new(vec![], vec![]),
            Err(MeshError::Empty {
                vertices: 0,
                faces: 0
            })
        );
        assert_eq!(
            TriMesh::new(tri(), vec![[0, 1, 2], [0, 1, 3]]),
            Err(MeshError::IndexOutOfRange {
                face: 1,
                index: 3,
                vertex_count: 3
            })
        );
        let mut p = tri();
        p[2][1] = f64::NAN;
        assert!(matches!(
            TriMesh::new(p, vec![[0, 1, 2]]),
            Err(MeshError::NonFiniteCoordinate {
                vertex: 2,
                axis: 1,
                ..
            })
        ));
        assert_eq!(
            TriMesh::new(tri(), vec![[0, 1, 1]]),
            Err(MeshError::RepeatedVertex { face: 0, vertex: 1 })
        );
        assert!(TriMesh::new(tri(), vec![[0, 1, 2]]).is_ok());
    }
}
