//! Request parsing: query parameters, `Content-Type` to format, `Accept` to representation,
//! `Prefer` (RFC 7240).

use std::collections::HashSet;
use std::str::FromStr;
use std::time::Duration;

use axum::extract::Query;
use axum::http::{HeaderMap, StatusCode, Uri, header};

use crate::engine::nd::{EdgeThreshold, FlowMethod, FlowParams, OperatorUpdate, ValueScale};
use crate::formats::MeshFormat;
use crate::formats::Quantity;
use crate::pipeline::complex::complex_not_acceptable;
use crate::pipeline::field::{
    FieldCurvatureJobParams, FieldFormat, FieldInputParams, FieldSmoothJobParams,
    field_not_acceptable, field_representations,
};
use crate::pipeline::smooth::{
    MAX_SMOOTH_STEPS, SmoothJobParams, smooth_not_acceptable, steps_rejection,
};
use crate::pipeline::{CurvatureJobParams, Representation};
use crate::service::problem::Problem;

/// The media types of uploads and the format each means.
pub const UPLOAD_TYPES: [(&str, MeshFormat); 11] = [
    ("model/obj", MeshFormat::Obj),
    ("model/gltf-binary", MeshFormat::Glb),
    ("model/gltf+json", MeshFormat::Gltf),
    ("model/stl", MeshFormat::Stl),
    ("model/x.stl-ascii", MeshFormat::Stl),
    ("model/x.stl-binary", MeshFormat::Stl),
    ("application/sla", MeshFormat::Stl),
    ("application/ply", MeshFormat::Ply),
    ("model/x-ply", MeshFormat::Ply),
    ("model/x-off", MeshFormat::Off),
    ("application/json", MeshFormat::Json),
];

/// Media types that say nothing about the format: the bytes are sniffed
/// (`application/x-www-form-urlencoded` is what `curl --data-binary` sends by default).
const GENERIC_TYPES: [&str; 3] = [
    "application/octet-stream",
    "text/plain",
    "application/x-www-form-urlencoded",
];

/// The formats `sniff` tries, in its order (for the 415 problem's `tried`).
pub const SNIFF_ORDER: [&str; 7] = ["glb", "stl", "gltf", "json", "ply", "off", "obj"];

pub fn format_from_name(name: &str) -> Option<MeshFormat> {
    [
        MeshFormat::Obj,
        MeshFormat::Glb,
        MeshFormat::Gltf,
        MeshFormat::Stl,
        MeshFormat::Ply,
        MeshFormat::Off,
        MeshFormat::Json,
    ]
    .into_iter()
    .find(|f| f.name() == name.to_ascii_lowercase())
}

/// The media type of a header, lower-cased, without parameters.
pub fn media_type(headers: &HeaderMap) -> Option<String> {
    let value = headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    let essence = value.split(';').next()?.trim().to_ascii_lowercase();
    (!essence.is_empty()).then_some(essence)
}

/// How the upload's format is decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormatChoice {
    Known(MeshFormat),
    Multipart,
    Sniff,
}

/// `?format=` wins; then a specific `Content-Type`; generic or missing types are sniffed.
pub fn choose_format(
    query_format: Option<&str>,
    headers: &HeaderMap,
) -> Result<FormatChoice, Problem> {
    let essence = media_type(headers);
    if essence.as_deref() == Some("multipart/form-data") {
        return Ok(FormatChoice::Multipart);
    }
    if let Some(name) = query_format {
        return format_from_name(name)
            .map(FormatChoice::Known)
            .ok_or_else(|| {
                Problem::invalid_parameter(
                    "format",
                    format!("unknown format '{name}'; valid: obj, glb, gltf, stl, ply, off, json"),
                )
            });
    }
    let Some(essence) = essence else {
        return Ok(FormatChoice::Sniff);
    };
    if GENERIC_TYPES.contains(&essence.as_str()) {
        return Ok(FormatChoice::Sniff);
    }
    UPLOAD_TYPES
        .iter()
        .find(|(t, _)| *t == essence)
        .map(|(_, f)| FormatChoice::Known(*f))
        .ok_or_else(|| {
            Problem::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
                format!(
                    "Content-Type '{essence}' is not a mesh format this server reads; send one of \
                     the supported types, application/octet-stream to have the bytes sniffed, or \
                     name the format with ?format="
                ),
            )
            .with(
                "supported",
                UPLOAD_TYPES
                    .iter()
                    .map(|(t, _)| *t)
                    .chain(["multipart/form-data"])
                    .collect::<Vec<_>>(),
            )
        })
}

/// The 415 answer when sniffing recognised nothing.
pub fn unrecognised() -> Problem {
    Problem::new(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "unsupported-media-type",
        "Unsupported media type",
        format!(
            "the body is none of the formats tried ({}); send a Content-Type or ?format=",
            SNIFF_ORDER.join(", ")
        ),
    )
    .with("tried", SNIFF_ORDER)
}

/// The curvature route's representations, the default first (`application/zip` is `.npz`'s
/// other name).
const CURVATURE_OFFERS: [(&str, Representation); 4] = [
    ("application/json", Representation::Json),
    ("application/x-npz", Representation::Npz),
    ("application/zip", Representation::Npz),
    ("model/gltf-binary", Representation::Glb),
];

/// Chooses the curvature result's representation from `Accept` ([`negotiate`]; a missing
/// header means JSON).
pub fn choose_representation(headers: &HeaderMap) -> Result<Representation, Problem> {
    match negotiate(headers, &CURVATURE_OFFERS) {
        Accepted::Absent => Ok(Representation::Json),
        Accepted::Best(r) => Ok(r),
        Accepted::Nothing => Err(not_acceptable()),
    }
}

/// What a JSON complex in R^n (or of tetrahedra) on the mesh routes is offered as: its
/// curvature as JSON (the default) or `.npz`, its smoothed copy as JSON
/// ([`crate::service::jobs::complexes`]). GLB and the mesh formats hold triangles in R^3 only.
const COMPLEX_CURVATURE_OFFERS: [(&str, Representation); 3] = [
    ("application/json", Representation::Json),
    ("application/x-npz", Representation::Npz),
    ("application/zip", Representation::Npz),
];
const COMPLEX_SMOOTH_OFFERS: [(&str, Representation); 1] =
    [("application/json", Representation::Json)];

/// Chooses a complex's result representation on a mesh route (`smooth`: `/v1/smooth`). The
/// body is parsed after the route's own negotiation, so this runs once the job has its result.
pub fn choose_complex_representation(
    headers: &HeaderMap,
    smooth: bool,
) -> Result<Representation, Problem> {
    let offers: &[(&str, Representation)] = if smooth {
        &COMPLEX_SMOOTH_OFFERS
    } else {
        &COMPLEX_CURVATURE_OFFERS
    };
    match negotiate(headers, offers) {
        Accepted::Absent => Ok(Representation::Json),
        Accepted::Best(r) => Ok(r),
        Accepted::Nothing => Err(complex_not_acceptable(smooth).into()),
    }
}

/// What `Accept` asks for among the representations on offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted<R> {
    /// No `Accept` header: the route's default.
    Absent,
    /// The best acceptable offer.
    Best(R),
    /// Nothing acceptable is on offer (406).
    Nothing,
}

/// One media range of `Accept`: `type/subtype`, `type/*` or `*/*` (lower-cased), its q-value
/// (0 to 1) and its position in the header.
struct MediaRange {
    main: String,
    sub: String,
    q: f64,
    order: usize,
}

impl MediaRange {
    /// How specifically the range names `media` (`type/subtype`, lower case): 2 exactly, 1 by
    /// `type/*`, 0 by `*/*`; `None` if it does not match.
    fn specificity(&self, media: &str) -> Option<u8> {
        let (main, sub) = media.split_once('/')?;
        match (self.main.as_str(), self.sub.as_str()) {
            ("*", "*") => Some(0),
            (m, "*") if m == main => Some(1),
            (m, s) if m == main && s == sub => Some(2),
            _ => None,
        }
    }
}

/// The media ranges of every `Accept` header, in order; `None` without a header. A range
/// that is not `type/subtype` is skipped; a q-value that does not parse as a number in
/// [0, 1] counts as 0 (not acceptable).
fn media_ranges(headers: &HeaderMap) -> Option<Vec<MediaRange>> {
    let values: Vec<&str> = headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .collect();
    if values.is_empty() {
        return None;
    }
    let mut ranges = Vec::new();
    for (order, item) in values.iter().flat_map(|v| v.split(',')).enumerate() {
        let mut parts = item.split(';');
        let media = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let Some((main, sub)) = media.split_once('/') else {
            continue;
        };
        if main.is_empty() || sub.is_empty() || (main == "*" && sub != "*") {
            continue;
        }
        let mut q = 1.0;
        for p in parts {
            if let Some((name, value)) = p.split_once('=')
                && name.trim().eq_ignore_ascii_case("q")
            {
                q = value
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|q| (0.0..=1.0).contains(q))
                    .unwrap_or(0.0);
            }
        }
        ranges.push(MediaRange {
            main: main.to_string(),
            sub: sub.to_string(),
            q,
            order,
        });
    }
    Some(ranges)
}

/// Content negotiation shared by every route (RFC 9110 section 12.5.1): the best of `offers`
/// (media type in lower case, what it means; the route's default first) for the `Accept`
/// header. Each offer takes the q-value of the most specific media range that matches it
/// (`type/subtype` over `type/*` over `*/*`), so `application/*, application/json;q=0`
/// refuses JSON but takes any other `application/` type; q = 0 refuses. The highest q wins;
/// among equal q, the offer matched by the more specific range, then by the range earlier in
/// the header, then the earlier offer.
pub fn negotiate<R: Copy>(headers: &HeaderMap, offers: &[(&str, R)]) -> Accepted<R> {
    let Some(ranges) = media_ranges(headers) else {
        return Accepted::Absent;
    };
    // (q, specificity, range order, offer order, offer) of the best offer so far.
    let mut best: Option<(f64, u8, usize, usize, R)> = None;
    for (index, (media, r)) in offers.iter().enumerate() {
        // The most specific matching range; the first of equally specific ones.
        let mut matched: Option<(u8, &MediaRange)> = None;
        for range in &ranges {
            if let Some(s) = range.specificity(media)
                && matched.is_none_or(|(m, _)| s > m)
            {
                matched = Some((s, range));
            }
        }
        let Some((specificity, range)) = matched else {
            continue;
        };
        if range.q <= 0.0 {
            continue;
        }
        let better = best.as_ref().is_none_or(|&(q, s, o, i, _)| {
            (range.q, specificity) > (q, s)
                || ((range.q, specificity) == (q, s) && (range.order, index) < (o, i))
        });
        if better {
            best = Some((range.q, specificity, range.order, index, *r));
        }
    }
    match best {
        Some((.., r)) => Accepted::Best(r),
        None => Accepted::Nothing,
    }
}

pub fn not_acceptable() -> Problem {
    Problem::new(
        StatusCode::NOT_ACCEPTABLE,
        "not-acceptable",
        "Not acceptable",
        "results are available as application/json, application/x-npz and model/gltf-binary",
    )
    .with(
        "supported",
        ["application/json", "application/x-npz", "model/gltf-binary"],
    )
}

/// What `Prefer` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Preferences {
    pub respond_async: bool,
    pub wait: Option<Duration>,
}

/// Parses every `Prefer` header (RFC 7240); unknown or malformed preferences are ignored, as the
/// RFC says.
pub fn preferences(headers: &HeaderMap) -> Preferences {
    let mut out = Preferences::default();
    for value in headers
        .get_all("prefer")
        .iter()
        .filter_map(|v| v.to_str().ok())
    {
        for pref in value.split(',') {
            let token = pref.split(';').next().unwrap_or("").trim();
            let (name, value) = match token.split_once('=') {
                Some((n, v)) => (n.trim(), Some(v.trim().trim_matches('"'))),
                None => (token, None),
            };
            match (name.to_ascii_lowercase().as_str(), value) {
                ("respond-async", _) => out.respond_async = true,
                ("wait", Some(v)) => {
                    if let Ok(s) = v.parse::<u64>() {
                        out.wait = Some(Duration::from_secs(s));
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// The query string's parameters in order, each at most once. A repeated parameter is a 400
/// naming it: which of two values was meant cannot be known, and taking the last one hid the
/// other.
pub fn query_parameters(uri: &Uri) -> Result<Vec<(String, String)>, Problem> {
    let Query(query) = Query::<Vec<(String, String)>>::try_from_uri(uri)
        .map_err(|e| Problem::invalid_parameter("query", e.body_text()))?;
    let mut seen = HashSet::with_capacity(query.len());
    if let Some((key, _)) = query.iter().find(|(k, _)| !seen.insert(k.as_str())) {
        let count = query.iter().filter(|(k, _)| k == key).count();
        return Err(Problem::invalid_parameter(
            key,
            format!("query parameter '{key}' is given {count} times; give it once"),
        ));
    }
    Ok(query)
}

/// Parses the curvature query parameters (everything but `format`).
pub fn job_params(query: &[(String, String)]) -> Result<CurvatureJobParams, Problem> {
    let mut params = CurvatureJobParams::default();
    for (key, value) in query {
        match key.as_str() {
            "format" => {}
            "quantities" => {
                params.quantities = Quantity::parse_list(value)
                    .map_err(|e| Problem::invalid_parameter("quantities", e))?;
                params.quantities_given = true;
            }
            "color_by" => {
                let q = Quantity::from_name(value.trim())
                    .filter(|q| q.components() == 1 && *q != Quantity::VertexStatus)
                    .ok_or_else(|| {
                        Problem::invalid_parameter(
                            "color_by",
                            format!(
                                    "'{value}' is not a scalar quantity; valid: {}",
                                    Quantity::ALL
                                        .iter()
                                        .filter(|q| q.components() == 1
                                            && **q != Quantity::VertexStatus)
                                        .map(|q| q.name())
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                ),
                        )
                    })?;
                params.color_by = q;
            }
            "color_range" => {
                let parsed = value.split_once(',').and_then(|(lo, hi)| {
                    Some((
                        lo.trim().parse::<f64>().ok()?,
                        hi.trim().parse::<f64>().ok()?,
                    ))
                });
                match parsed {
                    Some((lo, hi)) if lo.is_finite() && hi.is_finite() => {
                        params.color_range = Some((lo, hi))
                    }
                    _ => {
                        return Err(Problem::invalid_parameter(
                            "color_range",
                            format!("expected two finite numbers 'lo,hi', got '{value}'"),
                        ));
                    }
                }
            }
            "weld" => params.weld = parse_option(key, value)?,
            "area" => params.area = parse_option(key, value)?,
            other => {
                return Err(Problem::invalid_parameter(
                    other,
                    format!(
                        "unknown query parameter '{other}'; valid: format, quantities, color_by, \
                         color_range, weld, area"
                    ),
                ));
            }
        }
    }
    Ok(params)
}

/// How every boolean query parameter is spelt (one parser for all of them).
pub const BOOLEAN_SPELLINGS: &str = "true or false (any case), 1 or 0";

/// A boolean query parameter: exactly `true` / `false` (any case) or `1` / `0`
/// ([`BOOLEAN_SPELLINGS`]); anything else is a 400 naming `key`.
fn parse_bool(key: &str, value: &str) -> Result<bool, Problem> {
    if value.eq_ignore_ascii_case("true") || value == "1" {
        Ok(true)
    } else if value.eq_ignore_ascii_case("false") || value == "0" {
        Ok(false)
    } else {
        Err(Problem::invalid_parameter(
            key,
            format!("expected a boolean, {BOOLEAN_SPELLINGS}, got '{value}'"),
        ))
    }
}

/// The options of a smoothing request (`/v1/smooth`): typed by the options' own `FromStr`,
/// defaults from [`SmoothJobParams::default`], ranges checked by [`SmoothJobParams::validate`].
pub fn smooth_params(query: &[(String, String)]) -> Result<SmoothJobParams, Problem> {
    let mut params = SmoothJobParams::default();
    let p = &mut params.smooth;
    for (key, value) in query {
        match key.as_str() {
            "format" => {}
            "method" => p.method = parse_option(key, value)?,
            "steps" => p.steps = parse_steps(value)?,
            "time_step" => p.time_step = parse_f64(key, value)?,
            "threshold" => p.weights.threshold = parse_f64(key, value)?,
            "min_weight" => p.weights.min_weight = parse_f64(key, value)?,
            "mollify" => p.weights.mollify = parse_f64(key, value)?,
            "mollifier" => p.weights.mollifier = parse_option(key, value)?,
            "rebuild_operator" => p.rebuild_operator = parse_bool(key, value)?,
            "preserve_volume" => p.preserve_volume = parse_bool(key, value)?,
            "fix_boundary" => p.fix_boundary = parse_bool(key, value)?,
            "straighten_features" => p.straighten_features = parse_bool(key, value)?,
            "solver" => p.solver = parse_option(key, value)?,
            "weld" => params.weld = parse_option(key, value)?,
            other => {
                return Err(Problem::invalid_parameter(
                    other,
                    format!(
                        "unknown query parameter '{other}'; valid: format, method, steps, \
                         time_step, threshold, min_weight, mollify, mollifier, rebuild_operator, \
                         preserve_volume, fix_boundary, straighten_features, solver, weld"
                    ),
                ));
            }
        }
    }
    params.validate()?;
    Ok(params)
}

/// An option by its type's own names (`FromStr`), a 400 naming `key` otherwise.
fn parse_option<T: FromStr<Err = String>>(key: &str, value: &str) -> Result<T, Problem> {
    value
        .parse()
        .map_err(|e: String| Problem::invalid_parameter(key, e))
}

/// A finite number; its range is the options' `validate`'s to check.
fn parse_f64(key: &str, value: &str) -> Result<f64, Problem> {
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Problem::invalid_parameter(
            key,
            format!("expected a finite number, got '{value}'"),
        )),
    }
}

/// `steps` of a smoothing flow (mesh or field): an integer from 1 to [`MAX_SMOOTH_STEPS`].
fn parse_steps(value: &str) -> Result<u32, Problem> {
    match value.trim().parse::<u32>() {
        Ok(n) if (1..=MAX_SMOOTH_STEPS).contains(&n) => Ok(n),
        _ => Err(steps_rejection(value).into()),
    }
}

/// The mesh formats a smoothing result is offered in, by media type, GLB (the default) first:
/// each format's own type (what the response's `Content-Type` says), then the other upload
/// types of [`UPLOAD_TYPES`] that name it. glTF JSON is not offered (GLB is).
const SMOOTH_OFFERS: [(&str, MeshFormat); 10] = [
    ("model/gltf-binary", MeshFormat::Glb),
    ("model/obj", MeshFormat::Obj),
    ("application/ply", MeshFormat::Ply),
    ("model/stl", MeshFormat::Stl),
    ("model/x-off", MeshFormat::Off),
    ("application/json", MeshFormat::Json),
    ("model/x.stl-ascii", MeshFormat::Stl),
    ("model/x.stl-binary", MeshFormat::Stl),
    ("application/sla", MeshFormat::Stl),
    ("model/x-ply", MeshFormat::Ply),
];

/// Chooses a smoothing result's representation from `Accept` ([`negotiate`] over
/// [`SMOOTH_OFFERS`]): `model/gltf-binary` by default (also for `*/*` and `model/*`), or a mesh
/// format by its media type (`application/*` is PLY, the first `application/` offer). A glTF
/// input offers GLB only.
pub fn choose_smooth_representation(
    headers: &HeaderMap,
    input_format: MeshFormat,
) -> Result<Representation, Problem> {
    let gltf_input = matches!(input_format, MeshFormat::Glb | MeshFormat::Gltf);
    let offers = if gltf_input {
        &SMOOTH_OFFERS[..1]
    } else {
        &SMOOTH_OFFERS[..]
    };
    match negotiate(headers, offers) {
        Accepted::Best(format) => Ok(Representation::Mesh(format)),
        Accepted::Absent => Ok(Representation::Mesh(MeshFormat::Glb)),
        Accepted::Nothing => Err(smooth_not_acceptable(input_format).into()),
    }
}

/// The field upload's format: `?format=png|npy|json` wins, then `Content-Type`
/// (`image/png`, `application/x-npy`, `application/json`); generic or missing types are
/// sniffed from the bytes.
pub fn choose_field_format(
    query: &[(String, String)],
    headers: &HeaderMap,
    body: &[u8],
) -> Result<FieldFormat, Problem> {
    if let Some((_, name)) = query.iter().find(|(k, _)| k == "format") {
        return match name.as_str() {
            "png" => Ok(FieldFormat::Png),
            "npy" => Ok(FieldFormat::Npy),
            "json" => Ok(FieldFormat::Json),
            _ => Err(Problem::invalid_parameter(
                "format",
                format!("unknown field format '{name}'; valid: png, npy, json"),
            )),
        };
    }
    let essence = media_type(headers);
    match essence.as_deref() {
        None => {}
        Some(m) if GENERIC_TYPES.contains(&m) => {}
        Some(m) => {
            return FieldFormat::from_media_type(m).ok_or_else(|| {
                Problem::new(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "unsupported-media-type",
                    "Unsupported media type",
                    format!(
                        "Content-Type '{m}' is not a field format this server reads; send \
                         image/png, application/x-npy or application/json, or \
                         application/octet-stream to have the bytes sniffed"
                    ),
                )
                .with("supported", FIELD_TYPES)
            });
        }
    }
    FieldFormat::sniff(body).ok_or_else(|| {
        Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            "the body is none of the field formats tried (png, npy, json); send a Content-Type \
             or ?format=",
        )
        .with("tried", ["png", "npy", "json"])
    })
}

/// The media types of field uploads.
pub const FIELD_TYPES: [&str; 3] = ["image/png", "application/x-npy", "application/json"];

/// Parameters shared by both field routes; `Ok(false)` if `key` is not one of them.
fn field_input_param(
    key: &str,
    value: &str,
    input: &mut FieldInputParams,
) -> Result<bool, Problem> {
    match key {
        "format" => {}
        "layout" => input.layout = parse_option(key, value)?,
        "spacing" => {
            input.grid.spacing = parse_f64(key, value)?;
        }
        "value_scale" => {
            input.grid.value_scale = if value == "auto" {
                ValueScale::default()
            } else {
                ValueScale::Fixed(parse_f64(key, value)?)
            }
        }
        "value_range" => {
            input.grid.value_scale = ValueScale::Range {
                spacings: parse_f64(key, value)?,
            }
        }
        _ => return Ok(false),
    }
    Ok(true)
}

const FIELD_INPUT_KEYS: &str = "format, layout, spacing, value_scale, value_range";

/// The options of `POST /v1/fields/curvature`.
pub fn field_curvature_params(
    query: &[(String, String)],
) -> Result<FieldCurvatureJobParams, Problem> {
    let mut params = FieldCurvatureJobParams::default();
    for (key, value) in query {
        if field_input_param(key, value, &mut params.input)? {
            continue;
        }
        match key.as_str() {
            "area" => params.ring.area = parse_option(key, value)?,
            other => {
                return Err(Problem::invalid_parameter(
                    other,
                    format!("unknown query parameter '{other}'; valid: {FIELD_INPUT_KEYS}, area"),
                ));
            }
        }
    }
    params.validate()?;
    Ok(params)
}

/// The options of `POST /v1/fields/smooth` (defaults from [`FlowParams::for_method`]).
pub fn field_smooth_params(query: &[(String, String)]) -> Result<FieldSmoothJobParams, Problem> {
    let method = match query
        .iter()
        .find(|(k, _)| k == "method")
        .map(|(_, v)| v.as_str())
    {
        None => FlowMethod::default(),
        Some(name) => parse_option("method", name)?,
    };
    let mut params = FieldSmoothJobParams {
        input: FieldInputParams::default(),
        flow: FlowParams::for_method(method),
    };
    let flow = &mut params.flow;
    for (key, value) in query {
        if field_input_param(key, value, &mut params.input)? {
            continue;
        }
        match key.as_str() {
            "method" => {}
            "steps" => flow.steps = parse_steps(value)? as usize,
            "time_step" => flow.time_step = parse_f64(key, value)?,
            "edge_threshold" => {
                flow.edge_stopping.threshold = EdgeThreshold::Relative(parse_f64(key, value)?)
            }
            "edge_threshold_absolute" => {
                flow.edge_stopping.threshold = EdgeThreshold::Absolute(parse_f64(key, value)?)
            }
            "edge_stopping" => flow.edge_stopping.function = parse_option(key, value)?,
            "edge_indicator" => flow.edge_stopping.indicator = parse_option(key, value)?,
            "rebuild_operator" => {
                flow.operator = if parse_bool(key, value)? {
                    OperatorUpdate::EveryStep
                } else {
                    OperatorUpdate::Fixed
                }
            }
            other => {
                return Err(Problem::invalid_parameter(
                    other,
                    format!(
                        "unknown query parameter '{other}'; valid: {FIELD_INPUT_KEYS}, method, \
                         steps, time_step, edge_threshold, edge_threshold_absolute, \
                         edge_stopping, edge_indicator, rebuild_operator"
                    ),
                ));
            }
        }
    }
    params.validate()?;
    Ok(params)
}

/// A field result's representation from `Accept` ([`negotiate`]): smoothing offers the
/// input's own format; curvature offers JSON (the default) and, for grids,
/// `application/x-npz`.
pub fn choose_field_representation(
    headers: &HeaderMap,
    smooth: bool,
    format: FieldFormat,
) -> Result<Representation, Problem> {
    let offered = field_representations(smooth, format);
    let offers: Vec<(&str, Representation)> =
        offered.iter().map(|&r| (r.media_type(), r)).collect();
    match negotiate(headers, &offers) {
        Accepted::Best(r) => Ok(r),
        Accepted::Absent => Ok(offered[0]),
        Accepted::Nothing => Err(field_not_acceptable(smooth, format).into()),
    }
}

#[cfg(test)]
mod tests {
    use axum::http::HeaderValue;

    use super::*;

    fn headers(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.append(*k, HeaderValue::from_static(v));
        }
        h
    }

    #[test]
    fn accept_and_prefer() {
        let r = |v| choose_representation(&headers(&[("accept", v)])).ok();
        assert_eq!(r("*/*"), Some(Representation::Json));
        assert_eq!(r("application/x-npz"), Some(Representation::Npz));
        assert_eq!(
            r("application/json;q=0.5, model/gltf-binary"),
            Some(Representation::Glb)
        );
        assert_eq!(
            r("model/gltf-binary;q=0, */*;q=0.1"),
            Some(Representation::Json)
        );
        assert_eq!(r("text/html"), None);
        let p = preferences(&headers(&[("prefer", "respond-async, wait=7")]));
        assert!(p.respond_async);
        assert_eq!(p.wait, Some(Duration::from_secs(7)));
    }

    /// One negotiation for every route: `type/*`, `*/*`, q-values and the most specific
    /// range's q, with the same ties.
    #[test]
    fn wildcards_and_q_values_on_every_route() {
        let accept = |v: &'static str| headers(&[("accept", v)]);
        let curvature = |v| choose_representation(&accept(v)).ok();
        assert_eq!(curvature("application/*"), Some(Representation::Json));
        assert_eq!(curvature("model/*"), Some(Representation::Glb));
        assert_eq!(
            curvature("application/*, application/json;q=0"),
            Some(Representation::Npz)
        );
        assert_eq!(
            curvature("*/*;q=0.5, model/gltf-binary;Q=0.6"),
            Some(Representation::Glb)
        );
        assert_eq!(curvature("application/x-npz;q=2"), None, "q above 1");
        assert_eq!(curvature("*/json, text/*"), None);
        let mesh = |v, input| match choose_smooth_representation(&accept(v), input) {
            Ok(Representation::Mesh(f)) => Some(f),
            _ => None,
        };
        let obj = MeshFormat::Obj;
        assert_eq!(mesh("application/*", obj), Some(MeshFormat::Ply));
        assert_eq!(mesh("*/*", obj), Some(MeshFormat::Glb));
        assert_eq!(mesh("model/*;q=0.9, model/obj", obj), Some(MeshFormat::Obj));
        assert_eq!(mesh("model/x-ply", obj), Some(MeshFormat::Ply));
        assert_eq!(mesh("application/*", MeshFormat::Glb), None);
        assert_eq!(mesh("model/*", MeshFormat::Gltf), Some(MeshFormat::Glb));
        assert_eq!(mesh("model/gltf+json", obj), None);
        let field =
            |v, smooth, format| choose_field_representation(&accept(v), smooth, format).ok();
        assert_eq!(
            field("application/*", false, FieldFormat::Npy),
            Some(Representation::Json)
        );
        assert_eq!(
            field(
                "application/*;q=0.4, application/x-npz",
                false,
                FieldFormat::Png
            ),
            Some(Representation::Npz)
        );
        assert_eq!(
            field("application/*", true, FieldFormat::Json),
            Some(Representation::Json)
        );
        assert_eq!(
            field("image/*", true, FieldFormat::Png),
            Some(Representation::Png)
        );
        assert_eq!(field("image/*", true, FieldFormat::Npy), None);
        // No header: each route's default.
        assert_eq!(
            negotiate(&HeaderMap::new(), &CURVATURE_OFFERS),
            Accepted::Absent
        );
    }

    #[test]
    fn booleans_have_one_spelling() {
        for (v, b) in [("true", true), ("TRUE", true), ("True", true), ("1", true)] {
            assert_eq!(parse_bool("p", v), Ok(b), "{v}");
        }
        for (v, b) in [("false", false), ("FALSE", false), ("0", false)] {
            assert_eq!(parse_bool("p", v), Ok(b), "{v}");
        }
        for v in ["yes", "no", "on", "", " true", "01", "t"] {
            let p = parse_bool("fix_boundary", v).unwrap_err();
            assert_eq!(p.body()["parameter"], "fix_boundary", "{v}");
            assert!(p.detail.contains(BOOLEAN_SPELLINGS), "{v}: {}", p.detail);
        }
    }

    #[test]
    fn repeated_query_parameters_are_named() {
        let uri = |s: &str| s.parse::<Uri>().unwrap();
        let p = query_parameters(&uri("/v1/smooth?steps=1&method=implicit&steps=7")).unwrap_err();
        assert_eq!(p.status, StatusCode::BAD_REQUEST);
        assert_eq!(p.body()["parameter"], "steps");
        assert!(p.detail.contains("2 times"), "{}", p.detail);
        assert_eq!(
            query_parameters(&uri("/v1/smooth?steps=1&method=implicit")).unwrap(),
            [
                ("steps".to_string(), "1".to_string()),
                ("method".to_string(), "implicit".to_string())
            ]
        );
        assert!(query_parameters(&uri("/v1/smooth")).unwrap().is_empty());
    }

    #[test]
    fn content_types() {
        let c = |v| choose_format(None, &headers(&[("content-type", v)]));
        assert_eq!(
            c("model/obj").unwrap(),
            FormatChoice::Known(MeshFormat::Obj)
        );
        assert_eq!(c("application/octet-stream").unwrap(), FormatChoice::Sniff);
        assert_eq!(
            c("multipart/form-data; boundary=x").unwrap(),
            FormatChoice::Multipart
        );
        assert_eq!(
            c("image/png").unwrap_err().status,
            StatusCode::UNSUPPORTED_MEDIA_TYPE
        );
    }
}
