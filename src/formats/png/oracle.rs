//! The `png` crate's own decoder and encoder, used directly: the independent reference that
//! the PNG field tests check Beltrami's reader and writer against. One file for both test
//! crates: `formats::png`'s unit tests declare it as a module, and the service's field tests
//! (`tests/service/fields.rs`) include it by path.

use std::io::Cursor;

/// Colour type, bit depth and `tRNS` bytes of a PNG, as the `png` crate reads them.
pub fn header(bytes: &[u8]) -> (png::ColorType, png::BitDepth, Option<Vec<u8>>) {
    let reader = png::Decoder::new(Cursor::new(bytes)).read_info().unwrap();
    let info = reader.info();
    (
        info.color_type,
        info.bit_depth,
        info.trns.as_ref().map(|t| t.to_vec()),
    )
}

/// A `w x h` PNG of the raw sample bytes `data` (rows padded to a byte), written by the `png`
/// crate with the palette and `tRNS` chunk as given.
pub fn encode(
    (w, h): (u32, u32),
    color: png::ColorType,
    depth: png::BitDepth,
    palette: Option<Vec<u8>>,
    trns: Option<Vec<u8>>,
    data: &[u8],
) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = png::Encoder::new(&mut out, w, h);
    e.set_color(color);
    e.set_depth(depth);
    if let Some(p) = palette {
        e.set_palette(p);
    }
    if let Some(t) = trns {
        e.set_trns(t);
    }
    let mut writer = e.write_header().unwrap();
    writer.write_image_data(data).unwrap();
    writer.finish().unwrap();
    out
}
