//! The glTF container: GLB chunks or a bare JSON document, `data:` URIs and uploaded resources.
//!
//! Shared by the reader ([`super::read_gltf`]) and the glTF writer in `formats::gltf`, so that
//! both resolve buffers and images the same way. Nothing here opens a file or a URL: a URI that
//! is not a `data:` URI is looked up with the caller's `resources` function and nothing else.

use std::borrow::Cow;

use base64::Engine as _;

use crate::formats::{Location, MeshFormat, ReadError, ReadErrorKind};

/// The two parts of a glTF asset: the JSON document and, for GLB, the binary chunk.
#[derive(Debug, Clone, Copy)]
pub struct Container<'a> {
    /// [`MeshFormat::Glb`] or [`MeshFormat::Gltf`].
    pub format: MeshFormat,
    /// The JSON document (for `.gltf` input, the whole input less a UTF-8 byte order mark).
    pub json: &'a [u8],
    /// The GLB `BIN` chunk, which buffer 0 refers to when it has no `uri`.
    pub bin: Option<&'a [u8]>,
}

/// An error of `format` with no location.
pub(crate) fn error(
    format: MeshFormat,
    kind: ReadErrorKind,
    message: impl Into<String>,
) -> ReadError {
    ReadError {
        format,
        kind,
        location: None,
        message: message.into(),
    }
}

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

fn u32_at(bytes: &[u8], offset: usize) -> u32 {
    u32::from_le_bytes(bytes[offset..offset + 4].try_into().expect("4 bytes"))
}

/// Splits GLB input into its JSON and BIN chunks, or takes the input as a `.gltf` JSON document.
///
/// GLB: the header must say version 2 and a length no larger than the input (bytes past that
/// length are ignored); the first chunk must be `JSON`; the first `BIN` chunk after it is kept;
/// chunks of other types are skipped, as the specification asks. Chunk lengths that are not
/// multiples of 4 are tolerated.
pub fn split_container(bytes: &[u8]) -> Result<Container<'_>, ReadError> {
    if !bytes.starts_with(GLB_MAGIC) {
        let json = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        let first = json.iter().find(|b| !b.is_ascii_whitespace());
        if first != Some(&b'{') {
            let message = if bytes.is_empty() {
                "the input is empty"
            } else {
                "the input is neither GLB (no 'glTF' magic) nor a glTF JSON document (no '{')"
            };
            return Err(error(MeshFormat::Gltf, ReadErrorKind::Syntax, message));
        }
        return Ok(Container {
            format: MeshFormat::Gltf,
            json,
            bin: None,
        });
    }
    let glb = |offset: usize, message: String| ReadError {
        format: MeshFormat::Glb,
        kind: ReadErrorKind::Syntax,
        location: Some(Location::Offset(offset as u64)),
        message,
    };
    if bytes.len() < 12 {
        return Err(glb(
            0,
            format!(
                "the GLB header needs 12 bytes, the input has {}",
                bytes.len()
            ),
        ));
    }
    let version = u32_at(bytes, 4);
    if version != 2 {
        return Err(ReadError {
            format: MeshFormat::Glb,
            kind: ReadErrorKind::Unsupported,
            location: Some(Location::Offset(4)),
            message: format!("GLB version {version} is not supported (only glTF 2.0)"),
        });
    }
    let length = u32_at(bytes, 8) as usize;
    if length > bytes.len() {
        return Err(glb(
            8,
            format!(
                "the GLB header says {length} bytes but the input has only {}",
                bytes.len()
            ),
        ));
    }
    let bytes = &bytes[..length];
    let mut offset = 12;
    let mut json = None;
    let mut bin = None;
    while offset < length {
        if offset + 8 > length {
            if json.is_some() {
                break; // a few stray bytes after the last chunk
            }
            return Err(glb(offset, "truncated GLB chunk header".into()));
        }
        let chunk_length = u32_at(bytes, offset) as usize;
        let chunk_type = u32_at(bytes, offset + 4);
        let start = offset + 8;
        let Some(end) = start.checked_add(chunk_length).filter(|&e| e <= length) else {
            return Err(glb(
                offset,
                format!(
                    "GLB chunk of {chunk_length} bytes runs past the end of the file ({} bytes left)",
                    length - start
                ),
            ));
        };
        let data = &bytes[start..end];
        match (json.is_some(), chunk_type) {
            (false, CHUNK_JSON) => json = Some(data),
            (false, _) => {
                return Err(glb(
                    offset,
                    "the first GLB chunk is not a JSON chunk".into(),
                ));
            }
            (true, CHUNK_BIN) if bin.is_none() => bin = Some(data),
            _ => {} // unknown chunk types (and repeated BIN chunks) are ignored
        }
        offset = (end + 3) & !3;
    }
    let Some(json) = json else {
        return Err(glb(12, "the GLB file has no JSON chunk".into()));
    };
    Ok(Container {
        format: MeshFormat::Glb,
        json,
        bin,
    })
}

/// Percent-decodes a URI reference (`my%20mesh.bin` -> `my mesh.bin`); `None` if it has an
/// invalid escape.
pub fn percent_decode(uri: &str) -> Option<Vec<u8>> {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes.get(i + 1..i + 3)?;
            let hex = std::str::from_utf8(hex).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(out)
}

/// A decoded `data:` URI: its media type (if it names one) and its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct DataUri {
    pub mime_type: Option<String>,
    pub data: Vec<u8>,
}

/// Decodes `data:[<media type>][;base64],<data>`: `None` if `uri` is not a `data:` URI,
/// `Some(Err(why))` if it is a malformed one. Base64 padding is optional; URIs without
/// `;base64` are percent-decoded.
pub fn decode_data_uri(uri: &str) -> Option<Result<DataUri, String>> {
    let rest = uri
        .get(..5)
        .filter(|s| s.eq_ignore_ascii_case("data:"))
        .map(|_| &uri[5..])?;
    let Some((header, payload)) = rest.split_once(',') else {
        return Some(Err("the data URI has no ','".into()));
    };
    let (media, base64) = match header.strip_suffix(";base64") {
        Some(media) => (media, true),
        None => (header, false),
    };
    let mime_type = media
        .split(';')
        .next()
        .filter(|m| !m.is_empty())
        .map(str::to_string);
    let data = if base64 {
        let payload: Cow<str> = if payload.bytes().any(|b| b.is_ascii_whitespace()) {
            Cow::Owned(
                payload
                    .chars()
                    .filter(|c| !c.is_ascii_whitespace())
                    .collect(),
            )
        } else {
            Cow::Borrowed(payload)
        };
        match base64::engine::general_purpose::STANDARD_PAD_INDIFFERENT.decode(payload.as_bytes()) {
            Ok(data) => data,
            Err(e) => return Some(Err(format!("invalid base64 in the data URI: {e}"))),
        }
    } else {
        match percent_decode(payload) {
            Some(data) => data,
            None => return Some(Err("invalid %-escape in the data URI".into())),
        }
    };
    Some(Ok(DataUri { mime_type, data }))
}

/// Asks `resources` for `uri`, then (if that fails and the URI has `%`-escapes) for its
/// percent-decoded form, so that a part uploaded as `my mesh.bin` satisfies `my%20mesh.bin`.
pub fn lookup_resource(uri: &str, resources: &dyn Fn(&str) -> Option<Vec<u8>>) -> Option<Vec<u8>> {
    resources(uri).or_else(|| {
        let decoded = String::from_utf8(percent_decode(uri)?).ok()?;
        (decoded != uri).then(|| resources(&decoded)).flatten()
    })
}

/// The bytes of buffer `index` (at least `byte_length` of them, exactly that many returned):
/// the GLB `BIN` chunk for buffer 0 without a `uri` in a GLB file, a decoded `data:` URI, or
/// what `resources` returns for any other URI. `Ok(None)` means the buffer has no data at all
/// (no `uri` and not the GLB buffer), as `EXT_meshopt_compression` fallback buffers may.
pub fn load_buffer<'a>(
    container: &Container<'a>,
    index: usize,
    uri: Option<&str>,
    byte_length: u64,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<Option<Cow<'a, [u8]>>, ReadError> {
    let format = container.format;
    let data: Cow<'a, [u8]> = match uri {
        None => match (index, container.bin) {
            (0, Some(bin)) => Cow::Borrowed(bin),
            (0, None) if format == MeshFormat::Glb => {
                return Err(error(
                    format,
                    ReadErrorKind::Syntax,
                    "buffer 0 has no uri and the GLB file has no BIN chunk",
                ));
            }
            _ => return Ok(None),
        },
        Some(uri) => match decode_data_uri(uri) {
            Some(Ok(d)) => Cow::Owned(d.data),
            Some(Err(why)) => {
                return Err(error(
                    format,
                    ReadErrorKind::Syntax,
                    format!("buffer {index}: {why}"),
                ));
            }
            None => match lookup_resource(uri, resources) {
                Some(data) => Cow::Owned(data),
                None => {
                    return Err(error(
                        format,
                        ReadErrorKind::Syntax,
                        format!("buffer {index} refers to '{uri}', which was not uploaded"),
                    ));
                }
            },
        },
    };
    if (data.len() as u64) < byte_length {
        return Err(error(
            format,
            ReadErrorKind::Syntax,
            format!(
                "buffer {index} declares byteLength {byte_length} but its data has only {} bytes",
                data.len()
            ),
        ));
    }
    let n = byte_length as usize;
    Ok(Some(match data {
        Cow::Borrowed(b) => Cow::Borrowed(&b[..n]),
        Cow::Owned(mut v) => {
            v.truncate(n);
            Cow::Owned(v)
        }
    }))
}

/// The media type of an image from its first bytes (PNG, JPEG, WebP, KTX2, DDS), if recognised.
pub fn sniff_image_mime_type(bytes: &[u8]) -> Option<&'static str> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some("image/png")
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some("image/jpeg")
    } else if bytes.len() >= 12 && &bytes[..4] == b"RIFF" && &bytes[8..12] == b"WEBP" {
        Some("image/webp")
    } else if bytes.starts_with(b"\xABKTX 20\xBB\r\n\x1a\n") {
        Some("image/ktx2")
    } else if bytes.starts_with(b"DDS ") {
        Some("image/vnd-ms.dds")
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_uris_decode_with_and_without_padding() {
        let d = decode_data_uri("data:application/octet-stream;base64,AAEC")
            .unwrap()
            .unwrap();
        assert_eq!(d.data, vec![0, 1, 2]);
        assert_eq!(d.mime_type.as_deref(), Some("application/octet-stream"));
        assert_eq!(
            decode_data_uri("data:;base64,AAE").unwrap().unwrap().data,
            vec![0, 1]
        );
        assert_eq!(
            decode_data_uri("data:,a%20b").unwrap().unwrap().data,
            b"a b".to_vec()
        );
        assert!(decode_data_uri("data:;base64,***").unwrap().is_err());
        assert!(decode_data_uri("scene.bin").is_none());
    }

    #[test]
    fn resources_are_looked_up_as_written_then_percent_decoded() {
        let resources = |uri: &str| (uri == "my mesh.bin").then(|| vec![7u8]);
        assert_eq!(lookup_resource("my%20mesh.bin", &resources), Some(vec![7]));
        assert_eq!(lookup_resource("other.bin", &resources), None);
    }

    #[test]
    fn glb_container_errors_are_located() {
        let e = split_container(b"glTF\x02\0\0\0\xff\0\0\0").unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Syntax);
        assert_eq!(e.location, Some(Location::Offset(8)));
        let e = split_container(b"glTF\x01\0\0\0\x0c\0\0\0").unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Unsupported);
        assert!(split_container(b"").unwrap_err().message.contains("empty"));
        assert!(split_container(b"solid cube").is_err());
        let c = split_container(b"\xEF\xBB\xBF {}").unwrap();
        assert_eq!((c.format, c.json), (MeshFormat::Gltf, &b" {}"[..]));
    }
}
