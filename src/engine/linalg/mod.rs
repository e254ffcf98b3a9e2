//! Sparse linear solves for the implicit flows, on faer 0.24 (pure Rust, pinned to its minor:
//! faer's API moves between minors).
//!
//! The flows solve one system per time step whose sparsity pattern depends on the topology only
//! (the pattern of [`crate::engine::operators::laplacian::laplacian_pattern`], or
//! [`crate::engine::nd::stiffness_pattern`] of a complex in R^n). So the symbolic analysis
//! (fill-reducing ordering, elimination tree, supernodes) is done once in
//! [`SymmetricSolver::new`] / [`GeneralSolver::new`], and every step only refactors the values.
//!
//! - [`SymmetricSolver`]: sparse Cholesky `A = L L^T` for symmetric positive definite systems:
//!   the mesh's implicit fairing `(M + dt L) x' = M x`, and both field flows
//!   ([`crate::engine::nd::flow`]), isotropic `M + dt L` and anisotropic `M + dt L_g` (a
//!   per-cell conductance keeps `L_g` PSD), up to
//!   [`AUTO_CHOLESKY_MAX_VERTICES`](crate::engine::nd::flow::AUTO_CHOLESKY_MAX_VERTICES)
//!   vertices under the default solver choice.
//! - [`GeneralSolver`]: sparse LU with partial pivoting for non-symmetric systems: only the
//!   mesh's anisotropic flow (section 6.3) `(M + dt W L) x' = M x`, whose per-vertex weights
//!   `W` break the symmetry. No field flow uses it.
//! - [`cg::conjugate_gradient`]: Jacobi-preconditioned conjugate gradients for the field
//!   flows' SPD systems above that size, whose factor would not fit in memory (a 128^3
//!   volume's would take tens of GB), and for the mesh's implicit fairing on large meshes.
//! - [`bicgstab::bicgstab`]: Jacobi-preconditioned BiCGSTAB for the anisotropic mesh flow's
//!   non-symmetric systems on large meshes (`smoothing::MeshSolver`).
//!
//! Right-hand sides are fields of `N`-vectors stored row-major (`[[f64; N]]`, one row per
//! unknown), or flat row-major slices of a runtime width; every column is solved at once.
//! A factorisation that breaks down, or a solution that is not finite, is a [`SolveError`],
//! never a NaN result.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, Lu, SymbolicLlt, SymbolicLu};
use faer::sparse::linalg::{LltError, LuError};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{MatMut, Side};
use thiserror::Error;

use crate::engine::operators::laplacian::CsrMatrix;

pub mod bicgstab;
pub mod cg;

/// Why a sparse solve failed. The flows report it instead of returning a broken mesh.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    /// Cholesky met a non-positive pivot: the matrix is not positive definite (for instance a
    /// time step so large that rounding dominates, or a mesh without area).
    #[error(
        "the system matrix is not positive definite (Cholesky pivot {pivot} of {dimension} failed)"
    )]
    NotPositiveDefinite { pivot: usize, dimension: usize },
    /// LU found no usable pivot.
    #[error("the system matrix is singular (LU found no pivot at step {step} of {dimension})")]
    Singular { step: usize, dimension: usize },
    /// The factorisation's memory could not be reserved.
    #[error("the sparse factorisation needs more memory than is available")]
    OutOfMemory,
    /// The solution has a NaN or infinite entry (an ill-conditioned system).
    #[error("the solution of the linear system is not finite at unknown {row}")]
    NonFinite { row: usize },
    /// An iterative solve ([`cg::conjugate_gradient`]) did not reach its tolerance.
    #[error(
        "conjugate gradients did not converge: relative residual {relative_residual:e} after {iterations} iterations"
    )]
    NotConverged {
        iterations: usize,
        relative_residual: f64,
    },
    /// The matrix is larger than the solver's 32-bit indices allow.
    #[error("the system has {nonzeros} non-zeros, more than the solver's limit of {limit}")]
    TooLarge { nonzeros: usize, limit: usize },
}

impl From<faer::sparse::FaerError> for SolveError {
    fn from(_: faer::sparse::FaerError) -> Self {
        // FaerError is IndexOverflow or OutOfMemory; indices are checked up front, so a failure
        // here is an allocation.
        SolveError::OutOfMemory
    }
}

/// A square pattern converted once to the 32-bit compressed columns faer reads.
///
/// For a symmetric matrix, CSR arrays read as CSC give the same matrix. For a non-symmetric one
/// they give its transpose, which [`GeneralSolver`] accounts for by solving with `A^T^T`.
#[derive(Debug, Clone)]
struct Pattern {
    dimension: usize,
    column_offsets: Vec<u32>,
    row_indices: Vec<u32>,
}

impl Pattern {
    fn new(matrix: &CsrMatrix) -> Result<Self, SolveError> {
        let nonzeros = matrix.columns.len();
        let limit = u32::MAX as usize;
        if nonzeros > limit {
            return Err(SolveError::TooLarge { nonzeros, limit });
        }
        Ok(Self {
            dimension: matrix.dimension(),
            column_offsets: matrix.row_offsets.iter().map(|&o| o as u32).collect(),
            row_indices: matrix.columns.clone(),
        })
    }

    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, u32> {
        // Checked: offsets ascend and rows are sorted and in range, as CsrMatrix guarantees;
        // the check is linear and negligible next to a factorisation.
        SymbolicSparseColMatRef::new_checked(
            self.dimension,
            self.dimension,
            &self.column_offsets,
            None,
            &self.row_indices,
        )
    }

    fn with_values<'a>(&'a self, values: &'a [f64]) -> SparseColMatRef<'a, u32, f64> {
        assert_eq!(
            values.len(),
            self.row_indices.len(),
            "values match the pattern"
        );
        SparseColMatRef::new(self.symbolic(), values)
    }
}

/// A numeric factorisation `$factor`, ready to solve: faer's factor `$field` and the
/// dimension, with the solve methods, which run `$field.$method(columns)` on a column-major
/// block.
macro_rules! numeric_factor {
    ($(#[$doc:meta])* $factor:ident($field:ident: $type:ty), $method:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $factor {
            $field: $type,
            dimension: usize,
        }

        impl $factor {
            /// Overwrites `rhs` (`dimension x N`, row-major) with `A^-1 rhs`.
            pub fn solve<const N: usize>(&self, rhs: &mut [[f64; N]]) -> Result<(), SolveError> {
                self.solve_rows(rhs.as_flattened_mut(), N)
            }

            /// Overwrites `rhs` (`dimension x width`, row-major) with `A^-1 rhs`.
            pub fn solve_rows(&self, rhs: &mut [f64], width: usize) -> Result<(), SolveError> {
                solve_columns(self.dimension, rhs, width, |columns| {
                    self.$field.$method(columns)
                })
            }
        }
    };
}

/// Sparse Cholesky for symmetric positive definite matrices with one fixed pattern.
#[derive(Debug, Clone)]
pub struct SymmetricSolver {
    pattern: Pattern,
    symbolic: SymbolicLlt<u32>,
}

impl SymmetricSolver {
    /// Analyses the pattern of `matrix` (its values are ignored). The pattern must be
    /// structurally symmetric with the diagonal present, as the Laplacian pattern is.
    pub fn new(matrix: &CsrMatrix) -> Result<Self, SolveError> {
        let pattern = Pattern::new(matrix)?;
        let symbolic = SymbolicLlt::try_new(pattern.symbolic(), Side::Lower)?;
        Ok(Self { pattern, symbolic })
    }

    /// Factors the matrix with this solver's pattern and `values` (in the pattern's order; only
    /// the lower triangle is read, so the matrix is taken as exactly symmetric).
    pub fn factor(&self, values: &[f64]) -> Result<CholeskyFactor, SolveError> {
        let dimension = self.pattern.dimension;
        let matrix = self.pattern.with_values(values);
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), matrix, Side::Lower).map_err(
            |e| match e {
                LltError::Numeric(
                    faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index },
                ) => SolveError::NotPositiveDefinite {
                    pivot: index,
                    dimension,
                },
                LltError::Generic(e) => e.into(),
            },
        )?;
        Ok(CholeskyFactor { llt, dimension })
    }
}

numeric_factor!(
    /// A numeric Cholesky factorisation, ready to solve.
    CholeskyFactor(llt: Llt<u32, f64>),
    solve_in_place
);

/// Sparse LU with partial pivoting for square non-symmetric matrices with one fixed pattern.
#[derive(Debug, Clone)]
pub struct GeneralSolver {
    pattern: Pattern,
    symbolic: SymbolicLu<u32>,
}

impl GeneralSolver {
    /// Analyses the pattern of `matrix` (its values are ignored).
    pub fn new(matrix: &CsrMatrix) -> Result<Self, SolveError> {
        let pattern = Pattern::new(matrix)?;
        let symbolic = SymbolicLu::try_new(pattern.symbolic())?;
        Ok(Self { pattern, symbolic })
    }

    /// Factors the matrix `A` whose CSR values (in the pattern's order) are `values`.
    pub fn factor(&self, values: &[f64]) -> Result<LuFactor, SolveError> {
        let dimension = self.pattern.dimension;
        // The CSR arrays read as CSC are A^T; LuFactor::solve solves with its transpose.
        let transposed = self.pattern.with_values(values);
        let lu =
            Lu::try_new_with_symbolic(self.symbolic.clone(), transposed).map_err(|e| match e {
                LuError::SymbolicSingular { index } => SolveError::Singular {
                    step: index,
                    dimension,
                },
                LuError::Generic(e) => e.into(),
            })?;
        Ok(LuFactor { lu, dimension })
    }
}

numeric_factor!(
    /// A numeric LU factorisation of `A^T`, ready to solve with `A` (by solving with the
    /// factor's transpose).
    LuFactor(lu: Lu<u32, f64>),
    solve_transpose_in_place
);

/// Copies a row-major `dimension x width` block to column-major (faer's solves stream down
/// columns), runs `solve` on it, checks the result is finite and copies it back.
fn solve_columns(
    dimension: usize,
    rhs: &mut [f64],
    width: usize,
    solve: impl FnOnce(MatMut<'_, f64>),
) -> Result<(), SolveError> {
    assert_eq!(rhs.len(), dimension * width, "right-hand side shape");
    let mut columns = vec![0.0; rhs.len()];
    for (row, values) in rhs.chunks_exact(width).enumerate() {
        for (k, &v) in values.iter().enumerate() {
            columns[k * dimension + row] = v;
        }
    }
    solve(MatMut::from_column_major_slice_mut(
        &mut columns,
        dimension,
        width,
    ));
    for (row, values) in rhs.chunks_exact_mut(width).enumerate() {
        for (k, v) in values.iter_mut().enumerate() {
            *v = columns[k * dimension + row];
            if !v.is_finite() {
                return Err(SolveError::NonFinite { row });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
