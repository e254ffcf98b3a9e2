//! The NumPy `.npz` curvature result (`Accept: application/x-npz`): a zip archive with one
//! `.npy` array per quantity, named like the JSON fields (`mean_curvature.npy`, ...), so that
//! `numpy.load(f)["mean_curvature"]` gives what the JSON field `mean_curvature` holds.
//!
//! Every array has one row per *input* vertex, in the input's vertex order (each copy of a
//! welded vertex gets the welded vertex's values):
//! - scalars: little-endian float64, shape `(n,)`; vectors: float64, shape `(n, 3)`;
//!   NaN where a value is undefined (the vertex status says why);
//! - `vertex_status`: fixed-width byte strings `|S24` holding the primary status name (`b"ok"`,
//!   `b"boundary"`, ...; numpy strips the zero padding);
//! - `vertex_flags`: little-endian uint16 bit masks (bit values of
//!   [`crate::engine::VertexStatus`]).
//!
//! Several analyses (a glTF document with several meshes) go into one archive with a prefix per
//! analysis ([`write_meshes_npz`]): `mesh0/mean_curvature.npy`, `mesh1/mean_curvature.npy`, ...
//!
//! Entries are STORED (not deflated): float arrays compress poorly and storing is several times
//! faster. The `.npy` headers come from npyz; the data is encoded in parallel chunks and written
//! in one pass; entries of 4 GiB or more use zip64.

use std::io::{self, Seek, Write};

use npyz::WriterBuilder;
use rayon::prelude::*;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipWriter};

use crate::engine::{CurvatureAnalysis, VertexStatus};
use crate::formats::quantities::{Quantity, Value};

/// Input vertices encoded per parallel task.
const ENCODE_CHUNK: usize = 8192;

/// Bytes per `vertex_status` entry: the longest status name (24, `inconsistent_orientation`).
fn status_width() -> usize {
    VertexStatus::NAMES
        .iter()
        .map(|(_, name)| name.len())
        .chain(["ok".len()])
        .max()
        .unwrap_or(0)
}

/// Writes the `.npz` for `quantities` to `w` (which must be seekable, as zip requires).
pub fn write_curvature_npz<W: Write + Seek>(
    w: W,
    analysis: &CurvatureAnalysis,
    quantities: &[Quantity],
) -> io::Result<()> {
    write_meshes_npz(w, &[("", analysis)], quantities)
}

/// Writes one `.npz` holding several analyses, each entry named `{prefix}{quantity}.npy`:
/// `("mesh0/", a)` gives `mesh0/mean_curvature.npy`, which `numpy.load(f)` lists as
/// `"mesh0/mean_curvature"`. Prefixes must differ (zip entry names must be unique).
pub fn write_meshes_npz<W: Write + Seek>(
    w: W,
    analyses: &[(&str, &CurvatureAnalysis)],
    quantities: &[Quantity],
) -> io::Result<()> {
    let mut zip = ZipWriter::new(w);
    for &(prefix, analysis) in analyses {
        for &q in quantities {
            write_entry(&mut zip, prefix, analysis, q)?;
        }
    }
    let mut w = zip.finish()?;
    w.flush()
}

/// One quantity of one analysis as the entry `{prefix}{name}.npy`.
fn write_entry<W: Write + Seek>(
    zip: &mut ZipWriter<W>,
    prefix: &str,
    analysis: &CurvatureAnalysis,
    q: Quantity,
) -> io::Result<()> {
    let n = analysis.input_vertex_count();
    let (descr, item) = match q {
        Quantity::VertexStatus => (format!("|S{}", status_width()), status_width()),
        Quantity::VertexFlags => ("<u2".to_string(), 2),
        _ => ("<f8".to_string(), 8 * q.components()),
    };
    let shape: Vec<u64> = if q.components() == 3 {
        vec![n as u64, 3]
    } else {
        vec![n as u64]
    };
    let data_len = n as u64 * item as u64;
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Stored)
        .large_file(data_len + 4096 >= u64::from(u32::MAX));
    zip.start_file(format!("{prefix}{}.npy", q.name()), options)?;
    let type_str: npyz::TypeStr = descr
        .parse()
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, format!("{e}")))?;
    npyz::WriteOptions::<f64>::new()
        .dtype(npyz::DType::Plain(type_str))
        .shape(&shape)
        .writer(&mut *zip)
        .write_header_only()?;
    // Encode and write a bounded block at a time, each block in parallel chunks.
    let block = ENCODE_CHUNK * rayon::current_num_threads().max(1) * 4;
    let mut buffer = Vec::new();
    for start in (0..n).step_by(block) {
        let end = (start + block).min(n);
        buffer.clear();
        buffer.resize((end - start) * item, 0);
        buffer
            .par_chunks_mut(ENCODE_CHUNK * item)
            .enumerate()
            .for_each(|(c, out)| {
                let first = start + c * ENCODE_CHUNK;
                for (k, slot) in out.chunks_exact_mut(item).enumerate() {
                    let v = analysis.welded_vertex(first + k);
                    encode(q.value(analysis, v), slot);
                }
            });
        zip.write_all(&buffer)?;
    }
    Ok(())
}

/// One array of [`write_arrays_npz`], encoded like the arrays of a mesh result.
#[derive(Debug, Clone, Copy)]
pub enum NpzArray<'a> {
    /// Little-endian float64 of this shape (the product of `shape` is `values.len()`).
    F64 {
        shape: &'a [usize],
        values: &'a [f64],
    },
    /// `vertex_status`: each status's primary name as a `|S24` byte string.
    Status(&'a [VertexStatus]),
    /// `vertex_flags`: each status's bits as little-endian uint16.
    Flags(&'a [VertexStatus]),
    /// Little-endian int32, shape `(len,)` (a sparse matrix's indices).
    I32(&'a [i32]),
    /// Little-endian int64, shape `(len,)` (indices too large for int32, a matrix's shape).
    I64(&'a [i64]),
    /// One byte string as a 0-d `|S{len}` array, as numpy stores a Python `bytes` scalar
    /// (`scipy.sparse.save_npz`'s `format`, `b"csr"`).
    Bytes(&'a [u8]),
}

/// Writes named arrays of any shape as one `.npz` (entries `{name}.npy`, STORED), for results
/// that are not a [`CurvatureAnalysis`] (complexes in R^n: vectors of n components).
pub fn write_arrays_npz<W: Write + Seek>(w: W, arrays: &[(&str, NpzArray)]) -> io::Result<()> {
    let mut zip = ZipWriter::new(w);
    for &(name, array) in arrays {
        let (descr, item, shape, count) = match array {
            NpzArray::F64 { shape, values } => {
                if shape.iter().product::<usize>() != values.len() {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidInput,
                        format!(
                            "{name}: shape {shape:?} does not hold {} values",
                            values.len()
                        ),
                    ));
                }
                ("<f8".to_string(), 8, shape.to_vec(), values.len())
            }
            NpzArray::Status(s) => (
                format!("|S{}", status_width()),
                status_width(),
                vec![s.len()],
                s.len(),
            ),
            NpzArray::Flags(s) => ("<u2".to_string(), 2, vec![s.len()], s.len()),
            NpzArray::I32(v) => ("<i4".to_string(), 4, vec![v.len()], v.len()),
            NpzArray::I64(v) => ("<i8".to_string(), 8, vec![v.len()], v.len()),
            NpzArray::Bytes(b) => (format!("|S{}", b.len()), b.len(), vec![], 1),
        };
        let data_len = count as u64 * item as u64;
        let options = SimpleFileOptions::default()
            .compression_method(CompressionMethod::Stored)
            .large_file(data_len + 4096 >= u64::from(u32::MAX));
        zip.start_file(format!("{name}.npy"), options)?;
        let type_str: npyz::TypeStr = descr
            .parse()
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, format!("{e}")))?;
        let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
        npyz::WriteOptions::<f64>::new()
            .dtype(npyz::DType::Plain(type_str))
            .shape(&shape)
            .writer(&mut zip)
            .write_header_only()?;
        let mut buffer = Vec::with_capacity(ENCODE_CHUNK * item);
        for start in (0..count).step_by(ENCODE_CHUNK) {
            let end = (start + ENCODE_CHUNK).min(count);
            buffer.clear();
            buffer.resize((end - start) * item, 0);
            for (k, slot) in buffer.chunks_exact_mut(item).enumerate() {
                let value = match array {
                    NpzArray::F64 { values, .. } => Value::Scalar(values[start + k]),
                    NpzArray::Status(s) => Value::Name(s[start + k].primary_name()),
                    NpzArray::Flags(s) => Value::Bits(s[start + k].bits()),
                    NpzArray::I32(v) => {
                        slot.copy_from_slice(&v[start + k].to_le_bytes());
                        continue;
                    }
                    NpzArray::I64(v) => {
                        slot.copy_from_slice(&v[start + k].to_le_bytes());
                        continue;
                    }
                    NpzArray::Bytes(b) => {
                        slot.copy_from_slice(b);
                        continue;
                    }
                };
                encode(value, slot);
            }
            zip.write_all(&buffer)?;
        }
    }
    let mut w = zip.finish()?;
    w.flush()
}

/// Writes one value into its fixed-size slot (little-endian; names zero-padded).
#[inline]
fn encode(value: Value, slot: &mut [u8]) {
    match value {
        Value::Scalar(x) => slot.copy_from_slice(&x.to_le_bytes()),
        Value::Vector(v) => {
            for (out, c) in slot.chunks_exact_mut(8).zip(v) {
                out.copy_from_slice(&c.to_le_bytes());
            }
        }
        Value::Name(name) => {
            let n = name.len().min(slot.len());
            slot[..n].copy_from_slice(&name.as_bytes()[..n]);
            slot[n..].fill(0);
        }
        Value::Bits(bits) => slot.copy_from_slice(&bits.to_le_bytes()),
    }
}

#[cfg(test)]
mod tests {
    use std::io::{Cursor, Read};

    use super::*;
    use crate::engine::{TriMesh, analyze_curvature, shapes};

    fn npz(analysis: &CurvatureAnalysis, quantities: &[Quantity]) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        write_curvature_npz(&mut out, analysis, quantities).unwrap();
        out.into_inner()
    }

    fn entry(archive: &mut zip::ZipArchive<Cursor<&[u8]>>, name: &str) -> Vec<u8> {
        let mut file = archive.by_name(name).unwrap();
        assert_eq!(file.compression(), CompressionMethod::Stored);
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).unwrap();
        bytes
    }

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Reads every array back and compares it with `Quantity::value` in input order.
    fn check_round_trip(analysis: &CurvatureAnalysis) {
        let n = analysis.input_vertex_count();
        let bytes = npz(analysis, &Quantity::ALL);
        let mut archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        assert_eq!(archive.len(), Quantity::ALL.len());
        for q in Quantity::ALL {
            let data = entry(&mut archive, &format!("{}.npy", q.name()));
            let npy = npyz::NpyFile::new(&data[..]).unwrap();
            let expected = |v: usize| q.value(analysis, analysis.welded_vertex(v));
            match q {
                Quantity::VertexStatus => {
                    assert_eq!(npy.shape(), &[n as u64]);
                    assert_eq!(npy.dtype().descr(), "'|S24'");
                    let names: Vec<Vec<u8>> = npy.into_vec().unwrap();
                    for (v, name) in names.iter().enumerate() {
                        let Value::Name(want) = expected(v) else {
                            unreachable!()
                        };
                        assert_eq!(name.as_slice(), want.as_bytes(), "vertex {v}");
                    }
                }
                Quantity::VertexFlags => {
                    assert_eq!(npy.shape(), &[n as u64]);
                    assert_eq!(npy.dtype().descr(), "'<u2'");
                    let bits: Vec<u16> = npy.into_vec().unwrap();
                    for (v, b) in bits.iter().enumerate() {
                        let Value::Bits(want) = expected(v) else {
                            unreachable!()
                        };
                        assert_eq!(*b, want, "vertex {v}");
                    }
                }
                _ => {
                    assert_eq!(npy.dtype().descr(), "'<f8'");
                    let values: Vec<f64> = if q.components() == 3 {
                        assert_eq!(npy.shape(), &[n as u64, 3], "{}", q.name());
                        npy.into_vec().unwrap()
                    } else {
                        assert_eq!(npy.shape(), &[n as u64], "{}", q.name());
                        npy.into_vec().unwrap()
                    };
                    for v in 0..n {
                        let want: Vec<f64> = match expected(v) {
                            Value::Scalar(x) => vec![x],
                            Value::Vector(x) => x.to_vec(),
                            _ => unreachable!(),
                        };
                        let got = &values[v * want.len()..(v + 1) * want.len()];
                        assert!(
                            got.iter().zip(&want).all(|(a, b)| same(*a, *b)),
                            "{} vertex {v}: {got:?} vs {want:?}",
                            q.name()
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn sphere_round_trip() {
        let mesh = shapes::octahedron_sphere(2);
        let analysis = analyze_curvature(mesh, &Default::default()).unwrap();
        check_round_trip(&analysis);
        // A closed sphere has finite curvatures; spot-check one value against the engine.
        let bytes = npz(&analysis, &[Quantity::MeanCurvature]);
        let mut archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let data = entry(&mut archive, "mean_curvature.npy");
        let h: Vec<f64> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
        assert_eq!(h.len(), analysis.input_vertex_count());
        assert_eq!(
            h[5],
            analysis.vertices.mean_curvatures[analysis.welded_vertex(5)]
        );
        assert!(h.iter().all(|x| x.is_finite() && *x > 0.0));
    }

    #[test]
    fn soup_with_boundary_keeps_input_order_and_nan() {
        // A triangle soup of an open patch: welding merges the copies, each copy gets its
        // welded vertex's values, and boundary vertices carry NaN curvatures.
        let sphere = shapes::octahedron_sphere(1);
        let keep: Vec<[u32; 3]> = sphere
            .faces()
            .iter()
            .copied()
            .filter(|f| {
                f.iter()
                    .all(|&i| sphere.positions()[i as usize][2] >= -1e-9)
            })
            .collect();
        let mut positions = Vec::new();
        let mut faces = Vec::new();
        for f in &keep {
            let base = positions.len() as u32;
            positions.extend(f.iter().map(|&i| sphere.positions()[i as usize]));
            faces.push([base, base + 1, base + 2]);
        }
        let mesh = TriMesh::new(positions, faces).unwrap();
        let analysis = analyze_curvature(mesh, &Default::default()).unwrap();
        assert!(analysis.welded.merged_vertices > 0);
        check_round_trip(&analysis);
        let bytes = npz(&analysis, &[Quantity::K1, Quantity::VertexStatus]);
        let mut archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let data = entry(&mut archive, "k1.npy");
        let k1: Vec<f64> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
        assert!(k1.iter().any(|x| x.is_nan()));
        let data = entry(&mut archive, "vertex_status.npy");
        let names: Vec<Vec<u8>> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
        assert!(names.iter().any(|s| s == b"boundary"));
    }

    #[test]
    fn selected_quantities_only_and_empty_list() {
        let analysis =
            analyze_curvature(shapes::octahedron_sphere(1), &Default::default()).unwrap();
        let bytes = npz(&analysis, &[Quantity::Normals, Quantity::VertexFlags]);
        let archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let mut names: Vec<String> = archive
            .file_names()
            .map(|n| n.unwrap().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["normals.npy", "vertex_flags.npy"]);
        let bytes = npz(&analysis, &[]);
        assert_eq!(
            zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap().len(),
            0
        );
    }

    #[test]
    fn several_analyses_under_prefixes() {
        let small = analyze_curvature(shapes::octahedron_sphere(1), &Default::default()).unwrap();
        let large = analyze_curvature(shapes::octahedron_sphere(2), &Default::default()).unwrap();
        let mut out = Cursor::new(Vec::new());
        write_meshes_npz(
            &mut out,
            &[("mesh0/", &small), ("mesh2/", &large)],
            &[Quantity::MeanCurvature, Quantity::VertexStatus],
        )
        .unwrap();
        let bytes = out.into_inner();
        let mut archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let mut names: Vec<String> = archive
            .file_names()
            .map(|n| n.unwrap().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "mesh0/mean_curvature.npy",
                "mesh0/vertex_status.npy",
                "mesh2/mean_curvature.npy",
                "mesh2/vertex_status.npy"
            ]
        );
        for (prefix, analysis) in [("mesh0/", &small), ("mesh2/", &large)] {
            let data = entry(&mut archive, &format!("{prefix}mean_curvature.npy"));
            let h: Vec<f64> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
            assert_eq!(h.len(), analysis.input_vertex_count());
            for (v, x) in h.iter().enumerate() {
                let want = analysis.vertices.mean_curvatures[analysis.welded_vertex(v)];
                assert!(same(*x, want), "{prefix} vertex {v}");
            }
        }
    }

    #[test]
    fn status_names_fit_the_width() {
        assert_eq!(status_width(), 24);
        let mut slot = [0xffu8; 24];
        encode(Value::Name("ok"), &mut slot);
        assert_eq!(&slot[..3], b"ok\0");
        assert!(slot[2..].iter().all(|&b| b == 0));
    }

    /// Arrays of any shape: (V, n) float64, status names and flags, read back.
    #[test]
    fn arrays_of_any_shape_round_trip() {
        let values: Vec<f64> = (0..10).map(|i| i as f64 * 0.5).collect();
        let status = [VertexStatus::OK, VertexStatus::BOUNDARY];
        let mut out = Cursor::new(Vec::new());
        write_arrays_npz(
            &mut out,
            &[
                (
                    "mean_curvature_normal",
                    NpzArray::F64 {
                        shape: &[2, 5],
                        values: &values,
                    },
                ),
                ("vertex_status", NpzArray::Status(&status)),
                ("vertex_flags", NpzArray::Flags(&status)),
            ],
        )
        .unwrap();
        let bytes = out.into_inner();
        let mut archive = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let data = entry(&mut archive, "mean_curvature_normal.npy");
        let npy = npyz::NpyFile::new(&data[..]).unwrap();
        assert_eq!(npy.shape(), &[2, 5]);
        assert_eq!(npy.into_vec::<f64>().unwrap(), values);
        let data = entry(&mut archive, "vertex_status.npy");
        let names: Vec<Vec<u8>> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
        assert_eq!(names, [b"ok".to_vec(), b"boundary".to_vec()]);
        let data = entry(&mut archive, "vertex_flags.npy");
        let bits: Vec<u16> = npyz::NpyFile::new(&data[..]).unwrap().into_vec().unwrap();
        assert_eq!(bits, [0, VertexStatus::BOUNDARY.bits()]);
        let bad = write_arrays_npz(
            Cursor::new(Vec::new()),
            &[(
                "x",
                NpzArray::F64 {
                    shape: &[3],
                    values: &values,
                },
            )],
        );
        assert!(bad.is_err());
    }

    /// Writes a sample to `$BELTRAMI_NPZ_SAMPLE` for checking with numpy by hand:
    /// `BELTRAMI_NPZ_SAMPLE=/tmp/s.npz cargo test --lib formats::npz -- --ignored`.
    #[test]
    #[ignore]
    fn write_sample_for_numpy() {
        let Ok(path) = std::env::var("BELTRAMI_NPZ_SAMPLE") else {
            return;
        };
        let analysis =
            analyze_curvature(shapes::octahedron_sphere(2), &Default::default()).unwrap();
        let file = std::fs::File::create(path).unwrap();
        write_curvature_npz(io::BufWriter::new(file), &analysis, &Quantity::ALL).unwrap();
    }
}
