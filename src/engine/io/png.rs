//! PNG images as fields: bytes in, a flat row-major `H x W x C` array of `f64` out, and back.
//!
//! - Colour types: grey (C = 1), grey + alpha (2), RGB (3), RGBA (4); 8 and 16 bit. A palette
//!   image is expanded to RGB (RGBA with a `tRNS` chunk), grey below 8 bits to 8 bits, and a
//!   `tRNS` chunk on grey or RGB adds an alpha channel; the layout ([`PngLayout`]) records what
//!   was decoded, so a written image has that size, channel count and bit depth.
//! - Values are in the sample's own units: `0..=255` (8 bit) or `0..=65535` (16 bit). The writer
//!   rounds to the nearest integer and clamps to that range.
//! - The size is read from the `IHDR` header and checked against `max_pixels` *before* the
//!   decoder allocates anything (a small file claiming a huge image, a decompression bomb, is
//!   refused from its first 33 bytes).

use std::io::Cursor;

use thiserror::Error;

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
    /// The header claims more pixels than allowed.
    #[error(
        "the PNG is {width} x {height} = {pixels} pixels, more than the limit of {limit} pixels"
    )]
    TooLarge {
        width: u64,
        height: u64,
        pixels: u64,
        limit: usize,
    },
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
    /// 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    pub channels: usize,
    /// 8 or 16.
    pub bit_depth: u8,
}

impl PngLayout {
    /// The largest sample value: 255 or 65535.
    pub fn max_value(&self) -> f64 {
        if self.bit_depth == 16 { 65535.0 } else { 255.0 }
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

/// The image size from the `IHDR` chunk, checking the signature and the length on the way.
pub fn png_dimensions(bytes: &[u8]) -> Result<(u32, u32), PngError> {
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
    Ok((width, height))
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

/// Decodes a PNG (module docs), refusing images over `max_pixels` before decoding.
pub fn read_png(bytes: &[u8], max_pixels: usize) -> Result<PngField, PngError> {
    let (width, height) = png_dimensions(bytes)?;
    let pixels = u64::from(width) * u64::from(height);
    if pixels > max_pixels as u64 {
        return Err(PngError::TooLarge {
            width: width.into(),
            height: height.into(),
            pixels,
            limit: max_pixels,
        });
    }
    // The decoder's own allocation limit: the decoded image (at most 8 bytes a pixel) plus room
    // for ancillary chunks.
    let limits = png::Limits {
        bytes: (pixels as usize).saturating_mul(8).saturating_add(16 << 20),
    };
    let mut decoder = png::Decoder::new_with_limits(Cursor::new(bytes), limits);
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(decoding_error)?;
    let (color, depth) = reader.output_color_type();
    let channels = color.samples();
    let bit_depth = match depth {
        png::BitDepth::Sixteen => 16,
        png::BitDepth::Eight => 8,
        other => {
            return Err(PngError::Invalid(format!(
                "unexpected decoded bit depth {other:?}"
            )));
        }
    };
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| PngError::Invalid("the image is too large to decode".to_string()))?;
    let mut buffer = vec![0u8; size];
    let info = reader.next_frame(&mut buffer).map_err(decoding_error)?;
    let layout = PngLayout {
        height: info.height as usize,
        width: info.width as usize,
        channels,
        bit_depth,
    };
    let line = info.line_size;
    let row_samples = layout.width * channels;
    let mut values = Vec::with_capacity(layout.sample_count());
    for y in 0..layout.height {
        let row = &buffer[y * line..y * line + line];
        if bit_depth == 16 {
            values.extend(
                row.chunks_exact(2)
                    .take(row_samples)
                    .map(|b| f64::from(u16::from_be_bytes([b[0], b[1]]))),
            );
        } else {
            values.extend(row[..row_samples].iter().map(|&b| f64::from(b)));
        }
    }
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
            0.0
        } else {
            v.round().clamp(0.0, max)
        }
    };
    let data: Vec<u8> = if layout.bit_depth == 16 {
        values
            .iter()
            .flat_map(|&v| (quantise(v) as u16).to_be_bytes())
            .collect()
    } else {
        values.iter().map(|&v| quantise(v) as u8).collect()
    };
    let mut out = Vec::with_capacity(data.len() / 2 + 1024);
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(color);
    encoder.set_depth(if layout.bit_depth == 16 {
        png::BitDepth::Sixteen
    } else {
        png::BitDepth::Eight
    });
    let write_error = |e: png::EncodingError| PngError::Write(e.to_string());
    let mut writer = encoder.write_header().map_err(write_error)?;
    writer.write_image_data(&data).map_err(write_error)?;
    writer.finish().map_err(write_error)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(h: usize, w: usize, c: usize, d: u8) -> PngLayout {
        PngLayout {
            height: h,
            width: w,
            channels: c,
            bit_depth: d,
        }
    }

    #[test]
    fn round_trips_every_channel_count_and_depth() {
        for channels in 1..=4 {
            for depth in [8u8, 16] {
                let l = layout(3, 5, channels, depth);
                let values: Vec<f64> = (0..l.sample_count())
                    .map(|i| (i * 37 % 256) as f64 * if depth == 16 { 200.0 } else { 1.0 })
                    .collect();
                let bytes = write_png(&l, &values).unwrap();
                let back = read_png(&bytes, 100).unwrap();
                assert_eq!(back.layout, l);
                assert_eq!(back.values, values);
            }
        }
    }

    #[test]
    fn writer_rounds_and_clamps() {
        let l = layout(1, 4, 1, 8);
        let bytes = write_png(&l, &[-3.0, 1.4, 1.6, 300.0]).unwrap();
        assert_eq!(read_png(&bytes, 10).unwrap().values, [0.0, 1.0, 2.0, 255.0]);
    }

    #[test]
    fn refuses_oversized_headers_before_decoding() {
        let l = layout(2, 2, 1, 8);
        let mut bytes = write_png(&l, &[0.0; 4]).unwrap();
        // Claim 100000 x 100000 in IHDR (the CRC is now wrong: the size check comes first).
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        bytes.truncate(40);
        match read_png(&bytes, 1_000_000) {
            Err(PngError::TooLarge { pixels, limit, .. }) => {
                assert_eq!(pixels, 10_000_000_000);
                assert_eq!(limit, 1_000_000);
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
            read_png(&bytes[..bytes.len() / 2], 100),
            Err(PngError::Truncated(_))
        ));
        assert!(matches!(
            read_png(&bytes[..20], 100),
            Err(PngError::Truncated(_))
        ));
        assert_eq!(read_png(b"GIF89a....", 100), Err(PngError::NotPng));
        assert!(matches!(
            read_png(&bytes[..4], 100),
            Err(PngError::Truncated(_))
        ));
    }
}
