//! Sparse operator matrices (`POST /v1/operators`, `beltrami operators`) in three formats, each
//! with the `vertex_map` that ties the matrix's rows (welded vertices) to the input's vertices:
//!
//! - `.npz` ([`write_csr_npz`]): exactly what `scipy.sparse.save_npz` writes for a CSR matrix,
//!   so `scipy.sparse.load_npz(f)` reads it (a `csr_matrix`): `indices` and `indptr` (int32, or
//!   int64 when the entry count or dimension does not fit int32, as scipy chooses), `format`
//!   (the 0-d `|S3` byte string `b"csr"`), `shape` (int64, `(n, n)`) and `data` (float64), plus
//!   `vertex_map` (the same integer type as `indices`), which `load_npz` ignores and
//!   `numpy.load(f)["vertex_map"]` reads. Entries are STORED, as [`super::npz`] writes them.
//! - JSON ([`write_coo_json`]): COO triplets `rows`, `cols`, `values` (every stored entry, row by
//!   row, columns ascending), `shape` `[n, n]` and `vertex_map`, after the caller's own members.
//! - MatrixMarket ([`write_matrix_market`]): `%%MatrixMarket matrix coordinate real symmetric`
//!   (the lower triangle, `i >= j`, 1-based) or `general` (every entry), values in the shortest
//!   form that reads back to the same `f64`; the `vertex_map` in comment lines that readers
//!   skip (`% vertex_map <len>` then lines `% <welded index> ...`, 0-based, 16 per line).
//!
//! `vertex_map[v]` is the row (0-based) of input vertex `v`: copies of a welded vertex share it.

use std::io::{self, Seek, Write};

use serde_json::Value;

use crate::engine::operators::laplacian::CsrMatrix;
use crate::formats::json::{Member, push_number, write_result};
use crate::formats::npz::{NpzArray, write_arrays_npz};

/// Input vertices per `% ` comment line of the MatrixMarket `vertex_map`.
const MAP_PER_LINE: usize = 16;

/// Writes `matrix` as `scipy.sparse.save_npz` writes a CSR matrix, plus `vertex_map`.
pub fn write_csr_npz<W: Write + Seek>(
    w: W,
    matrix: &CsrMatrix,
    vertex_map: &[u32],
) -> io::Result<()> {
    let n = matrix.dimension();
    let entries = matrix.values.len();
    // scipy's `get_index_dtype`: int32 unless a value does not fit.
    let fits_i32 = entries.max(n).max(vertex_map.len()) <= i32::MAX as usize;
    let shape = [n as i64, n as i64];
    let shape = NpzArray::I64(&shape);
    let format = NpzArray::Bytes(b"csr");
    let data = NpzArray::F64 {
        shape: &[entries],
        values: &matrix.values,
    };
    let rest = [shape, format, data];
    if fits_i32 {
        write_csr_arrays::<W, i32>(w, matrix, vertex_map, rest)
    } else {
        write_csr_arrays::<W, i64>(w, matrix, vertex_map, rest)
    }
}

/// The integer type of the `.npz`'s index arrays (scipy's int32, or int64 when they do not fit).
trait NpzIndex: Sized {
    fn from_index(x: usize) -> Self;
    fn array(values: &[Self]) -> NpzArray<'_>;
}

impl NpzIndex for i32 {
    fn from_index(x: usize) -> Self {
        x as i32
    }
    fn array(values: &[Self]) -> NpzArray<'_> {
        NpzArray::I32(values)
    }
}

impl NpzIndex for i64 {
    fn from_index(x: usize) -> Self {
        x as i64
    }
    fn array(values: &[Self]) -> NpzArray<'_> {
        NpzArray::I64(values)
    }
}

/// [`write_csr_npz`]'s archive with the index arrays (`indices`, `indptr`, `vertex_map`) as
/// `I`, and `[shape, format, data]` as they are.
fn write_csr_arrays<W: Write + Seek, I: NpzIndex>(
    w: W,
    matrix: &CsrMatrix,
    vertex_map: &[u32],
    [shape, format, data]: [NpzArray<'_>; 3],
) -> io::Result<()> {
    let indices: Vec<I> = matrix
        .columns
        .iter()
        .map(|&c| I::from_index(c as usize))
        .collect();
    let indptr: Vec<I> = matrix
        .row_offsets
        .iter()
        .map(|&o| I::from_index(o))
        .collect();
    let map: Vec<I> = vertex_map
        .iter()
        .map(|&v| I::from_index(v as usize))
        .collect();
    write_arrays_npz(
        w,
        &[
            ("indices", I::array(&indices)),
            ("indptr", I::array(&indptr)),
            ("format", format),
            ("shape", shape),
            ("data", data),
            ("vertex_map", I::array(&map)),
        ],
    )
}

/// The row of every stored entry, in storage order.
fn entry_rows(matrix: &CsrMatrix) -> impl Iterator<Item = usize> + '_ {
    (0..matrix.dimension())
        .flat_map(|r| std::iter::repeat_n(r, matrix.row_offsets[r + 1] - matrix.row_offsets[r]))
}

/// A JSON column of `len` integers, entry `i` being `value(i)`.
fn integer_column<'a>(len: usize, value: impl Fn(usize) -> u64 + Sync + 'a) -> Member<'a> {
    Member::Column {
        len,
        push: Box::new(move |out, i| {
            // Writing to a Vec cannot fail.
            let _ = write!(out, "{}", value(i));
        }),
    }
}

/// Writes `matrix` as a JSON object: `members` first (what the matrix is), then `shape`,
/// `rows`, `cols`, `values` (COO, in CSR storage order) and `vertex_map`.
pub fn write_coo_json(
    out: &mut Vec<u8>,
    matrix: &CsrMatrix,
    vertex_map: &[u32],
    members: Vec<(&str, Value)>,
) -> io::Result<()> {
    let n = matrix.dimension();
    let rows: Vec<usize> = entry_rows(matrix).collect();
    let mut all: Vec<(&str, Member)> = members
        .into_iter()
        .map(|(name, value)| (name, Member::Value(value)))
        .collect();
    all.push(("shape", Member::Value(serde_json::json!([n, n]))));
    let columns = &matrix.columns;
    all.push(("rows", integer_column(rows.len(), move |i| rows[i] as u64)));
    all.push((
        "cols",
        integer_column(columns.len(), |i| u64::from(columns[i])),
    ));
    let values = &matrix.values;
    all.push((
        "values",
        Member::Column {
            len: values.len(),
            push: Box::new(move |out, i| push_number(out, values[i])),
        },
    ));
    all.push((
        "vertex_map",
        integer_column(vertex_map.len(), |i| u64::from(vertex_map[i])),
    ));
    write_result(out, &all)
}

/// Writes `matrix` in the MatrixMarket coordinate format: `symmetric` writes the lower triangle
/// only (the matrix must be symmetric), otherwise `general` and every entry. `comment` lines
/// (without their `%`) follow the banner, then the `vertex_map`.
pub fn write_matrix_market<W: Write>(
    mut w: W,
    matrix: &CsrMatrix,
    vertex_map: &[u32],
    symmetric: bool,
    comment: &[String],
) -> io::Result<()> {
    let n = matrix.dimension();
    let kind = if symmetric { "symmetric" } else { "general" };
    writeln!(w, "%%MatrixMarket matrix coordinate real {kind}")?;
    for line in comment {
        writeln!(w, "% {line}")?;
    }
    writeln!(w, "% vertex_map {}", vertex_map.len())?;
    for chunk in vertex_map.chunks(MAP_PER_LINE) {
        let line: Vec<String> = chunk.iter().map(u32::to_string).collect();
        writeln!(w, "% {}", line.join(" "))?;
    }
    let kept = |r: usize, c: usize| !symmetric || c <= r;
    let count = entry_rows(matrix)
        .zip(&matrix.columns)
        .filter(|&(r, &c)| kept(r, c as usize))
        .count();
    writeln!(w, "{n} {n} {count}")?;
    let mut number = ryu::Buffer::new();
    for ((r, &c), &v) in entry_rows(matrix).zip(&matrix.columns).zip(&matrix.values) {
        if kept(r, c as usize) {
            writeln!(w, "{} {} {}", r + 1, c + 1, number.format(v))?;
        }
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use std::io::{Cursor, Read};

    use super::*;

    /// The 3 x 3 path Laplacian `[[1,-1,0],[-1,2,-1],[0,-1,1]]` of vertices 0-1-2.
    fn path() -> CsrMatrix {
        CsrMatrix {
            row_offsets: vec![0, 2, 5, 7],
            columns: vec![0, 1, 0, 1, 2, 1, 2],
            values: vec![1.0, -1.0, -1.0, 2.0, -1.0, -1.0, 1.0],
        }
    }

    fn entry(bytes: &[u8], name: &str) -> npyz::NpyFile<Cursor<Vec<u8>>> {
        let mut archive = zip::ZipArchive::new(Cursor::new(bytes)).unwrap();
        let mut data = Vec::new();
        archive
            .by_name(name)
            .unwrap()
            .read_to_end(&mut data)
            .unwrap();
        npyz::NpyFile::new(Cursor::new(data)).unwrap()
    }

    #[test]
    fn npz_has_save_npz_layout() {
        let mut out = Cursor::new(Vec::new());
        write_csr_npz(&mut out, &path(), &[0, 1, 2, 1]).unwrap();
        let bytes = out.into_inner();
        let archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let names: Vec<String> = archive
            .file_names()
            .map(|n| n.unwrap().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "indices.npy",
                "indptr.npy",
                "format.npy",
                "shape.npy",
                "data.npy",
                "vertex_map.npy"
            ]
        );
        let indices = entry(&bytes, "indices.npy");
        assert_eq!(indices.dtype().descr(), "'<i4'");
        assert_eq!(indices.into_vec::<i32>().unwrap(), [0, 1, 0, 1, 2, 1, 2]);
        let indptr = entry(&bytes, "indptr.npy");
        assert_eq!(indptr.into_vec::<i32>().unwrap(), [0, 2, 5, 7]);
        let format = entry(&bytes, "format.npy");
        assert_eq!(format.dtype().descr(), "'|S3'");
        assert!(format.shape().is_empty(), "a 0-d array");
        assert_eq!(format.into_vec::<Vec<u8>>().unwrap(), [b"csr".to_vec()]);
        let shape = entry(&bytes, "shape.npy");
        assert_eq!(shape.dtype().descr(), "'<i8'");
        assert_eq!(shape.into_vec::<i64>().unwrap(), [3, 3]);
        let data = entry(&bytes, "data.npy");
        assert_eq!(data.into_vec::<f64>().unwrap(), path().values);
        let map = entry(&bytes, "vertex_map.npy");
        assert_eq!(map.into_vec::<i32>().unwrap(), [0, 1, 2, 1]);
    }

    #[test]
    fn json_is_coo_in_storage_order() {
        let mut out = Vec::new();
        let members = vec![("matrix", Value::from("laplacian"))];
        write_coo_json(&mut out, &path(), &[0, 1, 2], members).unwrap();
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["matrix"], "laplacian");
        assert_eq!(v["shape"], serde_json::json!([3, 3]));
        assert_eq!(v["rows"], serde_json::json!([0, 0, 1, 1, 1, 2, 2]));
        assert_eq!(v["cols"], serde_json::json!([0, 1, 0, 1, 2, 1, 2]));
        assert_eq!(
            v["values"],
            serde_json::json!([1.0, -1.0, -1.0, 2.0, -1.0, -1.0, 1.0])
        );
        assert_eq!(v["vertex_map"], serde_json::json!([0, 1, 2]));
    }

    #[test]
    fn matrix_market_symmetric_and_general() {
        let map: Vec<u32> = (0..17).map(|v| v % 3).collect();
        let mut out = Vec::new();
        write_matrix_market(&mut out, &path(), &map, true, &["L".to_string()]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "%%MatrixMarket matrix coordinate real symmetric");
        assert_eq!(lines[1], "% L");
        assert_eq!(lines[2], "% vertex_map 17");
        assert_eq!(lines[3], "% 0 1 2 0 1 2 0 1 2 0 1 2 0 1 2 0");
        assert_eq!(lines[4], "% 1");
        assert_eq!(
            &lines[5..],
            [
                "3 3 5", "1 1 1.0", "2 1 -1.0", "2 2 2.0", "3 2 -1.0", "3 3 1.0"
            ]
        );
        let mut out = Vec::new();
        write_matrix_market(&mut out, &path(), &[0, 1, 2], false, &[]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "%%MatrixMarket matrix coordinate real general");
        assert_eq!(lines[3], "3 3 7");
        assert_eq!(lines.len(), 4 + 7);
        // Values read back to the same bits.
        let tiny = CsrMatrix {
            row_offsets: vec![0, 1],
            columns: vec![0],
            values: vec![0.1 + 0.2],
        };
        let mut out = Vec::new();
        write_matrix_market(&mut out, &tiny, &[0], true, &[]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let last = text.lines().last().unwrap();
        let value: f64 = last.split(' ').nth(2).unwrap().parse().unwrap();
        assert_eq!(value.to_bits(), (0.1f64 + 0.2).to_bits());
    }
}
