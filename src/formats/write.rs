//! What every mesh writer shares: the output side of smoothing, where the result is the input
//! mesh with new positions ([`crate::formats::write_mesh`] picks the writer; a glTF input is
//! rewritten in place instead, [`crate::formats::gltf::rewrite_gltf_positions`]).
//!
//! Common rules of every writer:
//! - vertices in the given order, faces in the given order, each triangle's corners in its
//!   order (so the winding and the client's vertex order survive); for STL, a triangle soup,
//!   facet `i` is triangle `i` with its corners in order;
//! - text formats write coordinates in shortest round-trip form (`ryu`): the repository's
//!   readers give back the same `f64` bit for bit. PLY is written with `double` properties
//!   (exact as well); binary STL holds `f32`, so its coordinates come back rounded to `f32`;
//! - nothing is written unless the whole mesh can be: every coordinate must be finite (and, for
//!   STL and GLB, within the `f32` range), every index must name a vertex; otherwise a
//!   [`MeshWriteError`] names the first culprit. No writer ever emits NaN or infinity.

use std::fmt;
use std::io::{self, Write};

use crate::formats::{MeshFormat, ReadError};

/// Why a mesh could not be written.
#[derive(Debug)]
pub enum MeshWriteError {
    /// A coordinate that the format cannot hold: not finite, or (for `f32` formats) outside the
    /// `f32` range. `mesh` is the glTF mesh entry (index into `GltfMeshes::meshes`) when there
    /// are several meshes.
    BadCoordinate {
        mesh: Option<usize>,
        vertex: usize,
        value: f64,
        why: &'static str,
    },
    /// A triangle refers to a vertex that does not exist.
    IndexOutOfRange {
        face: usize,
        index: u32,
        vertex_count: usize,
    },
    /// The output exceeds what the format can describe (a binary STL's `u32` facet count, a
    /// GLB's 4 GiB).
    TooLarge(String),
    /// The format has no writer here (a `.gltf` JSON output: ask for GLB).
    Unsupported(MeshFormat),
    /// The glTF document the output is built from could not be read.
    Document(ReadError),
    /// The sink failed.
    Io(io::Error),
}

impl fmt::Display for MeshWriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWriteError::BadCoordinate {
                mesh,
                vertex,
                value,
                why,
            } => {
                if let Some(m) = mesh {
                    write!(f, "mesh {m} ")?;
                }
                write!(
                    f,
                    "vertex {vertex}: coordinate {value} cannot be written ({why})"
                )
            }
            MeshWriteError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            } => write!(
                f,
                "face {face}: index {index} is out of range (the mesh has {vertex_count} vertices)"
            ),
            MeshWriteError::TooLarge(what) => write!(f, "the output is too large: {what}"),
            MeshWriteError::Unsupported(format) => write!(
                f,
                "no {} writer: a glTF result is written as GLB",
                format.name()
            ),
            MeshWriteError::Document(e) => write!(f, "{e}"),
            MeshWriteError::Io(e) => write!(f, "writing the mesh: {e}"),
        }
    }
}

impl std::error::Error for MeshWriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            MeshWriteError::Document(e) => Some(e),
            MeshWriteError::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<io::Error> for MeshWriteError {
    fn from(e: io::Error) -> Self {
        MeshWriteError::Io(e)
    }
}

impl From<ReadError> for MeshWriteError {
    fn from(e: ReadError) -> Self {
        MeshWriteError::Document(e)
    }
}

/// What range a format's coordinates have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Precision {
    F64,
    F32,
}

/// Checks every coordinate (finite; within the `f32` range for [`Precision::F32`]) and every
/// index; the first culprit is the error.
pub(crate) fn check_mesh<const N: usize>(
    positions: &[[f64; N]],
    triangles: &[[u32; 3]],
    precision: Precision,
    mesh: Option<usize>,
) -> Result<(), MeshWriteError> {
    for (vertex, p) in positions.iter().enumerate() {
        for &value in p {
            let why = if !value.is_finite() {
                "not finite"
            } else if precision == Precision::F32 && !(value as f32).is_finite() {
                "outside the f32 range of the format"
            } else {
                continue;
            };
            return Err(MeshWriteError::BadCoordinate {
                mesh,
                vertex,
                value,
                why,
            });
        }
    }
    let vertex_count = positions.len();
    for (face, t) in triangles.iter().enumerate() {
        if let Some(&index) = t.iter().find(|&&v| v as usize >= vertex_count) {
            return Err(MeshWriteError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            });
        }
    }
    Ok(())
}

/// Appends `x` (finite) in shortest round-trip form.
#[inline]
pub(crate) fn push_f64(out: &mut Vec<u8>, buffer: &mut ryu::Buffer, x: f64) {
    out.extend_from_slice(buffer.format_finite(x).as_bytes());
}

/// Appends `v` in decimal.
#[inline]
pub(crate) fn push_u64(out: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

/// Bytes gathered before each `write_all`.
pub(crate) const FLUSH_AT: usize = 1 << 16;

/// A mesh file written record by record: the records gather in a buffer that goes to the sink
/// every [`FLUSH_AT`] bytes, so a writer never holds the whole file (the loop every writer
/// shares).
pub(crate) struct Records<'w, W: Write> {
    sink: &'w mut W,
    out: Vec<u8>,
    /// Shortest round-trip formatting of the text formats' numbers.
    pub(crate) numbers: ryu::Buffer,
}

impl<'w, W: Write> Records<'w, W> {
    /// Starts the file with `header`.
    pub(crate) fn new(sink: &'w mut W, header: &[u8]) -> Self {
        let mut out = Vec::with_capacity(FLUSH_AT + 256);
        out.extend_from_slice(header);
        Self {
            sink,
            out,
            numbers: ryu::Buffer::new(),
        }
    }

    /// Appends one record per item (`record` writes item `i` into the buffer).
    pub(crate) fn each<T>(
        &mut self,
        items: &[T],
        mut record: impl FnMut(&mut Vec<u8>, &mut ryu::Buffer, usize, &T),
    ) -> io::Result<()> {
        for (i, item) in items.iter().enumerate() {
            record(&mut self.out, &mut self.numbers, i, item);
            if self.out.len() >= FLUSH_AT {
                self.sink.write_all(&self.out)?;
                self.out.clear();
            }
        }
        Ok(())
    }

    /// Appends bytes between records.
    pub(crate) fn raw(&mut self, bytes: &[u8]) {
        self.out.extend_from_slice(bytes);
    }

    /// Writes what is left and flushes the sink.
    pub(crate) fn finish(self) -> io::Result<()> {
        self.sink.write_all(&self.out)?;
        self.sink.flush()
    }
}

/// Appends `values` in shortest round-trip form, separated by `separator`.
pub(crate) fn push_f64s(
    out: &mut Vec<u8>,
    numbers: &mut ryu::Buffer,
    values: &[f64],
    separator: u8,
) {
    for (k, &c) in values.iter().enumerate() {
        if k > 0 {
            out.push(separator);
        }
        push_f64(out, numbers, c);
    }
}

/// Appends `indices + base` in decimal, each after `separator`.
pub(crate) fn push_indices(out: &mut Vec<u8>, indices: &[u32], base: u64, separator: u8) {
    for &v in indices {
        out.push(separator);
        push_u64(out, v as u64 + base);
    }
}

/// How a line-based text format (OBJ, OFF, ASCII PLY) writes its records: one line per vertex,
/// `vertex_tag` then the coordinates separated by spaces; one line per triangle, `face_tag`
/// then ` i j k` with indices counted from `index_base`.
pub(crate) struct TextRecords {
    pub(crate) vertex_tag: &'static [u8],
    pub(crate) face_tag: &'static [u8],
    pub(crate) index_base: u64,
}

/// The records of OFF and of ASCII PLY: `x y z` and `3 i j k` (0-based).
pub(crate) const OFF_AND_PLY_RECORDS: TextRecords = TextRecords {
    vertex_tag: b"",
    face_tag: b"3",
    index_base: 0,
};

impl TextRecords {
    /// Checks the mesh (`f64` range), then writes `header`, the vertex lines and the face
    /// lines; nothing is written if the check fails.
    pub(crate) fn write<W: Write>(
        &self,
        w: &mut W,
        header: &[u8],
        positions: &[[f64; 3]],
        triangles: &[[u32; 3]],
    ) -> Result<(), MeshWriteError> {
        check_mesh(positions, triangles, Precision::F64, None)?;
        let mut file = Records::new(w, header);
        file.each(positions, |out, numbers, _, p| {
            out.extend_from_slice(self.vertex_tag);
            push_f64s(out, numbers, p, b' ');
            out.push(b'\n');
        })?;
        file.each(triangles, |out, _, _, t| {
            out.extend_from_slice(self.face_tag);
            push_indices(out, t, self.index_base, b' ');
            out.push(b'\n');
        })?;
        file.finish()?;
        Ok(())
    }
}
