//! NumPy `.npy` arrays as fields: bytes in, a flat row-major array of `f64` with its shape and
//! dtype out, and back in the same shape and dtype.
//!
//! - Shapes: (H, W), (H, W, C), (D, H, W) or (D, H, W, C); which of (H, W, C) and (D, H, W) a
//!   3-D array is follows [`Layout`] (default [`Layout::Auto`]: a last axis of at most 4 is
//!   channels, as in images; a longer one is a spatial axis).
//! - Dtypes: `f4`, `f8`, `u1`, `i1`, `u2`, `i2`, `u4`, `i4`, `u8`, `i8` and `b1`, little- or
//!   big-endian. Other dtypes (complex, strings, objects, `f2`) are refused with their name.
//! - Order: C order only; a Fortran-order array is refused (`np.ascontiguousarray` converts it).
//! - The header's shape, read as a grid by the [`Layout`], is checked against the
//!   [`FieldLimits`] (samples, and samples x channels) and the data's length against the shape
//!   *before* anything is allocated.
//! - NaN and infinite values are refused with the element's flat (C-order) index.
//! - Writing ([`write_npy`]) gives the same shape, dtype and endianness; integer dtypes round
//!   to the nearest value and clamp to the type's range.

use std::io::Write;

use thiserror::Error;

use crate::formats::read::{FieldLimits, FieldTooLarge};

/// Why a `.npy` was not read or written.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum NpyError {
    /// The header is missing, malformed or truncated.
    #[error("invalid .npy header: {0}")]
    Header(String),
    /// The data is shorter (or longer) than the header's shape says.
    #[error(
        "truncated .npy: the shape {shape:?} needs {expected} data bytes, but {actual} follow the header"
    )]
    Truncated {
        shape: Vec<u64>,
        expected: u64,
        actual: u64,
    },
    /// A dtype this reader does not take.
    #[error(
        "unsupported dtype '{0}': use float32, float64, (u)int8, (u)int16, (u)int32, (u)int64 or bool"
    )]
    Dtype(String),
    /// A rank or shape that is not a field.
    #[error("unsupported shape {shape:?}: {reason}")]
    Shape { shape: Vec<u64>, reason: String },
    /// Fortran order.
    #[error(
        "the array is in Fortran order; only C order is read (np.ascontiguousarray converts it)"
    )]
    FortranOrder,
    /// More samples or values than the [`FieldLimits`] allow.
    #[error(transparent)]
    TooLarge(#[from] FieldTooLarge),
    /// NaN or infinity.
    #[error("element {index} (flat C-order index) is not finite ({value})")]
    NonFinite { index: usize, value: String },
    /// Writing failed.
    #[error("cannot write the .npy: {0}")]
    Write(String),
}

/// How a 3-D array's axes are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// (H, W, C) if the last axis has at most [`MAX_AUTO_CHANNELS`] entries, else (D, H, W).
    #[default]
    Auto,
    /// (H, W, C): an image with C channels.
    Hwc,
    /// (D, H, W): a volume with one channel.
    Dhw,
}

/// `auto`, `hwc` or `dhw` (the `layout` option of the field routes and `--layout`).
impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Layout::Auto),
            "hwc" => Ok(Layout::Hwc),
            "dhw" => Ok(Layout::Dhw),
            _ => Err(format!("expected auto, hwc or dhw, got '{s}'")),
        }
    }
}

/// The largest last axis that [`Layout::Auto`] reads as channels.
pub const MAX_AUTO_CHANNELS: u64 = 4;

/// The element types read and written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    F4,
    F8,
    U1,
    I1,
    U2,
    I2,
    U4,
    I4,
    U8,
    I8,
    Bool,
}

impl Dtype {
    fn size(self) -> usize {
        match self {
            Dtype::U1 | Dtype::I1 | Dtype::Bool => 1,
            Dtype::U2 | Dtype::I2 => 2,
            Dtype::F4 | Dtype::U4 | Dtype::I4 => 4,
            Dtype::F8 | Dtype::U8 | Dtype::I8 => 8,
        }
    }

    /// NumPy's name (`float32`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F4 => "float32",
            Dtype::F8 => "float64",
            Dtype::U1 => "uint8",
            Dtype::I1 => "int8",
            Dtype::U2 => "uint16",
            Dtype::I2 => "int16",
            Dtype::U4 => "uint32",
            Dtype::I4 => "int32",
            Dtype::U8 => "uint64",
            Dtype::I8 => "int64",
            Dtype::Bool => "bool",
        }
    }

    fn code(self) -> &'static str {
        match self {
            Dtype::F4 => "f4",
            Dtype::F8 => "f8",
            Dtype::U1 => "u1",
            Dtype::I1 => "i1",
            Dtype::U2 => "u2",
            Dtype::I2 => "i2",
            Dtype::U4 => "u4",
            Dtype::I4 => "i4",
            Dtype::U8 => "u8",
            Dtype::I8 => "i8",
            Dtype::Bool => "b1",
        }
    }

    /// The value range of an integer type (`None` for floats).
    fn range(self) -> Option<(f64, f64)> {
        Some(match self {
            Dtype::F4 | Dtype::F8 => return None,
            Dtype::U1 => (0.0, u8::MAX as f64),
            Dtype::I1 => (i8::MIN as f64, i8::MAX as f64),
            Dtype::U2 => (0.0, u16::MAX as f64),
            Dtype::I2 => (i16::MIN as f64, i16::MAX as f64),
            Dtype::U4 => (0.0, u32::MAX as f64),
            Dtype::I4 => (i32::MIN as f64, i32::MAX as f64),
            Dtype::U8 => (0.0, u64::MAX as f64),
            Dtype::I8 => (i64::MIN as f64, i64::MAX as f64),
            Dtype::Bool => (0.0, 1.0),
        })
    }
}

/// A decoded array: `values` in C order, `shape` as in the file, `grid` as the [`Layout`] reads
/// it.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyField {
    pub shape: Vec<usize>,
    pub grid: GridShape,
    pub dtype: Dtype,
    pub big_endian: bool,
    pub values: Vec<f64>,
}

/// How an array's shape maps onto a grid: spatial axes `[H, W]` or `[D, H, W]` and channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridShape {
    pub spatial: Vec<usize>,
    pub channels: usize,
}

/// The grid an array of `shape` is, by `layout` (module docs).
pub fn grid_shape(shape: &[usize], layout: Layout) -> Result<GridShape, NpyError> {
    let bad = |reason: &str| NpyError::Shape {
        shape: shape.iter().map(|&s| s as u64).collect(),
        reason: reason.to_string(),
    };
    let (spatial, channels) = match (shape, layout) {
        ([h, w], _) => (vec![*h, *w], 1),
        ([h, w, c], Layout::Hwc) => (vec![*h, *w], *c),
        ([d, h, w], Layout::Dhw) => (vec![*d, *h, *w], 1),
        ([a, b, c], Layout::Auto) => {
            if *c as u64 <= MAX_AUTO_CHANNELS {
                (vec![*a, *b], *c)
            } else {
                (vec![*a, *b, *c], 1)
            }
        }
        ([d, h, w, c], _) => (vec![*d, *h, *w], *c),
        _ => {
            return Err(bad(
                "a field is (H, W), (H, W, C), (D, H, W) or (D, H, W, C): rank 2, 3 or 4",
            ));
        }
    };
    if spatial.iter().any(|&s| s < 2) {
        return Err(bad("every spatial axis needs at least 2 samples"));
    }
    if channels == 0 {
        return Err(bad("the channel axis is empty"));
    }
    Ok(GridShape { spatial, channels })
}

fn dtype_of(descr: &npyz::TypeStr) -> Result<(Dtype, bool), NpyError> {
    use npyz::{Endianness, TypeChar};
    let dtype = match (descr.type_char(), descr.size_field()) {
        (TypeChar::Float, 4) => Dtype::F4,
        (TypeChar::Float, 8) => Dtype::F8,
        (TypeChar::Uint, 1) => Dtype::U1,
        (TypeChar::Int, 1) => Dtype::I1,
        (TypeChar::Uint, 2) => Dtype::U2,
        (TypeChar::Int, 2) => Dtype::I2,
        (TypeChar::Uint, 4) => Dtype::U4,
        (TypeChar::Int, 4) => Dtype::I4,
        (TypeChar::Uint, 8) => Dtype::U8,
        (TypeChar::Int, 8) => Dtype::I8,
        (TypeChar::Bool, 1) => Dtype::Bool,
        _ => return Err(NpyError::Dtype(descr.to_string())),
    };
    Ok((dtype, descr.endianness() == Endianness::Big))
}

fn decode(chunk: &[u8], dtype: Dtype, big: bool) -> f64 {
    macro_rules! num {
        ($t:ty) => {{
            let b = chunk.try_into().unwrap_or_default();
            (if big {
                <$t>::from_be_bytes(b)
            } else {
                <$t>::from_le_bytes(b)
            }) as f64
        }};
    }
    match dtype {
        Dtype::F4 => num!(f32),
        Dtype::F8 => num!(f64),
        Dtype::U1 | Dtype::Bool => chunk[0] as f64,
        Dtype::I1 => chunk[0] as i8 as f64,
        Dtype::U2 => num!(u16),
        Dtype::I2 => num!(i16),
        Dtype::U4 => num!(u32),
        Dtype::I4 => num!(i32),
        Dtype::U8 => num!(u64),
        Dtype::I8 => num!(i64),
    }
}

/// Reads a `.npy` as a grid by `layout` (module docs), refusing arrays over `limits` before
/// allocating.
pub fn read_npy(bytes: &[u8], layout: Layout, limits: &FieldLimits) -> Result<NpyField, NpyError> {
    let mut rest = bytes;
    let header = npyz::NpyHeader::from_reader(&mut rest).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            NpyError::Header("the data ends inside the header".to_string())
        } else {
            NpyError::Header(e.to_string())
        }
    })?;
    let npy = npyz::NpyFile::with_header(header, rest);
    let shape64 = npy.shape().to_vec();
    let descr = match npy.dtype() {
        npyz::DType::Plain(t) => t,
        other => return Err(NpyError::Dtype(other.descr())),
    };
    let (dtype, big_endian) = dtype_of(&descr)?;
    if !(2..=4).contains(&shape64.len()) {
        return Err(NpyError::Shape {
            shape: shape64,
            reason: "a field is (H, W), (H, W, C), (D, H, W) or (D, H, W, C): rank 2, 3 or 4"
                .to_string(),
        });
    }
    // The shape as a grid (saturated: a header's sizes may not fit in usize) and its limits.
    let saturated: Vec<usize> = shape64
        .iter()
        .map(|&s| usize::try_from(s).unwrap_or(usize::MAX))
        .collect();
    let grid = grid_shape(&saturated, layout).map_err(|e| match e {
        NpyError::Shape { reason, .. } => NpyError::Shape {
            shape: shape64.clone(),
            reason,
        },
        e => e,
    })?;
    let spatial: Vec<u64> = grid.spatial.iter().map(|&s| s as u64).collect();
    limits.check(&spatial, grid.channels as u64)?;
    let count = shape64.iter().product::<u64>();
    if npy.order() == npyz::Order::Fortran && shape64.iter().filter(|&&s| s > 1).count() > 1 {
        return Err(NpyError::FortranOrder);
    }
    let size = dtype.size();
    let expected = count * size as u64;
    if rest.len() as u64 != expected {
        return Err(NpyError::Truncated {
            shape: shape64,
            expected,
            actual: rest.len() as u64,
        });
    }
    let mut values = Vec::with_capacity(count as usize);
    for (index, chunk) in rest.chunks_exact(size).enumerate() {
        let v = decode(chunk, dtype, big_endian);
        if !v.is_finite() {
            return Err(NpyError::NonFinite {
                index,
                value: format!("{v}"),
            });
        }
        values.push(v);
    }
    Ok(NpyField {
        shape: saturated,
        grid,
        dtype,
        big_endian,
        values,
    })
}

/// Writes `values` (C order) as a `.npy` of `shape` and `dtype`; integer types round and clamp.
pub fn write_npy(
    shape: &[usize],
    dtype: Dtype,
    big_endian: bool,
    values: &[f64],
) -> Result<Vec<u8>, NpyError> {
    let count: usize = shape.iter().product();
    if count != values.len() {
        return Err(NpyError::Write(format!(
            "{} values for shape {shape:?}",
            values.len()
        )));
    }
    let order = if dtype.size() == 1 {
        '|'
    } else if big_endian {
        '>'
    } else {
        '<'
    };
    let type_str: npyz::TypeStr = format!("{order}{}", dtype.code())
        .parse()
        .map_err(|e| NpyError::Write(format!("{e}")))?;
    let shape64: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut out = Vec::with_capacity(values.len() * dtype.size() + 128);
    {
        use npyz::WriterBuilder;
        npyz::WriteOptions::<f64>::new()
            .dtype(npyz::DType::Plain(type_str))
            .shape(&shape64)
            .writer(&mut out)
            .write_header_only()
            .map_err(|e| NpyError::Write(e.to_string()))?;
    }
    let range = dtype.range();
    let mut buffer = Vec::with_capacity(values.len() * dtype.size());
    for &v in values {
        let v = match range {
            Some((lo, hi)) => {
                if v.is_nan() {
                    0.0
                } else {
                    v.round().clamp(lo, hi)
                }
            }
            None => v,
        };
        macro_rules! put {
            ($x:expr) => {{
                let x = $x;
                if big_endian {
                    buffer.extend_from_slice(&x.to_be_bytes())
                } else {
                    buffer.extend_from_slice(&x.to_le_bytes())
                }
            }};
        }
        match dtype {
            Dtype::F4 => put!(v as f32),
            Dtype::F8 => put!(v),
            Dtype::U1 | Dtype::Bool => buffer.push(v as u8),
            Dtype::I1 => buffer.push(v as i8 as u8),
            Dtype::U2 => put!(v as u16),
            Dtype::I2 => put!(v as i16),
            Dtype::U4 => put!(v as u32),
            Dtype::I4 => put!(v as i32),
            Dtype::U8 => put!(v as u64),
            Dtype::I8 => put!(v as i64),
        }
    }
    out.write_all(&buffer)
        .map_err(|e| NpyError::Write(e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::FieldLimit;

    fn limits(most: usize) -> FieldLimits {
        FieldLimits {
            max_samples: most,
            max_values: most,
        }
    }

    fn header(descr: &str, shape: &str, fortran: bool) -> Vec<u8> {
        let dict = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
            if fortran { "True" } else { "False" }
        );
        let mut text = dict.into_bytes();
        while (10 + text.len() + 1) % 64 != 0 {
            text.push(b' ');
        }
        text.push(b'\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(text.len() as u16).to_le_bytes());
        out.extend_from_slice(&text);
        out
    }

    #[test]
    fn round_trips_dtypes_and_endianness() {
        let values: Vec<f64> = (0..24).map(|i| i as f64 * 3.0 - 10.0).collect();
        for dtype in [
            Dtype::F4,
            Dtype::F8,
            Dtype::I1,
            Dtype::I2,
            Dtype::I4,
            Dtype::I8,
        ] {
            for big in [false, true] {
                let bytes = write_npy(&[2, 3, 4], dtype, big, &values).unwrap();
                let back = read_npy(&bytes, Layout::Auto, &limits(100)).unwrap();
                assert_eq!(back.shape, [2, 3, 4]);
                assert_eq!(back.dtype, dtype);
                assert_eq!(back.big_endian, big && dtype.size() > 1);
                assert_eq!(back.values, values, "{dtype:?} big {big}");
            }
        }
        let bytes = write_npy(&[2, 2], Dtype::U1, false, &[-5.0, 1.6, 255.4, 900.0]).unwrap();
        assert_eq!(
            read_npy(&bytes, Layout::Auto, &limits(10)).unwrap().values,
            [0.0, 2.0, 255.0, 255.0]
        );
    }

    #[test]
    fn reads_big_endian_written_by_hand() {
        let mut bytes = header(">u2", "(2, 2)", false);
        for v in [1u16, 2, 300, 65535] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        let f = read_npy(&bytes, Layout::Auto, &limits(10)).unwrap();
        assert_eq!(f.values, [1.0, 2.0, 300.0, 65535.0]);
        assert_eq!(f.dtype, Dtype::U2);
    }

    #[test]
    fn refuses_with_the_culprit() {
        let mut nan = header("<f8", "(2, 2)", false);
        for v in [0.0, 1.0, f64::NAN, 2.0] {
            nan.extend_from_slice(&f64::to_le_bytes(v));
        }
        assert!(matches!(
            read_npy(&nan, Layout::Auto, &limits(10)),
            Err(NpyError::NonFinite { index: 2, .. })
        ));
        let mut complex = header("<c16", "(2, 2)", false);
        complex.extend_from_slice(&[0; 64]);
        assert!(
            matches!(read_npy(&complex, Layout::Auto, &limits(10)), Err(NpyError::Dtype(d)) if d.contains("c16"))
        );
        let mut rank1 = header("<f8", "(4,)", false);
        rank1.extend_from_slice(&[0; 32]);
        assert!(matches!(
            read_npy(&rank1, Layout::Auto, &limits(10)),
            Err(NpyError::Shape { .. })
        ));
        // A huge claimed shape with no data: refused by the limit, nothing allocated.
        let huge = header("<f8", "(100000, 100000, 3)", false);
        match read_npy(&huge, Layout::Auto, &limits(1000)) {
            Err(NpyError::TooLarge(e)) => {
                assert_eq!(e.which, FieldLimit::Samples);
                assert_eq!((e.count, e.limit), (10_000_000_000, 1000));
                assert_eq!(
                    (e.shape.as_slice(), e.channels),
                    ([100_000, 100_000].as_slice(), 3)
                );
            }
            other => panic!("{other:?}"),
        }
        let short = header("<f8", "(2, 2)", false);
        assert!(matches!(
            read_npy(&short, Layout::Auto, &limits(10)),
            Err(NpyError::Truncated { .. })
        ));
        let mut fortran = header("<f8", "(2, 2)", true);
        fortran.extend_from_slice(&[0; 32]);
        assert_eq!(
            read_npy(&fortran, Layout::Auto, &limits(10)),
            Err(NpyError::FortranOrder)
        );
        assert!(matches!(
            read_npy(b"\x93NUM", Layout::Auto, &limits(10)),
            Err(NpyError::Header(_))
        ));
    }

    /// Samples are pixels or voxels; values count the channels too; both from the header alone.
    #[test]
    fn limits_count_samples_and_values_by_the_layout() {
        let (samples, values) = (
            FieldLimits {
                max_samples: 99,
                max_values: 1000,
            },
            FieldLimits {
                max_samples: 100,
                max_values: 399,
            },
        );
        let image = header("<f8", "(10, 10, 4)", false);
        let volume = header("<f8", "(4, 5, 5)", false);
        let which = |bytes: &[u8], layout, l: &FieldLimits| match read_npy(bytes, layout, l) {
            Err(NpyError::TooLarge(e)) => Some((e.which, e.count)),
            Err(NpyError::Truncated { .. }) => None,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            which(&image, Layout::Auto, &samples),
            Some((FieldLimit::Samples, 100))
        );
        assert_eq!(
            which(&image, Layout::Auto, &values),
            Some((FieldLimit::Values, 400))
        );
        // The same 400 elements as a 10 x 10 x 4 volume of one channel: 400 samples.
        assert_eq!(
            which(&image, Layout::Dhw, &values),
            Some((FieldLimit::Samples, 400))
        );
        // Within both limits the header passes and the missing data is what is wrong.
        assert_eq!(which(&volume, Layout::Auto, &values), None);
        let message = read_npy(&image, Layout::Auto, &values)
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("400") && message.contains("max_field_values = 399"),
            "{message}"
        );
    }

    #[test]
    fn layout_rule() {
        let g = |s: &[usize], l| grid_shape(s, l).unwrap();
        assert_eq!(g(&[5, 6], Layout::Auto).spatial, [5, 6]);
        assert_eq!(
            g(&[5, 6, 3], Layout::Auto),
            GridShape {
                spatial: vec![5, 6],
                channels: 3
            }
        );
        assert_eq!(
            g(&[5, 6, 7], Layout::Auto),
            GridShape {
                spatial: vec![5, 6, 7],
                channels: 1
            }
        );
        assert_eq!(g(&[5, 6, 3], Layout::Dhw).spatial, [5, 6, 3]);
        assert_eq!(g(&[5, 6, 7], Layout::Hwc).channels, 7);
        assert_eq!(g(&[2, 5, 6, 2], Layout::Auto).channels, 2);
        assert!(grid_shape(&[1, 6], Layout::Auto).is_err());
    }
}
