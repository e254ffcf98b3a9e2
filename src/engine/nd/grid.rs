//! Regular grids of values as complexes (section 7: an image is a surface in R^(2+C), a volume a
//! 3-manifold in R^(3+C)).
//!
//! Input: a flat row-major `&[f64]` of `samples x channels` values (spatial axes first,
//! channel last, as NumPy's C order for `(H, W, C)` or `(D, H, W, C)`), the spatial shape
//! `[H, W]` or `[D, H, W]` and the channel count `C >= 1`.
//!
//! Output: one vertex per sample, in the same row-major order (vertex `y * W + x`, or
//! `(z * H + y) * W + x`), with coordinates
//! `(x s, y s, beta f_1, ..., beta f_C)` or `(x s, y s, z s, beta f_1, ..., beta f_C)`: `x` is
//! the last (fastest) array axis, `s` the grid spacing, `beta` the value scale. Cells:
//! - images: each square `(x, y)..(x + 1, y + 1)` split along its diagonal
//!   `(x, y)-(x + 1, y + 1)` into `[a, b, c]` and `[a, c, d]` (`a = (x, y)`, `b = (x + 1, y)`,
//!   `c = (x + 1, y + 1)`, `d = (x, y + 1)`), counter-clockwise in `(x, y)`; on a flat field
//!   its cotangent Laplacian is exactly the 5-point stencil (the diagonals' weights vanish);
//! - volumes: each cube split into the 6 tetrahedra of its Kuhn (Freudenthal) triangulation,
//!   the monotone paths from corner `(0, 0, 0)` to `(1, 1, 1)`; identical in every cube, so the
//!   tetrahedralisation is conforming, and every tetrahedron is positively oriented in
//!   `(x, y, z)`. On a flat field its stiffness is exactly the 7-point stencil.
//!
//! **Value scale** `beta` (coordinate units per value unit) decides how far the values count
//! against the grid in the induced metric (Sochen, Kimmel and Malladi's Beltrami framework):
//! small `beta` makes the flows near-linear heat diffusion, large `beta` makes steps look like
//! cliffs that the area-minimising flow barely moves. The default,
//! [`ValueScale::Range`] with [`DEFAULT_RANGE_SPACINGS`], maps the data's full value range
//! (minimum to maximum over all channels, one `beta` for all channels so that colours and
//! vectors keep their proportions) to that many grid spacings, so results do not depend on the
//! data's units. A constant field (no range) gets `beta = 1`: it is flat whatever `beta`.

use rayon::prelude::*;

use super::cell::Simplicial;
use super::complex::{Complex, MAX_VERTICES, max_cells};
use super::error::{ComplexError, InvalidParameter};
use super::topology::{CellLayers, KUHN_PATHS, TetTopology};

/// The default of [`ValueScale::Range`]: the full value range spans this many grid spacings
/// (tuned on the denoising benchmark, README).
pub const DEFAULT_RANGE_SPACINGS: f64 = 16.0;

/// How values become coordinates: coordinate `= beta * value`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValueScale {
    /// `beta = spacings * spacing / (max - min)` over all values and channels (`beta = 1` when
    /// all values are equal): the value range spans `spacings` grid spacings.
    Range { spacings: f64 },
    /// `beta` itself, coordinate units per value unit.
    Fixed(f64),
}

impl Default for ValueScale {
    fn default() -> Self {
        Self::Range {
            spacings: DEFAULT_RANGE_SPACINGS,
        }
    }
}

/// Options of the grid constructors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridParams {
    /// Distance between neighbouring samples along every axis, in coordinate units (default 1:
    /// lengths in pixels or voxels).
    pub spacing: f64,
    pub value_scale: ValueScale,
}

impl Default for GridParams {
    fn default() -> Self {
        Self {
            spacing: 1.0,
            value_scale: ValueScale::default(),
        }
    }
}

/// A grid of values as a complex, with what it takes to read the values back.
#[derive(Debug, Clone, PartialEq)]
pub struct GridComplex<const K: usize> {
    complex: Complex<K>,
    shape: Vec<usize>,
    channels: usize,
    spacing: f64,
    beta: f64,
}

/// An `H x W x C` image as a triangulated surface in R^(2+C).
pub type ImageComplex = GridComplex<3>;
/// A `D x H x W x C` volume as a tetrahedralised 3-manifold in R^(3+C).
pub type VolumeComplex = GridComplex<4>;

impl ImageComplex {
    /// The surface of an image: `values` is `H x W x channels` row-major, `shape = [H, W]`.
    pub fn image(
        values: &[f64],
        shape: [usize; 2],
        channels: usize,
        params: &GridParams,
    ) -> Result<Self, ComplexError> {
        let [h, w] = shape;
        let cells = (h.saturating_sub(1)) * (w.saturating_sub(1)) * 2;
        GridComplex::build(values, &shape, channels, params, cells, |first, out| {
            for (i, pair) in out.chunks_exact_mut(2).enumerate() {
                let square = first / 2 + i;
                let (y, x) = (square / (w - 1), square % (w - 1));
                let a = (y * w + x) as u32;
                let (b, c, d) = (a + 1, a + 1 + w as u32, a + w as u32);
                pair[0] = [a, b, c];
                pair[1] = [a, c, d];
            }
        })
    }
}

impl VolumeComplex {
    /// The 3-manifold of a volume: `values` is `D x H x W x channels` row-major,
    /// `shape = [D, H, W]`.
    pub fn volume(
        values: &[f64],
        shape: [usize; 3],
        channels: usize,
        params: &GridParams,
    ) -> Result<Self, ComplexError> {
        let [d, h, w] = shape;
        let cubes = d.saturating_sub(1) * h.saturating_sub(1) * w.saturating_sub(1);
        let stride = [1u32, w as u32, (h * w) as u32];
        GridComplex::build(values, &shape, channels, params, cubes * 6, |first, out| {
            for (i, six) in out.chunks_exact_mut(6).enumerate() {
                let cube = first / 6 + i;
                let x = cube % (w - 1);
                let y = (cube / (w - 1)) % (h - 1);
                let z = cube / ((w - 1) * (h - 1));
                let v0 = ((z * h + y) * w + x) as u32;
                for (tet, &(path, odd)) in six.iter_mut().zip(&KUHN_PATHS) {
                    let v1 = v0 + stride[path[0]];
                    let v2 = v1 + stride[path[1]];
                    let v3 = v2 + stride[path[2]];
                    *tet = if odd {
                        [v0, v1, v3, v2]
                    } else {
                        [v0, v1, v2, v3]
                    };
                }
            }
        })
    }
}

/// Cells generated per parallel task.
const CELL_CHUNK: usize = 6 * 4096;

impl<const K: usize> GridComplex<K> {
    /// Validates the input, picks `beta`, writes the coordinates and lets `cells(first, out)`
    /// fill each chunk of cells (`first` is the chunk's first cell index).
    fn build(
        values: &[f64],
        shape: &[usize],
        channels: usize,
        params: &GridParams,
        cell_count: usize,
        cells: impl Fn(usize, &mut [[u32; K]]) + Sync,
    ) -> Result<Self, ComplexError> {
        InvalidParameter::positive("spacing", params.spacing)?;
        if let Some(axis) = shape.iter().position(|&s| s < 2) {
            return Err(ComplexError::GridTooSmall {
                axis,
                size: shape[axis],
            });
        }
        if channels == 0 {
            return Err(ComplexError::GridTooSmall {
                axis: shape.len(),
                size: 0,
            });
        }
        let samples = shape
            .iter()
            .try_fold(1usize, |acc, &s| acc.checked_mul(s))
            .filter(|&s| s <= MAX_VERTICES)
            .ok_or(ComplexError::TooLarge {
                what: "grid samples",
                count: shape.iter().fold(1usize, |a, &s| a.saturating_mul(s)),
                limit: MAX_VERTICES,
            })?;
        if cell_count > max_cells(K) {
            return Err(ComplexError::TooLarge {
                what: "cells",
                count: cell_count,
                limit: max_cells(K),
            });
        }
        let expected = samples.checked_mul(channels);
        if expected != Some(values.len()) {
            return Err(ComplexError::GridShape {
                shape: shape.to_vec(),
                channels,
                expected: expected.unwrap_or(usize::MAX),
                values: values.len(),
            });
        }
        if let Some(index) = values.par_iter().position_first(|v| !v.is_finite()) {
            return Err(ComplexError::NonFiniteValue {
                index,
                value: values[index],
            });
        }
        let beta = value_scale(values, params)?;
        let dims = shape.len();
        let n = dims + channels;
        let s = params.spacing;
        let mut coordinates = vec![0.0; samples * n];
        coordinates
            .par_chunks_mut(n)
            .zip(values.par_chunks(channels))
            .enumerate()
            .for_each(|(v, (point, value))| {
                // Axis 0 of the point is the last (fastest) array axis.
                let mut rest = v;
                for axis in 0..dims {
                    let size = shape[dims - 1 - axis];
                    point[axis] = (rest % size) as f64 * s;
                    rest /= size;
                }
                for (p, &f) in point[dims..].iter_mut().zip(value) {
                    *p = beta * f;
                }
            });
        let mut cell_array = vec![[0u32; K]; cell_count];
        cell_array
            .par_chunks_mut(CELL_CHUNK)
            .enumerate()
            .for_each(|(chunk, out)| cells(chunk * CELL_CHUNK, out));
        Ok(Self {
            complex: Complex::from_valid_parts(n, coordinates, cell_array),
            shape: shape.to_vec(),
            channels,
            spacing: s,
            beta,
        })
    }

    /// The complex (vertex `v` is sample `v` in row-major order).
    pub fn complex(&self) -> &Complex<K> {
        &self.complex
    }

    pub fn into_complex(self) -> Complex<K> {
        self.complex
    }

    /// The spatial shape `[H, W]` or `[D, H, W]`.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The number of spatial axes (the leading coordinates): 2 or 3.
    pub fn spatial_dimension(&self) -> usize {
        self.shape.len()
    }

    /// Grid spacing, coordinate units.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// The value scale `beta`: coordinate = `beta * value`.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The values back in the input's units and layout (`samples x channels`, row-major).
    pub fn values(&self) -> Vec<f64> {
        let (d, n, inverse) = (self.shape.len(), self.complex.dimension(), 1.0 / self.beta);
        let mut out = vec![0.0; self.complex.vertex_count() * self.channels];
        out.par_chunks_mut(self.channels)
            .zip(self.complex.coordinates().par_chunks(n))
            .for_each(|(value, point)| {
                for (f, &p) in value.iter_mut().zip(&point[d..]) {
                    *f = p * inverse;
                }
            });
        out
    }

    /// The same grid with the value coordinates of `complex`, which must have this grid's
    /// cells, dimension and spatial coordinates (a flow's output).
    pub(crate) fn with_complex(&self, complex: Complex<K>) -> Self {
        debug_assert_eq!(complex.cells(), self.complex.cells());
        Self {
            complex,
            shape: self.shape.clone(),
            channels: self.channels,
            spacing: self.spacing,
            beta: self.beta,
        }
    }
}

/// The connectivity of a grid's complex, known from the grid.
pub trait GridConnectivity<const K: usize>
where
    Complex<K>: Simplicial<K>,
{
    /// The same connectivity as `self.complex().topology()` (built from the cells), faster
    /// where the grid gives it directly.
    fn topology(&self) -> <Complex<K> as Simplicial<K>>::Topology;
}

impl GridConnectivity<3> for ImageComplex {
    /// From the cells: the mesh [`Topology`](crate::engine::mesh::Topology), linear and
    /// parallel, is already a small part of an image's setup. It records the cells' layers
    /// (row `y` of squares, `2 (W - 1)` triangles, lies between sample rows `y` and `y + 1`),
    /// so `L` is assembled cell by cell.
    fn topology(&self) -> crate::engine::mesh::Topology {
        let topology = self.complex.topology();
        match self.shape[..] {
            [h, w] if h >= 2 && w >= 2 => topology.with_cell_layers(CellLayers {
                cells: 2 * (w - 1),
                vertices: w,
            }),
            _ => topology,
        }
    }
}

impl GridConnectivity<4> for VolumeComplex {
    /// [`TetTopology::kuhn_grid`], without grouping the faces of millions of tetrahedra.
    fn topology(&self) -> TetTopology {
        TetTopology::kuhn_grid([self.shape[0], self.shape[1], self.shape[2]])
    }
}

/// `beta` from the parameters and the data.
fn value_scale(values: &[f64], params: &GridParams) -> Result<f64, ComplexError> {
    let beta = match params.value_scale {
        ValueScale::Fixed(beta) => InvalidParameter::positive("value_scale", beta)?,
        ValueScale::Range { spacings } => {
            InvalidParameter::positive("value_scale.spacings", spacings)?;
            let (lo, hi) = values
                .par_iter()
                .fold(
                    || (f64::INFINITY, f64::NEG_INFINITY),
                    |(lo, hi), &v| (lo.min(v), hi.max(v)),
                )
                .reduce(
                    || (f64::INFINITY, f64::NEG_INFINITY),
                    |a, b| (a.0.min(b.0), a.1.max(b.1)),
                );
            let range = hi - lo;
            if range > 0.0 && range.is_finite() {
                spacings * params.spacing / range
            } else {
                1.0
            }
        }
    };
    // beta * value must stay finite.
    let largest = values.par_iter().map(|v| v.abs()).reduce(|| 0.0, f64::max);
    if !(beta * largest).is_finite() {
        return Err(InvalidParameter {
            name: "value_scale",
            value: beta,
            expected: "small enough that beta * |value| is finite",
        }
        .into());
    }
    Ok(beta)
}
