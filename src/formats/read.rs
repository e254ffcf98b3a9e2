//! What every reader shares: the [`MeshFormat`]s, the limits checked before allocating
//! ([`ReadLimits`], [`FieldLimits`]), the mesh as read ([`ReadMesh`]) and the located
//! [`ReadError`]. Readers take bytes, never a path or URL.
//!
//! Callers (the CLI, the HTTP service, tests) obtain the bytes themselves and hand them over
//! together with explicit size limits, so that a reader can reject oversized input before it
//! allocates for it.
//!
//! Every reader returns positions in the file's own vertex order (OBJ `v` lines, PLY/OFF vertex
//! records, JSON rows, STL facet corners) and triangles (polygons fan-triangulated), and fails
//! with a [`ReadError`] that locates the problem as precisely as the format allows.

use std::fmt;

/// The mesh formats the readers understand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    Obj,
    Ply,
    Stl,
    Off,
    Json,
    Glb,
    Gltf,
}

impl MeshFormat {
    /// Every format, in declaration order.
    pub const ALL: [MeshFormat; 7] = [
        MeshFormat::Obj,
        MeshFormat::Ply,
        MeshFormat::Stl,
        MeshFormat::Off,
        MeshFormat::Json,
        MeshFormat::Glb,
        MeshFormat::Gltf,
    ];

    /// The short name used in `?format=` and in messages.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
            MeshFormat::Stl => "stl",
            MeshFormat::Off => "off",
            MeshFormat::Json => "json",
            MeshFormat::Glb => "glb",
            MeshFormat::Gltf => "gltf",
        }
    }
}

/// Limits a reader enforces before allocating for untrusted input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    pub max_vertices: usize,
    pub max_triangles: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_vertices: 50_000_000,
            max_triangles: 100_000_000,
        }
    }
}

/// Limits the field readers ([`png`](crate::formats::png), [`npy`](crate::formats::npy)) check from a file's header, before anything is
/// decoded or allocated. A field of `S` samples (pixels or voxels) and `C` channels becomes a
/// complex of `S` vertices in R^(2+C) or R^(3+C): `S` sizes its cells, operator and solver, and
/// `S x C` the values and coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLimits {
    /// Most samples: pixels of an image, voxels of a volume (channels not counted).
    pub max_samples: usize,
    /// Most values: samples times channels.
    pub max_values: usize,
}

/// [`FieldLimits::max_samples`]'s default: a 2048 x 2048 image or a 161^3 volume. A field flow
/// peaks at about 350 bytes per pixel of a grey image and 700 per voxel (measured: a 2048^2
/// grey PNG 1.4 GB, a 4096^2 one 5.9 GB, a 128^3 volume 1.4 GiB), so this keeps one job
/// within about 1.5 to 3 GB; the 4096^2 of the first limit let a 22 kB PNG take 6 GB.
pub const DEFAULT_MAX_FIELD_SAMPLES: usize = 1 << 22;
/// [`FieldLimits::max_values`]'s default: four channels at the default sample limit.
pub const DEFAULT_MAX_FIELD_VALUES: usize = 1 << 24;

impl Default for FieldLimits {
    fn default() -> Self {
        Self {
            max_samples: DEFAULT_MAX_FIELD_SAMPLES,
            max_values: DEFAULT_MAX_FIELD_VALUES,
        }
    }
}

/// Which of the [`FieldLimits`] a field exceeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldLimit {
    Samples,
    Values,
}

impl FieldLimit {
    /// The setting's name: `max_field_samples` or `max_field_values` (the service's flags
    /// `--max-field-samples`, `--max-field-values`).
    pub fn name(self) -> &'static str {
        match self {
            FieldLimit::Samples => "max_field_samples",
            FieldLimit::Values => "max_field_values",
        }
    }

    fn counted(self) -> &'static str {
        match self {
            FieldLimit::Samples => "samples (pixels or voxels)",
            FieldLimit::Values => "values (samples x channels)",
        }
    }
}

/// A field over one of the [`FieldLimits`], as its header declares it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "the field of shape {shape:?} with {channels} channel(s) has {count} {counted}, more than the limit {name} = {limit}",
    counted = which.counted(),
    name = which.name()
)]
pub struct FieldTooLarge {
    pub which: FieldLimit,
    /// The spatial shape (`[H, W]` or `[D, H, W]`).
    pub shape: Vec<u64>,
    pub channels: u64,
    /// The samples or values the field has.
    pub count: u64,
    pub limit: usize,
}

impl FieldLimits {
    /// Checks a field of spatial `shape` and `channels` channels (saturating products, so a
    /// header's absurd sizes are refused, not wrapped).
    pub fn check(&self, shape: &[u64], channels: u64) -> Result<(), FieldTooLarge> {
        let samples = shape.iter().fold(1u64, |a, &s| a.saturating_mul(s));
        let values = samples.saturating_mul(channels);
        let over = |which, count: u64, limit: usize| {
            (count > limit as u64).then(|| FieldTooLarge {
                which,
                shape: shape.to_vec(),
                channels,
                count,
                limit,
            })
        };
        match over(FieldLimit::Samples, samples, self.max_samples)
            .or_else(|| over(FieldLimit::Values, values, self.max_values))
        {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// A triangle mesh as read from a file, before validation by [`crate::engine::TriMesh::new`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReadMesh {
    /// `#V x 3`, in the file's vertex order.
    pub positions: Vec<[f64; 3]>,
    /// `#F x 3`, 0-based indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

/// Where in the input a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a text format.
    Line(usize),
    /// Byte offset into a binary format.
    Offset(u64),
    /// An element record: `("vertex", 12)`, `("face", 3)`, `("facet", 7)`, ... (0-based).
    Element(&'static str, usize),
}

/// Why a file could not be read, with everything a problem report should say.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub format: MeshFormat,
    pub kind: ReadErrorKind,
    pub location: Option<Location>,
    pub message: String,
}

/// The class of a read failure (maps to a problem `type`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadErrorKind {
    /// Malformed bytes: bad number, truncated record, wrong header, garbage.
    Syntax,
    /// A face refers to a vertex that does not exist.
    IndexOutOfRange,
    /// A NaN or infinite coordinate.
    NonFinite,
    /// A face repeats a vertex.
    RepeatedVertex,
    /// A declared or actual count exceeds a [`ReadLimits`] entry (named in the message).
    TooLarge { limit: usize },
    /// Valid but empty: no vertices or no faces.
    Empty,
    /// A valid file using a feature the reader does not support (named in the message).
    Unsupported,
}

/// Makes the [`ReadError`]s of one format's reader (each reader keeps one as a constant).
#[derive(Debug, Clone, Copy)]
pub(crate) struct FormatErrors(pub(crate) MeshFormat);

impl FormatErrors {
    /// A failure of `kind` at `location`.
    pub(crate) fn at(self, kind: ReadErrorKind, location: Location, message: String) -> ReadError {
        ReadError {
            format: self.0,
            kind,
            location: Some(location),
            message,
        }
    }

    /// Malformed bytes at `location`.
    pub(crate) fn syntax(self, location: Location, message: String) -> ReadError {
        self.at(ReadErrorKind::Syntax, location, message)
    }

    /// A count over `limit` (a [`ReadLimits`] entry or a bound of the format) at `location`.
    pub(crate) fn too_large(self, limit: usize, location: Location, message: String) -> ReadError {
        self.at(ReadErrorKind::TooLarge { limit }, location, message)
    }

    /// `TooLarge` at `location` when `count` exceeds `limit`; `message` says what is over.
    pub(crate) fn check_limit(
        self,
        count: usize,
        limit: usize,
        location: Location,
        message: impl FnOnce() -> String,
    ) -> Result<(), ReadError> {
        if count > limit {
            return Err(self.too_large(limit, location, message()));
        }
        Ok(())
    }

    /// A valid file without vertices or without faces (the whole file is the culprit).
    pub(crate) fn empty(self, message: &str) -> ReadError {
        ReadError {
            format: self.0,
            kind: ReadErrorKind::Empty,
            location: None,
            message: message.into(),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.location {
            Some(Location::Line(line)) => {
                write!(f, "{} line {line}: {}", self.format.name(), self.message)
            }
            Some(Location::Offset(offset)) => {
                write!(
                    f,
                    "{} at byte {offset}: {}",
                    self.format.name(),
                    self.message
                )
            }
            Some(Location::Element(what, index)) => {
                write!(f, "{} {what} {index}: {}", self.format.name(), self.message)
            }
            None => write!(f, "{}: {}", self.format.name(), self.message),
        }
    }
}

impl std::error::Error for ReadError {}
