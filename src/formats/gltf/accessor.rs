//! Accessor decoding with every range checked: accessor against buffer view, buffer view against
//! buffer, buffer against its data, sparse indices against the accessor count.
//!
//! Decoding is done in two steps so that buffers are only loaded when an accessor needs them:
//! [`Source::prepare`] loads (and checks) the buffers behind an accessor, [`Source::layout`]
//! then checks every range and returns borrowed byte slices, which [`Layout::decode`] reads.

use std::borrow::Cow;

use gltf::json;
use gltf::json::accessor::ComponentType;
use gltf::json::validation::Checked;
use rayon::prelude::*;

use super::container::{Container, error, load_buffer};
use crate::formats::{ReadError, ReadErrorKind};

/// The names `EXT_meshopt_compression` goes by (the KHR version is the ratified successor).
pub(super) const MESHOPT_EXTENSIONS: [&str; 2] =
    ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// A loaded buffer.
enum Loaded<'a> {
    /// Its bytes, exactly `byteLength` of them.
    Data(Cow<'a, [u8]>),
    /// A buffer without data (no `uri`, not the GLB buffer).
    NoData,
}

/// The document and its buffers, loaded on demand.
pub(super) struct Source<'a> {
    pub root: &'a json::Root,
    pub container: Container<'a>,
    resources: &'a dyn Fn(&str) -> Option<Vec<u8>>,
    buffers: Vec<Option<Loaded<'a>>>,
}

/// An accessor's checked byte ranges.
pub(super) struct Layout<'a> {
    pub count: usize,
    component: ComponentType,
    normalized: bool,
    /// Components per element.
    components: usize,
    /// `(bytes from the first element on, stride)`; `None`: all elements are zero.
    base: Option<(&'a [u8], usize)>,
    sparse: Option<SparseLayout<'a>>,
}

struct SparseLayout<'a> {
    count: usize,
    index_type: ComponentType,
    indices: &'a [u8],
    values: &'a [u8],
}

/// One component of type `component` at the start of `b`, as f64; normalized integers are
/// mapped to [0, 1] or [-1, 1] as the glTF specification defines (`max(c / 127, -1)`, ...).
#[inline]
fn component_f64(b: &[u8], component: ComponentType, normalized: bool) -> f64 {
    match component {
        ComponentType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        ComponentType::I8 => {
            let c = b[0] as i8 as f64;
            if normalized { (c / 127.0).max(-1.0) } else { c }
        }
        ComponentType::U8 => {
            let c = b[0] as f64;
            if normalized { c / 255.0 } else { c }
        }
        ComponentType::I16 => {
            let c = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (c / 32767.0).max(-1.0)
            } else {
                c
            }
        }
        ComponentType::U16 => {
            let c = u16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized { c / 65535.0 } else { c }
        }
        ComponentType::U32 => {
            let c = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64;
            if normalized { c / u32::MAX as f64 } else { c }
        }
    }
}

/// An unsigned index of type `component` (U8, U16 or U32) at the start of `b`.
#[inline]
fn index_u32(b: &[u8], component: ComponentType) -> u32 {
    match component {
        ComponentType::U8 => b[0] as u32,
        ComponentType::U16 => u16::from_le_bytes([b[0], b[1]]) as u32,
        _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
    }
}

/// The glTF name of a component type, for messages.
pub(super) fn component_name(c: ComponentType) -> &'static str {
    match c {
        ComponentType::I8 => "BYTE",
        ComponentType::U8 => "UNSIGNED_BYTE",
        ComponentType::I16 => "SHORT",
        ComponentType::U16 => "UNSIGNED_SHORT",
        ComponentType::U32 => "UNSIGNED_INT",
        ComponentType::F32 => "FLOAT",
    }
}

fn has_extension(
    others: Option<&serde_json::Map<String, serde_json::Value>>,
    names: &[&str],
) -> Option<String> {
    let others = others?;
    names
        .iter()
        .find(|n| others.contains_key(**n))
        .map(|n| n.to_string())
}

impl<'a> Source<'a> {
    pub fn new(
        root: &'a json::Root,
        container: Container<'a>,
        resources: &'a dyn Fn(&str) -> Option<Vec<u8>>,
    ) -> Self {
        Self {
            root,
            container,
            resources,
            buffers: (0..root.buffers.len()).map(|_| None).collect(),
        }
    }

    fn syntax(&self, message: String) -> ReadError {
        error(self.container.format, ReadErrorKind::Syntax, message)
    }

    fn unsupported(&self, message: String) -> ReadError {
        error(self.container.format, ReadErrorKind::Unsupported, message)
    }

    /// Whether the document lists `name` in `extensionsRequired`.
    pub fn requires(&self, name: &str) -> bool {
        self.root.extensions_required.iter().any(|e| e == name)
    }

    /// The accessor, or a Syntax error saying that `role` refers to a missing one.
    pub fn accessor(&self, index: usize, role: &str) -> Result<&'a json::Accessor, ReadError> {
        self.root.accessors.get(index).ok_or_else(|| {
            self.syntax(format!(
                "{role} refers to accessor {index}, but the document has {} accessors",
                self.root.accessors.len()
            ))
        })
    }

    /// The buffer views an accessor reads: its own and its sparse indices and values.
    fn views_of(accessor: &json::Accessor) -> impl Iterator<Item = usize> + '_ {
        let sparse = accessor.sparse.as_ref();
        accessor
            .buffer_view
            .map(|v| v.value())
            .into_iter()
            .chain(sparse.map(|s| s.indices.buffer_view.value()))
            .chain(sparse.map(|s| s.values.buffer_view.value()))
    }

    /// Loads the buffers accessor `index` needs and rejects views compressed with meshopt when
    /// their uncompressed fallback cannot be used.
    pub fn prepare(&mut self, index: usize, role: &str) -> Result<(), ReadError> {
        let root = self.root;
        let accessor = self.accessor(index, role)?;
        for v in Self::views_of(accessor) {
            let view = root.buffer_views.get(v).ok_or_else(|| {
                self.syntax(format!(
                    "accessor {index} ({role}) refers to bufferView {v}, but the document has {} buffer views",
                    root.buffer_views.len()
                ))
            })?;
            let b = view.buffer.value();
            let buffer = root.buffers.get(b).ok_or_else(|| {
                self.syntax(format!(
                    "bufferView {v} refers to buffer {b}, but the document has {} buffers",
                    root.buffers.len()
                ))
            })?;
            if self.buffers[b].is_none() {
                let loaded = load_buffer(
                    &self.container,
                    b,
                    buffer.uri.as_deref(),
                    buffer.byte_length.0,
                    self.resources,
                )?;
                self.buffers[b] = Some(loaded.map_or(Loaded::NoData, Loaded::Data));
            }
            let meshopt = has_extension(
                view.extensions.as_ref().map(|e| &e.others),
                &MESHOPT_EXTENSIONS,
            );
            let no_data = matches!(self.buffers[b], Some(Loaded::NoData));
            if let Some(ext) = meshopt
                && (no_data || self.requires(&ext))
            {
                return Err(self.unsupported(format!(
                    "{role} (accessor {index}, bufferView {v}) is compressed with {ext}, which is not \
                     supported, and has no uncompressed fallback"
                )));
            }
            if no_data {
                return Err(self.syntax(format!(
                    "bufferView {v} (accessor {index}, {role}) refers to buffer {b}, which has no data (no uri)"
                )));
            }
        }
        Ok(())
    }

    /// Bytes `[offset, offset + length)` of buffer view `v`, checked against the view, the view
    /// against its buffer; `what` names the reader in messages.
    fn view_range(
        &self,
        v: usize,
        offset: u64,
        length: u64,
        what: &dyn Fn() -> String,
    ) -> Result<&[u8], ReadError> {
        let view = &self.root.buffer_views[v];
        let view_offset = view.byte_offset.map_or(0, |o| o.0);
        let view_length = view.byte_length.0;
        let b = view.buffer.value();
        let Some(Loaded::Data(data)) = &self.buffers[b] else {
            unreachable!("prepare() loaded buffer {b}");
        };
        let view_end = view_offset.checked_add(view_length);
        if view_end.is_none_or(|e| e > data.len() as u64) {
            return Err(self.syntax(format!(
                "bufferView {v} (bytes {view_offset}..+{view_length}) does not fit in buffer {b} ({} bytes)",
                data.len()
            )));
        }
        let end = offset.checked_add(length);
        if end.is_none_or(|e| e > view_length) {
            return Err(self.syntax(format!(
                "{}: bytes {offset}..+{length} run past the end of bufferView {v} ({view_length} bytes)",
                what()
            )));
        }
        let start = (view_offset + offset) as usize;
        Ok(&data[start..start + length as usize])
    }

    /// Checks accessor `index` (already [`Source::prepare`]d) for the component types in
    /// `allowed` and `components` per element, and every byte range it reads.
    pub fn layout(
        &self,
        index: usize,
        role: &str,
        components: usize,
        allowed: &[ComponentType],
    ) -> Result<Layout<'_>, ReadError> {
        let a = &self.root.accessors[index];
        let what = || format!("accessor {index} ({role})");
        let Checked::Valid(type_) = a.type_ else {
            return Err(self.syntax(format!("{} has an invalid type", what())));
        };
        if type_.multiplicity() != components {
            return Err(self.syntax(format!(
                "{} has type {type_:?}, expected {}",
                what(),
                match components {
                    1 => "SCALAR",
                    2 => "VEC2",
                    3 => "VEC3",
                    _ => "VEC4",
                }
            )));
        }
        let Checked::Valid(json::accessor::GenericComponentType(component)) = a.component_type
        else {
            return Err(self.syntax(format!("{} has an invalid componentType", what())));
        };
        if !allowed.contains(&component) {
            let names: Vec<_> = allowed.iter().map(|&c| component_name(c)).collect();
            return Err(self.syntax(format!(
                "{} has componentType {}, expected one of {}",
                what(),
                component_name(component),
                names.join(", ")
            )));
        }
        let count = usize::try_from(a.count.0).map_err(|_| {
            self.syntax(format!("{} has a count too large for this machine", what()))
        })?;
        let element = (component.size() * components) as u64;
        let base = match a.buffer_view {
            None => None,
            Some(v) => {
                let v = v.value();
                let stride = match self.root.buffer_views[v].byte_stride {
                    Some(s) if (s.0 as u64) < element => {
                        return Err(self.syntax(format!(
                            "{}: bufferView {v} has byteStride {} but an element takes {element} bytes",
                            what(),
                            s.0
                        )));
                    }
                    Some(s) => s.0 as u64,
                    None => element,
                };
                let offset = a.byte_offset.map_or(0, |o| o.0);
                let length = if count == 0 {
                    0
                } else {
                    (count as u64 - 1)
                        .checked_mul(stride)
                        .and_then(|l| l.checked_add(element))
                        .ok_or_else(|| self.syntax(format!("{} has an impossible count", what())))?
                };
                Some((self.view_range(v, offset, length, &what)?, stride as usize))
            }
        };
        let sparse = match &a.sparse {
            None => None,
            Some(s) => {
                let sparse_count = s.count.0;
                if sparse_count > count as u64 {
                    return Err(self.syntax(format!(
                        "{}: sparse.count {sparse_count} exceeds the accessor count {count}",
                        what()
                    )));
                }
                let Checked::Valid(json::accessor::IndexComponentType(index_type)) =
                    s.indices.component_type
                else {
                    return Err(self.syntax(format!(
                        "{}: sparse indices have an invalid componentType",
                        what()
                    )));
                };
                let sparse_what = || format!("{} sparse indices", what());
                let indices = self.view_range(
                    s.indices.buffer_view.value(),
                    s.indices.byte_offset.0,
                    sparse_count * index_type.size() as u64,
                    &sparse_what,
                )?;
                let values_what = || format!("{} sparse values", what());
                let values = self.view_range(
                    s.values.buffer_view.value(),
                    s.values.byte_offset.0,
                    sparse_count * element,
                    &values_what,
                )?;
                Some(SparseLayout {
                    count: sparse_count as usize,
                    index_type,
                    indices,
                    values,
                })
            }
        };
        Ok(Layout {
            count,
            component,
            normalized: a.normalized,
            components,
            base,
            sparse,
        })
    }
}

impl Layout<'_> {
    /// Every element decoded by `element` (given the element's bytes, component size and
    /// type), zeros (`zero`) where the accessor has no buffer view, sparse values substituted.
    /// `Err(k)` names a sparse index `k` (its value) that is not below the count.
    fn decode<T: Copy + Send>(
        &self,
        zero: T,
        element: impl Fn(&[u8]) -> T + Sync,
    ) -> Result<Vec<T>, u64> {
        let mut out: Vec<T> = match self.base {
            None => vec![zero; self.count],
            Some((data, stride)) => (0..self.count)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| element(&data[i * stride..]))
                .collect(),
        };
        if let Some(s) = &self.sparse {
            let index_size = s.index_type.size();
            let element_size = self.component.size() * self.components;
            for k in 0..s.count {
                let i = index_u32(&s.indices[k * index_size..], s.index_type) as usize;
                if i >= self.count {
                    return Err(i as u64);
                }
                out[i] = element(&s.values[k * element_size..]);
            }
        }
        Ok(out)
    }

    /// The elements as 3-vectors of f64 (normalized integers dequantized).
    pub fn vec3(&self) -> Result<Vec<[f64; 3]>, u64> {
        let (c, n, size) = (self.component, self.normalized, self.component.size());
        self.decode([0.0; 3], |b| {
            [
                component_f64(b, c, n),
                component_f64(&b[size..], c, n),
                component_f64(&b[2 * size..], c, n),
            ]
        })
    }

    /// The elements' `components` values (1 to 4) as f64, flat, element after element
    /// (normalized integers dequantized).
    pub fn flat_f64(&self) -> Result<Vec<f64>, u64> {
        let (c, n, size, k) = (
            self.component,
            self.normalized,
            self.component.size(),
            self.components,
        );
        assert!((1..=4).contains(&k), "flat_f64 takes 1 to 4 components");
        let rows = self.decode([0.0; 4], |b| {
            let mut row = [0.0; 4];
            for (j, r) in row.iter_mut().enumerate().take(k) {
                *r = component_f64(&b[j * size..], c, n);
            }
            row
        })?;
        Ok(rows.iter().flat_map(|r| r[..k].iter().copied()).collect())
    }

    /// The elements as unsigned integers (for index accessors).
    pub fn indices(&self) -> Result<Vec<u32>, u64> {
        let c = self.component;
        self.decode(0, |b| index_u32(b, c))
    }
}
