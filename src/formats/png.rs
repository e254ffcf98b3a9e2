//! PNG images as fields: bytes in, a flat row-major `H x W x C` array of `f64` out, and back
//! in the input's colour type and bit depth.
//!
//! - Colour types and depths are kept: grey (C = 1) at 1, 2, 4, 8 or 16 bits, grey + alpha
//!   (2), RGB (3) and RGBA (4) at 8 or 16 bits. Values are in the sample's own units,
//!   `0..=2^depth - 1` (`0..=15` for 4-bit grey, `0..=65535` for 16 bits); the writer rounds to
//!   the nearest integer and clamps to that range, so a 1-bit image comes back 1-bit, each
//!   pixel 0 or 1 by whether its smoothed value is below one half.
//! - A `tRNS` chunk on grey or RGB (a colour key: pixels of exactly that colour are
//!   transparent) adds no channel: the colour channels are the field, and the chunk is written
//!   back unchanged ([`PngLayout::transparent`]). Pixels that the smoothing moves onto or off
//!   the key colour change transparency accordingly.
//! - A palette image is expanded to RGB (RGBA when it has a `tRNS` chunk, whose per-entry
//!   alphas are a real channel) and written back as 8-bit RGB(A), not re-quantised to a
//!   palette ([`PngLayout::from_palette`]): smoothed colours are rarely in the palette.
//! - Not kept: interlacing (written non-interlaced, same pixels) and ancillary chunks other
//!   than `tRNS` (gamma, colour profile, physical size, text).
//! - The size is read from the `IHDR` header and checked against the [`FieldLimits`] *before*
//!   the decoder allocates anything (a small file claiming a huge image, a decompression bomb,
//!   is refused from its first 33 bytes); a palette image whose `tRNS` makes it RGBA is checked
//!   again with four channels before its pixels are decoded.

use std::io::Cursor;

use thiserror::Error;

use crate::formats::read::{FieldLimits, FieldTooLarge};

/// PNG's 8-byte signature.
const SIGNATURE: [u8; 8] = [137, 80, 78, 71, 13, 10, 26, 10];

/// Why a PNG was not read or written.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PngError {
    /// The bytes do not start with PNG's signature.
    #[error("not a PNG: the data does not start with the PNG signature")]
    NotPng,
    /// The data ends early.
    #[error("truncated PNG: {0}")]
    Truncated(String),
    /// The header declares more pixels or values than the [`FieldLimits`] allow.
    #[error(transparent)]
    TooLarge(#[from] FieldTooLarge),
    /// The data is not a valid PNG (bad chunk, CRC, compressed stream, header field).
    #[error("invalid PNG: {0}")]
    Invalid(String),
    /// Writing: the values do not match the layout.
    #[error("cannot write the PNG: {0}")]
    Write(String),
}

/// What it takes to write an image back as it came.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PngLayout {
    pub height: usize,
    pub width: usize,
    /// Channels of the values: 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    pub channels: usize,
    /// Bits per sample: 1, 2 or 4 (grey only), 8 or 16.
    pub bit_depth: u8,
    /// The `tRNS` colour key of a grey (first entry) or RGB image, in sample units, written
    /// back as it came.
    pub transparent: Option<[u16; 3]>,
    /// The input was a palette image, expanded to 8-bit RGB(A) (module docs); informative.
    pub from_palette: bool,
}

impl PngLayout {
    /// A layout without `tRNS`, not from a palette.
    pub fn new(height: usize, width: usize, channels: usize, bit_depth: u8) -> Self {
        Self {
            height,
            width,
            channels,
            bit_depth,
            transparent: None,
            from_palette: false,
        }
    }

    /// The largest sample value, `2^bit_depth - 1`: 1, 3, 15, 255 or 65535.
    pub fn max_value(&self) -> f64 {
        ((1u32 << self.bit_depth.min(16)) - 1) as f64
    }

    pub fn sample_count(&self) -> usize {
        self.height * self.width * self.channels
    }
}

/// A decoded image: `values` is `height x width x channels`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PngField {
    pub layout: PngLayout,
    pub values: Vec<f64>,
}

/// What the `IHDR` chunk says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PngHeader {
    pub width: u32,
    pub height: u32,
    pub bit_depth: u8,
    /// PNG's colour type code: 0 grey, 2 RGB, 3 palette, 4 grey + alpha, 6 RGBA.
    pub color_type: u8,
}

impl PngHeader {
    /// Channels of the decoded values; a palette counts 3 (4 once a `tRNS` chunk is seen).
    pub fn channels(&self) -> Result<usize, PngError> {
        match self.color_type {
            0 => Ok(1),
            2 | 3 => Ok(3),
            4 => Ok(2),
            6 => Ok(4),
            c => Err(PngError::Invalid(format!("unknown colour type {c}"))),
        }
    }
}

/// The `IHDR` chunk, checking the signature and the length on the way.
pub fn png_header(bytes: &[u8]) -> Result<PngHeader, PngError> {
    let head = bytes.len().min(8);
    if bytes[..head] != SIGNATURE[..head] {
        return Err(PngError::NotPng);
    }
    if bytes.len() < 33 {
        return Err(PngError::Truncated(format!(
            "{} bytes, but the signature and IHDR chunk alone take 33",
            bytes.len()
        )));
    }
    if &bytes[12..16] != b"IHDR" {
        return Err(PngError::Invalid("the first chunk is not IHDR".to_string()));
    }
    let be =
        |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let (width, height) = (be(16), be(20));
    if width == 0 || height == 0 {
        return Err(PngError::Invalid(format!(
            "the header gives a size of {width} x {height}"
        )));
    }
    Ok(PngHeader {
        width,
        height,
        bit_depth: bytes[24],
        color_type: bytes[25],
    })
}

fn decoding_error(e: png::DecodingError) -> PngError {
    match e {
        png::DecodingError::IoError(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            PngError::Truncated("the data ends before the image does".to_string())
        }
        png::DecodingError::LimitsExceeded => {
            PngError::Invalid("the decoder's memory limit was exceeded".to_string())
        }
        e => {
            let message = e.to_string();
            if message.contains("EOF") || message.contains("end of") {
                PngError::Truncated(message)
            } else {
                PngError::Invalid(message)
            }
        }
    }
}

/// Sample `i` of a row packed at `depth` bits (1, 2, 4, 8 or 16; big-endian, most significant
/// bits first).
#[inline]
fn sample(row: &[u8], i: usize, depth: u8) -> u16 {
    match depth {
        16 => u16::from_be_bytes([row[2 * i], row[2 * i + 1]]),
        8 => u16::from(row[i]),
        d => {
            let bit = i * usize::from(d);
            let shift = 8 - usize::from(d) - bit % 8;
            u16::from((row[bit / 8] >> shift) & ((1u8 << d) - 1))
        }
    }
}

/// Decodes a PNG (module docs), refusing images over `limits` before decoding.
pub fn read_png(bytes: &[u8], limits: &FieldLimits) -> Result<PngField, PngError> {
    let header = png_header(bytes)?;
    let shape = [u64::from(header.height), u64::from(header.width)];
    limits.check(&shape, header.channels()? as u64)?;
    let pixels = shape[0] * shape[1];
    // The decoder's own allocation limit: the raw image (at most 8 bytes a pixel) plus room for
    // ancillary chunks.
    let decoder_limits = png::Limits {
        bytes: (pixels as usize).saturating_mul(8).saturating_add(16 << 20),
    };
    let mut decoder = png::Decoder::new_with_limits(Cursor::new(bytes), decoder_limits);
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(decoding_error)?;
    let info = reader.info();
    let (color, depth) = (info.color_type, info.bit_depth as u8);
    let trns = info.trns.as_ref().map(|t| t.to_vec());
    let palette = info.palette.as_ref().map(|p| p.to_vec());
    // The decoder keeps a colour key's low bytes only below 16 bits.
    let key = |count: usize| -> Result<Option<[u16; 3]>, PngError> {
        let Some(t) = &trns else { return Ok(None) };
        let width = if depth == 16 { 2 } else { 1 };
        if t.len() != width * count {
            return Err(PngError::Invalid(format!(
                "a tRNS chunk of {} bytes for {count} channel(s)",
                t.len()
            )));
        }
        let mut k = [0u16; 3];
        for (c, bytes) in t.chunks_exact(width).enumerate() {
            k[c] = bytes.iter().fold(0, |v, &b| v << 8 | u16::from(b));
        }
        Ok(Some(k))
    };
    let (channels, transparent) = match color {
        png::ColorType::Grayscale => (1, key(1)?),
        png::ColorType::Rgb => (3, key(3)?),
        png::ColorType::GrayscaleAlpha => (2, None),
        png::ColorType::Rgba => (4, None),
        png::ColorType::Indexed => {
            // The decoder accepts a palette image without PLTE; its rows hold indices, not
            // RGB samples, so there is nothing to expand them with.
            if palette.is_none() {
                return Err(PngError::Invalid(
                    "a palette image (colour type 3) without a PLTE chunk: \
                     the palette is missing"
                        .to_string(),
                ));
            }
            let channels = if trns.is_some() { 4 } else { 3 };
            limits.check(&shape, channels as u64)?;
            (channels, None)
        }
    };
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| PngError::Invalid("the image is too large to decode".to_string()))?;
    let mut buffer = vec![0u8; size];
    let frame = reader.next_frame(&mut buffer).map_err(decoding_error)?;
    let (height, width) = (frame.height as usize, frame.width as usize);
    let line = frame.line_size;
    let mut values = Vec::with_capacity(height * width * channels);
    for y in 0..height {
        let row = &buffer[y * line..(y + 1) * line];
        if let Some(palette) = &palette {
            let alphas = trns.as_deref().unwrap_or(&[]);
            for x in 0..width {
                let index = usize::from(sample(row, x, depth));
                let rgb = palette.get(3 * index..3 * index + 3).ok_or_else(|| {
                    PngError::Invalid(format!(
                        "palette index {index} of a {}-entry palette",
                        palette.len() / 3
                    ))
                })?;
                values.extend(rgb.iter().map(|&c| f64::from(c)));
                if channels == 4 {
                    values.push(f64::from(alphas.get(index).copied().unwrap_or(255)));
                }
            }
        } else {
            values.extend((0..width * channels).map(|i| f64::from(sample(row, i, depth))));
        }
    }
    let layout = PngLayout {
        height,
        width,
        channels,
        bit_depth: if palette.is_some() { 8 } else { depth },
        transparent,
        from_palette: palette.is_some(),
    };
    Ok(PngField { layout, values })
}

/// Encodes `values` (`height x width x channels`, row-major) as a PNG of `layout`; each value is
/// rounded and clamped to `0..=max_value` (NaN becomes 0).
pub fn write_png(layout: &PngLayout, values: &[f64]) -> Result<Vec<u8>, PngError> {
    if values.len() != layout.sample_count() {
        return Err(PngError::Write(format!(
            "{} values for a {} x {} x {} image",
            values.len(),
            layout.height,
            layout.width,
            layout.channels
        )));
    }
    let color = match layout.channels {
        1 => png::ColorType::Grayscale,
        2 => png::ColorType::GrayscaleAlpha,
        3 => png::ColorType::Rgb,
        4 => png::ColorType::Rgba,
        c => return Err(PngError::Write(format!("{c} channels (1 to 4 allowed)"))),
    };
    let depth = match (layout.bit_depth, layout.channels) {
        (1, 1) => png::BitDepth::One,
        (2, 1) => png::BitDepth::Two,
        (4, 1) => png::BitDepth::Four,
        (8, _) => png::BitDepth::Eight,
        (16, _) => png::BitDepth::Sixteen,
        (d, c) => {
            return Err(PngError::Write(format!(
                "bit depth {d} with {c} channels (1, 2 and 4 bits are grey only)"
            )));
        }
    };
    let trns: Option<Vec<u8>> = match (layout.transparent, layout.channels) {
        (None, _) => None,
        (Some(k), c @ (1 | 3)) => Some(k[..c].iter().flat_map(|v| v.to_be_bytes()).collect()),
        (Some(_), c) => {
            return Err(PngError::Write(format!(
                "a tRNS colour key with {c} channels (grey or RGB only)"
            )));
        }
    };
    let (width, height) = match (u32::try_from(layout.width), u32::try_from(layout.height)) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => {
            return Err(PngError::Write(format!(
                "size {} x {}",
                layout.width, layout.height
            )));
        }
    };
    let max = layout.max_value();
    let quantise = |v: f64| {
        if v.is_nan() {
            0
        } else {
            v.round().clamp(0.0, max) as u16
        }
    };
    let data: Vec<u8> = match layout.bit_depth {
        16 => values
            .iter()
            .flat_map(|&v| quantise(v).to_be_bytes())
            .collect(),
        8 => values.iter().map(|&v| quantise(v) as u8).collect(),
        d => {
            // Grey below 8 bits: each row packed most significant bits first, padded to a byte.
            let per_byte = 8 / usize::from(d);
            values
                .chunks_exact(layout.width)
                .flat_map(|row| {
                    row.chunks(per_byte).map(|group| {
                        group.iter().enumerate().fold(0u8, |byte, (k, &v)| {
                            byte | ((quantise(v) as u8) << (8 - usize::from(d) * (k + 1)))
                        })
                    })
                })
                .collect()
        }
    };
    let mut out = Vec::with_capacity(data.len() / 2 + 1024);
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    if let Some(trns) = trns {
        encoder.set_trns(trns);
    }
    let write_error = |e: png::EncodingError| PngError::Write(e.to_string());
    let mut writer = encoder.write_header().map_err(write_error)?;
    writer.write_image_data(&data).map_err(write_error)?;
    writer.finish().map_err(write_error)?;
    Ok(out)
}

#[cfg(test)]
mod oracle;

#[cfg(test)]
mod tests {
    use super::oracle;
    use super::*;
    use crate::formats::FieldLimit;

    fn layout(h: usize, w: usize, c: usize, d: u8) -> PngLayout {
        PngLayout::new(h, w, c, d)
    }

    fn limits(most: usize) -> FieldLimits {
        FieldLimits {
            max_samples: most,
            max_values: most,
        }
    }

    #[test]
    fn round_trips_every_colour_type_and_depth() {
        let mut layouts = vec![layout(3, 5, 1, 1), layout(3, 5, 1, 2), layout(3, 5, 1, 4)];
        for channels in 1..=4 {
            for depth in [8u8, 16] {
                layouts.push(layout(3, 5, channels, depth));
            }
        }
        for (c, d, key) in [(1, 8, [7, 0, 0]), (1, 4, [3, 0, 0]), (3, 16, [1, 2, 600])] {
            layouts.push(PngLayout {
                transparent: Some(key),
                ..layout(3, 5, c, d)
            });
        }
        for l in layouts {
            let max = l.max_value() as usize;
            let values: Vec<f64> = (0..l.sample_count())
                .map(|i| ((i * 37 + 11) % (max + 1)) as f64)
                .collect();
            let bytes = write_png(&l, &values).unwrap();
            let back = read_png(&bytes, &limits(100)).unwrap();
            assert_eq!(back.layout, l);
            assert_eq!(back.values, values, "{l:?}");
        }
    }

    /// Files from an independent encoder keep their colour type, bit depth and `tRNS` chunk
    /// through a read and a write; a palette comes back as RGB(A).
    #[test]
    fn foreign_files_come_back_in_their_colour_type_and_depth() {
        use png::{BitDepth as B, ColorType as C};
        // 4-bit grey, 3 x 2: samples 0, 5, 15 / 9, 1, 14 (rows padded to a byte).
        let grey4 = oracle::encode(
            (3, 2),
            C::Grayscale,
            B::Four,
            None,
            None,
            &[0x05, 0xF0, 0x91, 0xE0],
        );
        // 8-bit grey with the colour key 200.
        let grey_key = oracle::encode(
            (2, 2),
            C::Grayscale,
            B::Eight,
            None,
            Some(vec![0, 200]),
            &[200, 10, 20, 200],
        );
        // 8-bit RGB with a colour key.
        let rgb_key = oracle::encode(
            (2, 1),
            C::Rgb,
            B::Eight,
            None,
            Some(vec![0, 1, 0, 2, 0, 3]),
            &[1, 2, 3, 50, 60, 70],
        );
        // 2-bit palette of three colours, the second half transparent.
        let palette = vec![255, 0, 0, 0, 255, 0, 0, 0, 255];
        let indexed = |trns| {
            oracle::encode(
                (4, 1),
                C::Indexed,
                B::Two,
                Some(palette.clone()),
                trns,
                &[0x24],
            )
        };
        let cases = [
            (
                grey4,
                1,
                4,
                None,
                vec![0.0, 5.0, 15.0, 9.0, 1.0, 14.0],
                C::Grayscale,
                B::Four,
            ),
            (
                grey_key,
                1,
                8,
                Some([200, 0, 0]),
                vec![200.0, 10.0, 20.0, 200.0],
                C::Grayscale,
                B::Eight,
            ),
            (
                rgb_key,
                3,
                8,
                Some([1, 2, 3]),
                vec![1.0, 2.0, 3.0, 50.0, 60.0, 70.0],
                C::Rgb,
                B::Eight,
            ),
            (
                indexed(None),
                3,
                8,
                None,
                // Indices 0, 2, 1, 0.
                vec![
                    255.0, 0.0, 0.0, 0.0, 0.0, 255.0, 0.0, 255.0, 0.0, 255.0, 0.0, 0.0,
                ],
                C::Rgb,
                B::Eight,
            ),
            (
                indexed(Some(vec![255, 128])),
                4,
                8,
                None,
                vec![
                    255.0, 0.0, 0.0, 255.0, 0.0, 0.0, 255.0, 255.0, 0.0, 255.0, 0.0, 128.0, 255.0,
                    0.0, 0.0, 255.0,
                ],
                C::Rgba,
                B::Eight,
            ),
        ];
        for (bytes, channels, depth, key, values, color, bit_depth) in cases {
            let field = read_png(&bytes, &limits(100)).unwrap();
            assert_eq!(field.layout.channels, channels, "{color:?}");
            assert_eq!(field.layout.bit_depth, depth, "{color:?}");
            assert_eq!(field.layout.transparent, key, "{color:?}");
            assert_eq!(field.values, values, "{color:?}");
            let out = write_png(&field.layout, &field.values).unwrap();
            let (c, d, t) = oracle::header(&out);
            assert_eq!((c, d), (color, bit_depth));
            let (_, _, t_in) = oracle::header(&bytes);
            if field.layout.from_palette {
                assert_eq!(t, None);
            } else {
                assert_eq!(t, t_in, "the tRNS chunk as it came");
            }
            assert_eq!(read_png(&out, &limits(100)).unwrap().values, values);
        }
    }

    #[test]
    fn writer_rounds_and_clamps() {
        let l = layout(1, 4, 1, 8);
        let bytes = write_png(&l, &[-3.0, 1.4, 1.6, 300.0]).unwrap();
        assert_eq!(
            read_png(&bytes, &limits(10)).unwrap().values,
            [0.0, 1.0, 2.0, 255.0]
        );
        let l = layout(1, 5, 1, 2);
        let bytes = write_png(&l, &[-1.0, 0.4, 0.6, 2.5, 7.0]).unwrap();
        assert_eq!(
            read_png(&bytes, &limits(10)).unwrap().values,
            [0.0, 0.0, 1.0, 3.0, 3.0]
        );
        let l = layout(1, 3, 1, 1);
        let bytes = write_png(&l, &[0.49, 0.51, f64::NAN]).unwrap();
        assert_eq!(
            read_png(&bytes, &limits(10)).unwrap().values,
            [0.0, 1.0, 0.0]
        );
        assert!(matches!(
            write_png(&layout(1, 2, 3, 4), &[0.0; 6]),
            Err(PngError::Write(_))
        ));
    }

    #[test]
    fn refuses_oversized_headers_before_decoding() {
        let l = layout(2, 2, 1, 8);
        let mut bytes = write_png(&l, &[0.0; 4]).unwrap();
        // Claim 100000 x 100000 in IHDR (the CRC is now wrong: the size check comes first).
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        bytes.truncate(40);
        match read_png(&bytes, &limits(1_000_000)) {
            Err(PngError::TooLarge(e)) => {
                assert_eq!(e.which, FieldLimit::Samples);
                assert_eq!(e.count, 10_000_000_000);
                assert_eq!(e.limit, 1_000_000);
                assert_eq!(e.shape, [100_000, 100_000]);
            }
            other => panic!("{other:?}"),
        }
        // Values count the channels: 4 x 4 RGB is 16 pixels but 48 values.
        let rgb = write_png(&layout(4, 4, 3, 8), &[0.0; 48]).unwrap();
        let tight = FieldLimits {
            max_samples: 16,
            max_values: 47,
        };
        match read_png(&rgb, &tight) {
            Err(PngError::TooLarge(e)) => assert_eq!((e.which, e.count), (FieldLimit::Values, 48)),
            other => panic!("{other:?}"),
        }
        // A palette with tRNS is RGBA: checked again with four channels.
        let palette = oracle::encode(
            (2, 2),
            png::ColorType::Indexed,
            png::BitDepth::Eight,
            Some(vec![0, 0, 0]),
            Some(vec![7]),
            &[0; 4],
        );
        let three = FieldLimits {
            max_samples: 4,
            max_values: 12,
        };
        match read_png(&palette, &three) {
            Err(PngError::TooLarge(e)) => assert_eq!((e.which, e.count), (FieldLimit::Values, 16)),
            other => panic!("{other:?}"),
        }
    }

    /// A palette image without PLTE (colour type 3, 4 x 4, 8 bits) is refused, not indexed
    /// out of bounds; indices beyond the palette name the index.
    #[test]
    fn refuses_a_missing_palette_and_indices_beyond_it() {
        let no_plte: Vec<u8> = [
            "89504e470d0a1a0a0000000d49484452000000040000000408030000009e2f6e4c",
            "0000000b49444154789c6360c00400001400017dfe1eee0000000049454e44ae426082",
        ]
        .concat()
        .as_bytes()
        .chunks(2)
        .map(|h| u8::from_str_radix(std::str::from_utf8(h).unwrap(), 16).unwrap())
        .collect();
        match read_png(&no_plte, &limits(100)) {
            Err(PngError::Invalid(m)) => assert!(m.contains("PLTE"), "{m}"),
            other => panic!("{other:?}"),
        }
        // Two palette entries, indices 0, 1, 2, 255.
        let beyond = oracle::encode(
            (4, 1),
            png::ColorType::Indexed,
            png::BitDepth::Eight,
            Some(vec![1, 2, 3, 4, 5, 6]),
            None,
            &[0, 1, 2, 255],
        );
        match read_png(&beyond, &limits(100)) {
            Err(PngError::Invalid(m)) => {
                assert!(m.contains("palette index 2 of a 2-entry palette"), "{m}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn names_truncated_and_foreign_data() {
        let l = layout(8, 8, 3, 8);
        let values: Vec<f64> = (0..l.sample_count()).map(|i| (i % 251) as f64).collect();
        let bytes = write_png(&l, &values).unwrap();
        assert!(matches!(
            read_png(&bytes[..bytes.len() / 2], &limits(1000)),
            Err(PngError::Truncated(_))
        ));
        assert!(matches!(
            read_png(&bytes[..20], &limits(1000)),
            Err(PngError::Truncated(_))
        ));
        assert_eq!(
            read_png(b"GIF89a....", &limits(1000)),
            Err(PngError::NotPng)
        );
        assert!(matches!(
            read_png(&bytes[..4], &limits(1000)),
            Err(PngError::Truncated(_))
        ));
    }
}
