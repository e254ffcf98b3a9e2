//! The smoothed result of a PLY upload: the user's file with new positions. The header is kept
//! byte for byte (format, comments, `obj_info`, every element and property), and so is every
//! record of every element but the `x`, `y`, `z` (and `nx`, `ny`, `nz`) values of the `vertex`
//! records: other vertex properties (colours, confidences, texture coordinates, lists), the
//! faces with their other properties, other elements (`edge`, `material`, ...), bytes after the
//! last element, in their order and encoding (ASCII, binary little or big endian).
//!
//! - `x`, `y`, `z` get the new position in their own declared type: `double` as is, `float`
//!   rounded to `f32`, an integer type rounded to the nearest integer (a value outside the
//!   type's range is an error, not clamped). ASCII numbers are written in shortest round-trip
//!   form of that type (`f32` digits for `float`), so each reads back as the value stored.
//! - `nx`, `ny`, `nz` (when all three are floating-point scalars) become the unit area-weighted
//!   normal of the smoothed mesh ([`area_weighted_normals`]): the normalised sum of the
//!   triangles' area normals around each vertex, where copies of a vertex (records with
//!   bit-identical new positions: the smoother moves the copies of a welded vertex together)
//!   whose input normals agree within [`HARD_EDGE_DEGREES`] share one normal (a seam shades as
//!   one surface) and copies whose input normals differ more keep their own (a hard edge). A
//!   vertex no triangle of area touches keeps its normal as it came; integer normals are kept
//!   as they came too (their scale is the exporter's).
//!
//! The source is bytes that [`super::read_ply`] accepted, whose `vertex` records are the
//! vertices of `positions`, in order, and whose faces gave `triangles`.

use crate::engine::operators::normal_transport::area_weighted_normals;
use crate::formats::ply::read::{Encoding, Header, PropertyType, Scalar, parse_header};
use crate::formats::text::{Records, parse_f64, parse_int, tokens};
use crate::formats::write::{MeshWriteError, Precision, check_mesh, push_f64};

/// Degrees. Copies of a vertex whose input normals differ by more keep separate normals (the
/// glTF rewrite's default, [`crate::formats::gltf::GltfPositionsParams`], for the same reasons).
pub const HARD_EDGE_DEGREES: f64 = 10.0;

/// What a rewritten vertex value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Position(usize),
    Normal(usize),
}

/// A vertex property that is rewritten: its index in the element, type and role.
#[derive(Debug, Clone, Copy)]
struct Target {
    property: usize,
    ty: Scalar,
    role: Role,
}

/// A bug (the source and the positions do not belong together), not bad input.
fn mismatch(what: String) -> MeshWriteError {
    MeshWriteError::Io(std::io::Error::other(what))
}

/// The `vertex` element's index and its rewritten properties, in property order.
fn targets(header: &Header) -> Result<(usize, Vec<Target>), MeshWriteError> {
    let vertex = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| mismatch("the PLY source has no vertex element".into()))?;
    let properties = &header.elements[vertex].properties;
    let scalar = |name: &str| {
        properties
            .iter()
            .position(|p| p.name == name)
            .and_then(|k| match properties[k].ty {
                PropertyType::Scalar(ty) => Some((k, ty)),
                PropertyType::List { .. } => None,
            })
    };
    let mut targets = Vec::with_capacity(6);
    for (axis, name) in ["x", "y", "z"].into_iter().enumerate() {
        let (property, ty) =
            scalar(name).ok_or_else(|| mismatch(format!("the PLY source has no scalar {name}")))?;
        targets.push(Target {
            property,
            ty,
            role: Role::Position(axis),
        });
    }
    let normals = ["nx", "ny", "nz"].map(scalar);
    if normals
        .iter()
        .all(|n| n.is_some_and(|(_, ty)| !ty.is_integer()))
    {
        for (axis, n) in normals.into_iter().enumerate() {
            let (property, ty) = n.expect("checked above");
            targets.push(Target {
                property,
                ty,
                role: Role::Normal(axis),
            });
        }
    }
    targets.sort_by_key(|t| t.property);
    Ok((vertex, targets))
}

/// The byte span of every target value of every vertex record (`targets.len()` per record, in
/// file order), walking the payload from its start to the end of the `vertex` element.
fn value_spans(
    source: &[u8],
    header: &Header,
    vertex: usize,
    targets: &[Target],
) -> Result<Vec<(usize, usize)>, MeshWriteError> {
    let count = header.elements[vertex].count;
    let mut spans = Vec::with_capacity(count * targets.len());
    let truncated = || mismatch("the PLY source ends inside its vertex element".into());
    match header.encoding {
        Encoding::Ascii => {
            let payload = &source[header.payload_start..];
            let mut records = Records::new(payload, header.lines + 1, None);
            for (e, element) in header.elements[..=vertex].iter().enumerate() {
                if element.properties.is_empty() {
                    continue; // empty records take no line
                }
                for _ in 0..element.count {
                    let (text, _) = records.next_record().ok_or_else(truncated)?;
                    if e != vertex {
                        continue;
                    }
                    let mut fields = tokens(text);
                    let mut next = || fields.next().ok_or_else(truncated);
                    let mut target = targets.iter().peekable();
                    for (k, property) in element.properties.iter().enumerate() {
                        let token = next()?;
                        if let PropertyType::List { .. } = property.ty {
                            let n = parse_int(token).ok_or_else(truncated)?;
                            for _ in 0..n {
                                next()?;
                            }
                        } else if target.next_if(|t| t.property == k).is_some() {
                            // Tokens are slices of `source`: their offset is their address's.
                            let start = token.as_ptr() as usize - source.as_ptr() as usize;
                            spans.push((start, start + token.len()));
                        }
                    }
                }
            }
        }
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            let big = header.encoding == Encoding::BinaryBigEndian;
            let mut pos = header.payload_start;
            for (e, element) in header.elements[..=vertex].iter().enumerate() {
                for _ in 0..element.count {
                    let mut target = targets.iter().peekable();
                    for (k, property) in element.properties.iter().enumerate() {
                        match property.ty {
                            PropertyType::Scalar(ty) => {
                                let end = pos + ty.size();
                                if e == vertex && target.next_if(|t| t.property == k).is_some() {
                                    spans.push((pos, end));
                                }
                                pos = end;
                            }
                            PropertyType::List { count, item } => {
                                let bytes =
                                    source.get(pos..pos + count.size()).ok_or_else(truncated)?;
                                let n = count.decode(bytes, big).max(0.0) as usize;
                                pos += count.size() + n * item.size();
                            }
                        }
                    }
                }
            }
            if pos > source.len() {
                return Err(truncated());
            }
        }
    }
    Ok(spans)
}

/// The value stored in one span.
fn decode(source: &[u8], span: (usize, usize), ty: Scalar, encoding: Encoding) -> Option<f64> {
    let bytes = &source[span.0..span.1];
    match encoding {
        Encoding::Ascii => parse_f64(bytes),
        Encoding::BinaryLittleEndian => Some(ty.decode(bytes, false)),
        Encoding::BinaryBigEndian => Some(ty.decode(bytes, true)),
    }
}

/// The smallest and largest value of an integer type.
fn integer_range(ty: Scalar) -> (f64, f64) {
    match ty {
        Scalar::Char => (i8::MIN.into(), i8::MAX.into()),
        Scalar::UChar => (0.0, u8::MAX.into()),
        Scalar::Short => (i16::MIN.into(), i16::MAX.into()),
        Scalar::UShort => (0.0, u16::MAX.into()),
        Scalar::Int => (i32::MIN.into(), i32::MAX.into()),
        Scalar::UInt => (0.0, u32::MAX.into()),
        Scalar::Float | Scalar::Double => (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// `v` as `ty` holds it (rounded to `f32`, or to an integer), or why it cannot be held.
fn stored(v: f64, ty: Scalar) -> Result<f64, &'static str> {
    match ty {
        Scalar::Double => Ok(v),
        Scalar::Float => {
            let f = v as f32;
            f.is_finite()
                .then_some(f64::from(f))
                .ok_or("outside the f32 range of the PLY property")
        }
        _ => {
            let (lo, hi) = integer_range(ty);
            let r = v.round();
            (lo <= r && r <= hi)
                .then_some(r)
                .ok_or("outside the range of the PLY property's integer type")
        }
    }
}

/// Appends `v` (already [`stored`] as `ty`) as an ASCII token of that type.
fn push_ascii(out: &mut Vec<u8>, numbers: &mut ryu::Buffer, v: f64, ty: Scalar) {
    match ty {
        Scalar::Double => push_f64(out, numbers, v),
        Scalar::Float => out.extend_from_slice(numbers.format_finite(v as f32).as_bytes()),
        _ => out.extend_from_slice((v as i64).to_string().as_bytes()),
    }
}

/// Writes `v` (already [`stored`] as `ty`) over `slot` in the binary encoding.
fn put_binary(slot: &mut [u8], v: f64, ty: Scalar, big: bool) {
    macro_rules! put {
        ($x:expr) => {{
            let x = $x;
            slot.copy_from_slice(&if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            });
        }};
    }
    match ty {
        Scalar::Char => put!(v as i8),
        Scalar::UChar => put!(v as u8),
        Scalar::Short => put!(v as i16),
        Scalar::UShort => put!(v as u16),
        Scalar::Int => put!(v as i32),
        Scalar::UInt => put!(v as u32),
        Scalar::Float => put!(v as f32),
        Scalar::Double => put!(v),
    }
}

/// `source` (a PLY that [`super::read_ply`] accepted, giving `triangles`) with the `k`-th
/// vertex record at `positions[k]` and its normals recomputed; see the module docs. Nothing is
/// written for a position the declared types cannot hold (the error names the vertex), or when
/// `positions` does not have one entry per vertex record.
pub fn rewrite_ply_positions(
    source: &[u8],
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<Vec<u8>, MeshWriteError> {
    check_mesh(positions, triangles, Precision::F64, None)?;
    let header = parse_header(source)?;
    let (vertex, targets) = targets(&header)?;
    let count = header.elements[vertex].count;
    if count != positions.len() {
        return Err(mismatch(format!(
            "{} new positions for {count} vertex records",
            positions.len()
        )));
    }
    let spans = value_spans(source, &header, vertex, &targets)?;

    // Every position as its properties store it, checked before anything is written.
    let mut stored_positions = vec![[0.0; 3]; positions.len()];
    for (v, (p, out)) in positions.iter().zip(&mut stored_positions).enumerate() {
        for t in &targets {
            if let Role::Position(axis) = t.role {
                out[axis] = stored(p[axis], t.ty).map_err(|why| MeshWriteError::BadCoordinate {
                    mesh: None,
                    vertex: v,
                    value: p[axis],
                    why,
                })?;
            }
        }
    }
    let has_normals = targets.len() == 6;
    let normals = if has_normals {
        let input: Vec<Option<[f64; 3]>> = spans
            .chunks_exact(6)
            .map(|record| {
                let mut n = [0.0; 3];
                for (t, &span) in targets.iter().zip(record) {
                    if let Role::Normal(axis) = t.role {
                        n[axis] = decode(source, span, t.ty, header.encoding)?;
                    }
                }
                Some(n)
            })
            .collect();
        area_weighted_normals(positions, triangles, &input, HARD_EDGE_DEGREES.to_radians())
    } else {
        Vec::new()
    };
    // The new value of target `t` of vertex `v`, `None` to keep the bytes.
    let value_of = |v: usize, t: &Target| match t.role {
        Role::Position(axis) => Some(stored_positions[v][axis]),
        Role::Normal(axis) => normals[v].and_then(|n| stored(n[axis], t.ty).ok()),
    };

    match header.encoding {
        Encoding::Ascii => {
            let mut out = Vec::with_capacity(source.len() + source.len() / 4);
            let mut numbers = ryu::Buffer::new();
            let mut copied = 0;
            for (k, &(start, end)) in spans.iter().enumerate() {
                let t = &targets[k % targets.len()];
                out.extend_from_slice(&source[copied..start]);
                match value_of(k / targets.len(), t) {
                    Some(x) => push_ascii(&mut out, &mut numbers, x, t.ty),
                    None => out.extend_from_slice(&source[start..end]),
                }
                copied = end;
            }
            out.extend_from_slice(&source[copied..]);
            Ok(out)
        }
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            let big = header.encoding == Encoding::BinaryBigEndian;
            let mut out = source.to_vec();
            for (k, &(start, end)) in spans.iter().enumerate() {
                let t = &targets[k % targets.len()];
                if let Some(x) = value_of(k / targets.len(), t) {
                    put_binary(&mut out[start..end], x, t.ty, big);
                }
            }
            Ok(out)
        }
    }
}

#[cfg(test)]
mod tests;
