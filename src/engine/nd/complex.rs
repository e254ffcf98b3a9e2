//! Simplicial complexes in R^n with a run-time dimension: triangles (2-manifolds, section 7.1)
//! and tetrahedra (3-manifolds, section 7.2) whose vertices are points in R^n, `n` known only
//! when the data arrives (an RGB image is a surface in R^5, a vector-valued volume a 3-manifold
//! in R^(3+C), a JSON complex any `n >= 2`).
//!
//! Storage is flat: `coordinates` is `#V x n` row-major f64, `cells` is `#C x K` u32 (`K = 3`
//! for triangles, `4` for tetrahedra). Construction validates once (dimension, counts and
//! limits, finite coordinates, indices in range, no cell repeating a vertex) and names the
//! first culprit; everything downstream relies on it.

use rayon::prelude::*;

use super::error::ComplexError;

/// The cells of a complex as they arrive from a reader: 0-based vertex indices.
#[derive(Debug, Clone, PartialEq)]
pub enum Cells {
    /// Triangles: a 2-manifold.
    Triangles(Vec<[u32; 3]>),
    /// Tetrahedra: a 3-manifold.
    Tetrahedra(Vec<[u32; 4]>),
}

/// Size limits checked by [`Complex::new`] before any geometry (the service passes its
/// configured limits; the defaults are the engine's index limits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ComplexLimits {
    pub max_vertices: usize,
    pub max_cells: usize,
    /// Largest ambient dimension `n`.
    pub max_dimension: usize,
}

/// Largest vertex count: vertex ids are `u32`.
pub const MAX_VERTICES: usize = u32::MAX as usize;

/// Largest cell count for `K` vertices per cell: corner ids `K * cell + k` are `u32`.
pub const fn max_cells(k: usize) -> usize {
    u32::MAX as usize / k
}

impl Default for ComplexLimits {
    fn default() -> Self {
        Self {
            max_vertices: MAX_VERTICES,
            max_cells: max_cells(4),
            max_dimension: 1 << 16,
        }
    }
}

/// A simplicial complex of `K`-vertex cells in R^n (`n` = [`Complex::dimension`], at least
/// `K - 1`). Cells are wound as given: orientation does not enter the nD operators (there is no
/// normal in R^n), only the topology checks report it.
#[derive(Debug, Clone, PartialEq)]
pub struct Complex<const K: usize> {
    dimension: usize,
    coordinates: Vec<f64>,
    cells: Vec<[u32; K]>,
}

/// A triangulated 2-manifold in R^n.
pub type TriangleComplex = Complex<3>;
/// A tetrahedralised 3-manifold in R^n.
pub type TetComplex = Complex<4>;

/// Either kind of complex, for callers that dispatch on what a reader found.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyComplex {
    Triangles(TriangleComplex),
    Tetrahedra(TetComplex),
}

impl AnyComplex {
    /// Validates `coordinates` (`#V x dimension`, row-major) with `cells`.
    pub fn new(
        dimension: usize,
        coordinates: Vec<f64>,
        cells: Cells,
        limits: &ComplexLimits,
    ) -> Result<Self, ComplexError> {
        Ok(match cells {
            Cells::Triangles(t) => {
                Self::Triangles(Complex::new(dimension, coordinates, t, limits)?)
            }
            Cells::Tetrahedra(t) => {
                Self::Tetrahedra(Complex::new(dimension, coordinates, t, limits)?)
            }
        })
    }
}

impl<const K: usize> Complex<K> {
    /// Dimension of the manifold the cells make (2 for triangles, 3 for tetrahedra).
    pub const MANIFOLD_DIMENSION: usize = K - 1;

    /// What the cells are called in messages.
    const CELL_NAME: &'static str = if K == 3 { "triangles" } else { "tetrahedra" };

    /// Validates and wraps the arrays; the error names the first offending vertex or cell.
    pub fn new(
        dimension: usize,
        coordinates: Vec<f64>,
        cells: Vec<[u32; K]>,
        limits: &ComplexLimits,
    ) -> Result<Self, ComplexError> {
        let minimum = (K - 1).max(2);
        if dimension < minimum || dimension > limits.max_dimension {
            return Err(ComplexError::Dimension {
                dimension,
                minimum,
                maximum: limits.max_dimension,
                cells: Self::CELL_NAME,
            });
        }
        if !coordinates.len().is_multiple_of(dimension) {
            return Err(ComplexError::CoordinateCount {
                coordinates: coordinates.len(),
                dimension,
            });
        }
        let vertex_count = coordinates.len() / dimension;
        if vertex_count == 0 || cells.is_empty() {
            return Err(ComplexError::Empty {
                vertices: vertex_count,
                cells: cells.len(),
            });
        }
        check_count(
            "vertices",
            vertex_count,
            limits.max_vertices.min(MAX_VERTICES),
        )?;
        check_count("cells", cells.len(), limits.max_cells.min(max_cells(K)))?;
        if let Some(at) = coordinates.par_iter().position_first(|c| !c.is_finite()) {
            return Err(ComplexError::NonFiniteCoordinate {
                vertex: at / dimension,
                axis: at % dimension,
                value: coordinates[at],
            });
        }
        let bad_cell = cells.par_iter().position_first(|c| {
            c.iter().any(|&v| v as usize >= vertex_count)
                || (0..K).any(|a| (a + 1..K).any(|b| c[a] == c[b]))
        });
        if let Some(cell) = bad_cell {
            let c = &cells[cell];
            if let Some(&index) = c.iter().find(|&&v| v as usize >= vertex_count) {
                return Err(ComplexError::IndexOutOfRange {
                    cell,
                    index: index as u64,
                    vertex_count,
                });
            }
            let vertex = (0..K)
                .find_map(|a| (a + 1..K).any(|b| c[a] == c[b]).then_some(c[a]))
                .expect("a repeated vertex");
            return Err(ComplexError::RepeatedVertex { cell, vertex });
        }
        Ok(Self {
            dimension,
            coordinates,
            cells,
        })
    }

    /// Wraps arrays that are valid by construction (grids, flows). Debug builds still check.
    pub(crate) fn from_valid_parts(
        dimension: usize,
        coordinates: Vec<f64>,
        cells: Vec<[u32; K]>,
    ) -> Self {
        debug_assert!(
            Self::new(
                dimension,
                coordinates.clone(),
                cells.clone(),
                &ComplexLimits::default()
            )
            .is_ok()
        );
        Self {
            dimension,
            coordinates,
            cells,
        }
    }

    /// The ambient dimension `n`.
    pub fn dimension(&self) -> usize {
        self.dimension
    }

    pub fn vertex_count(&self) -> usize {
        self.coordinates.len() / self.dimension
    }

    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// `#V x n` coordinates, row-major.
    pub fn coordinates(&self) -> &[f64] {
        &self.coordinates
    }

    /// The `n` coordinates of vertex `v`.
    #[inline(always)]
    pub fn point(&self, v: usize) -> &[f64] {
        &self.coordinates[v * self.dimension..(v + 1) * self.dimension]
    }

    /// Mutable coordinates for the flows, which keep them finite (solutions are checked).
    pub(crate) fn coordinates_mut(&mut self) -> &mut [f64] {
        &mut self.coordinates
    }

    /// `#C x K` vertex indices.
    pub fn cells(&self) -> &[[u32; K]] {
        &self.cells
    }

    /// The corner points of cell `c`, in the cell's order.
    #[inline(always)]
    pub fn cell_points(&self, c: usize) -> [&[f64]; K] {
        self.cells[c].map(|v| self.point(v as usize))
    }

    pub fn into_parts(self) -> (usize, Vec<f64>, Vec<[u32; K]>) {
        (self.dimension, self.coordinates, self.cells)
    }
}

fn check_count(what: &'static str, count: usize, limit: usize) -> Result<(), ComplexError> {
    if count > limit {
        Err(ComplexError::TooLarge { what, count, limit })
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ComplexLimits {
        ComplexLimits::default()
    }

    #[test]
    fn validation_names_the_culprit() {
        let square = vec![0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
        let ok = TriangleComplex::new(2, square.clone(), vec![[0, 1, 2], [0, 2, 3]], &limits());
        assert_eq!(ok.as_ref().map(|c| c.vertex_count()), Ok(4));
        assert_eq!(ok.unwrap().point(2), &[1.0, 1.0]);
        assert!(matches!(
            TriangleComplex::new(1, vec![0.0; 3], vec![[0, 1, 2]], &limits()),
            Err(ComplexError::Dimension { minimum: 2, .. })
        ));
        assert!(matches!(
            TetComplex::new(2, square.clone(), vec![[0, 1, 2, 3]], &limits()),
            Err(ComplexError::Dimension { minimum: 3, .. })
        ));
        assert_eq!(
            TriangleComplex::new(3, square.clone(), vec![[0, 1, 2]], &limits()),
            Err(ComplexError::CoordinateCount {
                coordinates: 8,
                dimension: 3
            })
        );
        assert_eq!(
            TriangleComplex::new(2, square.clone(), vec![], &limits()),
            Err(ComplexError::Empty {
                vertices: 4,
                cells: 0
            })
        );
        let mut bad = square.clone();
        bad[5] = f64::INFINITY;
        assert!(matches!(
            TriangleComplex::new(2, bad, vec![[0, 1, 2]], &limits()),
            Err(ComplexError::NonFiniteCoordinate {
                vertex: 2,
                axis: 1,
                ..
            })
        ));
        assert_eq!(
            TriangleComplex::new(2, square.clone(), vec![[0, 1, 2], [0, 4, 3]], &limits()),
            Err(ComplexError::IndexOutOfRange {
                cell: 1,
                index: 4,
                vertex_count: 4
            })
        );
        assert_eq!(
            TetComplex::new(3, vec![0.0; 12], vec![[0, 1, 2, 1]], &limits()),
            Err(ComplexError::RepeatedVertex { cell: 0, vertex: 1 })
        );
        let small = ComplexLimits {
            max_cells: 1,
            ..limits()
        };
        assert_eq!(
            TriangleComplex::new(2, square, vec![[0, 1, 2], [0, 2, 3]], &small),
            Err(ComplexError::TooLarge {
                what: "cells",
                count: 2,
                limit: 1
            })
        );
    }

    #[test]
    fn any_complex_dispatches_on_the_cells() {
        let c = AnyComplex::new(
            5,
            vec![0.0; 20],
            Cells::Tetrahedra(vec![[0, 1, 2, 3]]),
            &limits(),
        );
        assert!(matches!(c, Ok(AnyComplex::Tetrahedra(t)) if t.dimension() == 5));
    }
}
