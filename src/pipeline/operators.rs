//! The operators as data (`POST /v1/operators`, `beltrami operators`): the cotangent stiffness
//! `L` or the lumped mass `M` of the uploaded mesh, as a sparse matrix over its *welded*
//! vertices, with the map from every input vertex to its row.
//!
//! - `L` is the engine's ([`crate::engine::operators::laplacian`]): positive semi-definite,
//!   `L_ij = -(cot a_ij + cot b_ij) / 2` for neighbours, `L_ii = -sum_{j != i} L_ij`, so
//!   `L 1 = 0` and `L = L^T` bit for bit; dimensionless (cotangents). Libigl's `cotmatrix` is
//!   `-L`. The same `L` the curvature pass uses: `(L x)_i / A_i` is the mean curvature normal.
//! - `M = diag(A_i)` with `A_i` the vertex area of `?area=` (`mixed` by default, `voronoi`,
//!   `barycentric`), in length^2; mixed and barycentric areas sum to the surface's area.
//! - Meshes are welded as for curvature (`?weld=`); a glTF's meshes are each welded on their
//!   own and their matrices placed block-diagonally, in document order, as the curvature
//!   result concatenates their vertices.
//! - A JSON complex in R^n (rows of length n != 3) or of tetrahedra gives the section 7
//!   operators of [`crate::engine::nd`]: `L` from the cells' dot products, `M` the vertex areas
//!   of `?area=` (triangles) or the barycentric volumes (tetrahedra, whatever `?area=` says, as
//!   on the curvature route). Complexes are not welded: `vertex_map` is the identity.
//!
//! The renderers ([`crate::formats::sparse`]): scipy's CSR `.npz`, COO JSON and MatrixMarket.

use std::io::Cursor;

use serde_json::{Value, json};

use crate::engine::TriMesh;
use crate::engine::geometry::AreaKind;
use crate::engine::mesh::scale::PowerOfTwo;
use crate::engine::mesh::weld::weld;
use crate::engine::mesh::{Topology, WeldMode};
use crate::engine::nd::{AnyComplex, Simplicial, stiffness_and_masses};
use crate::engine::operators::laplacian::{CsrMatrix, cotan_laplacian, vertex_areas};
use crate::engine::operators::ring::RingParams;
use crate::engine::options::named_options;
use crate::formats::json::JsonComplex;
use crate::formats::sparse::{write_coo_json, write_csr_npz, write_matrix_market};
use crate::formats::{MeshDocument, ReadLimits, ReadMesh};
use crate::pipeline::complex::{check_weld, manifold_dimension_of};
use crate::pipeline::field::complex_of_json;
use crate::pipeline::{Control, Error, Input, Output, Rejection, RejectionKind, Representation};
use crate::pipeline::{map_gltf_meshes, read_upload};

/// Which operator `POST /v1/operators` returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OperatorMatrix {
    /// The cotangent stiffness `L` (PSD convention).
    #[default]
    Laplacian,
    /// The diagonal mass `M = diag(A_i)`.
    Mass,
}

named_options!(OperatorMatrix { Laplacian => "laplacian", Mass => "mass" });

/// The media types an operator is offered as, the default first (the 406 lists them).
pub const OPERATOR_MEDIA_TYPES: [&str; 3] = [
    "text/x-matrix-market",
    "application/x-npz",
    "application/json",
];

/// Options of one operator job; [`Default`] gives the documented defaults (`L`, mixed areas
/// for `M`, exact welding).
#[derive(Debug, Clone, Copy, Default)]
pub struct OperatorsJobParams {
    pub matrix: OperatorMatrix,
    /// The vertex areas of `M` (unused by `L`).
    pub area: AreaKind,
    pub weld: WeldMode,
}

/// What the matrix is over: a mesh's welded vertices or a complex's rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorDomain {
    /// Triangles in R^3 (meshes, every glTF mesh), welded.
    Mesh,
    /// A JSON complex of triangles in R^n.
    Triangles { dimension: usize },
    /// A JSON complex of tetrahedra in R^n.
    Tetrahedra { dimension: usize },
}

/// A finished operator job: the matrix over welded vertices and the input's map onto them.
#[derive(Debug)]
pub struct OperatorOutput {
    pub params: OperatorsJobParams,
    pub domain: OperatorDomain,
    /// Square, `#welded x #welded`, columns sorted per row.
    pub matrix: CsrMatrix,
    /// `vertex_map[v]`: the row of input vertex `v`.
    pub vertex_map: Vec<u32>,
}

impl OperatorOutput {
    pub fn estimated_bytes(&self) -> usize {
        self.matrix.values.len() * 12
            + self.matrix.row_offsets.len() * 8
            + self.vertex_map.len() * 4
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_map.len()
    }

    /// The area kind `M` was computed with, `None` for `L` (tetrahedra: barycentric volumes).
    fn area(&self) -> Option<AreaKind> {
        match (self.params.matrix, self.domain) {
            (OperatorMatrix::Laplacian, _) => None,
            (OperatorMatrix::Mass, OperatorDomain::Tetrahedra { .. }) => {
                Some(AreaKind::Barycentric)
            }
            (OperatorMatrix::Mass, _) => Some(self.params.area),
        }
    }

    /// What the matrix is, as the JSON result's first members and the MatrixMarket comments.
    fn description(&self) -> Vec<(&'static str, Value)> {
        let (domain, dimension) = match self.domain {
            OperatorDomain::Mesh => ("mesh", 3),
            OperatorDomain::Triangles { dimension } => ("triangles", dimension),
            OperatorDomain::Tetrahedra { dimension } => ("tetrahedra", dimension),
        };
        vec![
            ("matrix", json!(self.params.matrix.name())),
            ("area", json!(self.area().map(AreaKind::name))),
            ("cells", json!(domain)),
            ("dimension", json!(dimension)),
            ("input_vertex_count", json!(self.vertex_map.len())),
        ]
    }
}

fn ring(params: &OperatorsJobParams) -> RingParams {
    RingParams {
        area: params.area,
        ..RingParams::default()
    }
}

/// `diag(values)` as a CSR matrix.
fn diagonal(values: Vec<f64>) -> CsrMatrix {
    let n = values.len();
    CsrMatrix {
        row_offsets: (0..=n).collect(),
        columns: (0..n as u32).collect(),
        values,
    }
}

/// The operator of one triangle mesh in R^3, welded, and its input-to-row map.
fn mesh_operator(
    mesh: &ReadMesh,
    params: &OperatorsJobParams,
) -> Result<(CsrMatrix, Vec<u32>), Error> {
    let tri = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone())
        .map_err(|e| Rejection::from_mesh_error(&e))?;
    let welded = weld(tri, params.weld).map_err(|e| Rejection::from_mesh_error(&e))?;
    let topology = Topology::new(&welded.mesh);
    // A mesh of extreme extent is computed at a normal size (as the curvature analysis does):
    // `L` is dimensionless, the areas are scaled back.
    let scale = PowerOfTwo::normalizing(welded.mesh.positions());
    let scaled = scale.map(|s| s.scaled(&welded.mesh));
    let at_scale = scaled.as_ref().unwrap_or(&welded.mesh);
    let matrix = match params.matrix {
        OperatorMatrix::Laplacian => cotan_laplacian(at_scale, &topology, &ring(params)),
        OperatorMatrix::Mass => {
            let mut areas = vertex_areas(at_scale, &topology, &ring(params));
            if let Some(s) = scale {
                let back = s.inverse();
                areas.iter_mut().for_each(|a| *a = back.apply_power(*a, 2));
            }
            diagonal(areas)
        }
    };
    let vertex_map = (0..welded.input_vertex_count())
        .map(|v| welded.welded_vertex(v) as u32)
        .collect();
    Ok((matrix, vertex_map))
}

/// Several meshes' operators as one block-diagonal matrix, rows and input vertices in order.
fn block_diagonal(blocks: Vec<(CsrMatrix, Vec<u32>)>) -> (CsrMatrix, Vec<u32>) {
    let mut matrix = CsrMatrix {
        row_offsets: vec![0],
        columns: Vec::new(),
        values: Vec::new(),
    };
    let mut vertex_map = Vec::new();
    for (block, map) in blocks {
        let (first_row, first_entry) = (matrix.dimension() as u32, matrix.values.len());
        matrix
            .row_offsets
            .extend(block.row_offsets[1..].iter().map(|&o| o + first_entry));
        matrix
            .columns
            .extend(block.columns.iter().map(|&c| c + first_row));
        matrix.values.extend_from_slice(&block.values);
        vertex_map.extend(map.iter().map(|&r| r + first_row));
    }
    (matrix, vertex_map)
}

/// The section 7 operator of a JSON complex (not welded).
fn complex_operator(
    complex: JsonComplex,
    params: &OperatorsJobParams,
    limits: &ReadLimits,
) -> Result<(OperatorDomain, CsrMatrix), Error> {
    let dimension = complex.dimension;
    check_weld(
        params.weld,
        dimension,
        manifold_dimension_of(&complex.cells),
    )?;
    let ring = ring(params);
    let (domain, (stiffness, masses)) = match complex_of_json(complex, limits)? {
        AnyComplex::Triangles(c) => (
            OperatorDomain::Triangles { dimension },
            stiffness_and_masses(&c, &c.topology(), &ring),
        ),
        AnyComplex::Tetrahedra(c) => (
            OperatorDomain::Tetrahedra { dimension },
            stiffness_and_masses(&c, &c.topology(), &ring),
        ),
    };
    let matrix = match params.matrix {
        OperatorMatrix::Laplacian => stiffness,
        OperatorMatrix::Mass => diagonal(masses),
    };
    Ok((domain, matrix))
}

/// Reads the upload and assembles the operator.
pub(crate) fn compute_operators(
    input: &Input,
    params: &OperatorsJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<Output, Error> {
    let (domain, (matrix, vertex_map)) = match read_upload(input, limits)? {
        MeshDocument::Mesh(mesh) => {
            control.set_progress(0.3);
            control.check()?;
            (OperatorDomain::Mesh, mesh_operator(&mesh, params)?)
        }
        MeshDocument::Gltf(meshes) => {
            let blocks = map_gltf_meshes(&meshes, (0.2, 0.8), control, |m, _, end| {
                let block = mesh_operator(&m.mesh, params)?;
                control.set_progress(end);
                Ok(block)
            })?;
            (OperatorDomain::Mesh, block_diagonal(blocks))
        }
        MeshDocument::Complex(c) => {
            control.set_progress(0.3);
            control.check()?;
            let (domain, matrix) = complex_operator(c, params, limits)?;
            let identity = (0..matrix.dimension() as u32).collect();
            (domain, (matrix, identity))
        }
    };
    control.set_progress(1.0);
    Ok(Output::Operator(Box::new(OperatorOutput {
        params: *params,
        domain,
        matrix,
        vertex_map,
    })))
}

/// Renders an operator as scipy's CSR `.npz`, COO JSON or MatrixMarket (symmetric: both `L`
/// and `M` are).
pub(crate) fn render_operator(
    output: &OperatorOutput,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    let io_error = |e: std::io::Error| Rejection::internal(format!("writing the result: {e}"));
    let (matrix, map) = (&output.matrix, output.vertex_map.as_slice());
    match representation {
        Representation::Npz => {
            let mut out = Cursor::new(Vec::new());
            write_csr_npz(&mut out, matrix, map).map_err(io_error)?;
            Ok(out.into_inner())
        }
        Representation::Json => {
            let mut out = Vec::with_capacity(matrix.values.len() * 40 + map.len() * 8 + 256);
            write_coo_json(&mut out, matrix, map, output.description()).map_err(io_error)?;
            Ok(out)
        }
        Representation::MatrixMarket => {
            let comment: Vec<String> = std::iter::once("beltrami operators".to_string())
                .chain(output.description().iter().map(|(k, v)| format!("{k} {v}")))
                .collect();
            let mut out = Vec::with_capacity(matrix.values.len() * 24 + map.len() * 8 + 256);
            write_matrix_market(&mut out, matrix, map, true, &comment).map_err(io_error)?;
            Ok(out)
        }
        _ => Err(operator_not_acceptable()),
    }
}

/// The 406 of an operator asked for in a representation it does not have.
pub fn operator_not_acceptable() -> Rejection {
    Rejection::new(
        RejectionKind::NotAcceptable,
        "not-acceptable",
        "Not acceptable",
        "operators are available as text/x-matrix-market (the default), application/x-npz \
         (scipy.sparse.load_npz) and application/json (COO)",
    )
    .with("supported", OPERATOR_MEDIA_TYPES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_diagonal_offsets_rows_columns_and_map() {
        let a = diagonal(vec![1.0, 2.0]);
        let b = CsrMatrix {
            row_offsets: vec![0, 2, 4],
            columns: vec![0, 1, 0, 1],
            values: vec![1.0, -1.0, -1.0, 1.0],
        };
        let (m, map) = block_diagonal(vec![(a, vec![0, 1, 1]), (b, vec![1, 0])]);
        assert_eq!(m.row_offsets, [0, 1, 2, 4, 6]);
        assert_eq!(m.columns, [0, 1, 2, 3, 2, 3]);
        assert_eq!(m.get(3, 2), -1.0);
        assert_eq!(map, [0, 1, 1, 3, 2]);
    }

    #[test]
    fn matrix_names() {
        assert_eq!("mass".parse::<OperatorMatrix>(), Ok(OperatorMatrix::Mass));
        assert_eq!(OperatorMatrix::default().name(), "laplacian");
        assert!("stiffness".parse::<OperatorMatrix>().is_err());
    }
}
