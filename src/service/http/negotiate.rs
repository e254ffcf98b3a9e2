//! Content negotiation: `Accept` to the representation of a result ([`negotiate`], one
//! algorithm for every route, and each route's offers) and `Prefer` (RFC 7240) to how long a
//! request waits. The upload's own format (`Content-Type`) is [`super::content_type`]'s.

use std::time::Duration;

use axum::http::{HeaderMap, StatusCode, header};

use crate::formats::MeshFormat;
use crate::pipeline::Representation;
use crate::pipeline::complex::complex_not_acceptable;
use crate::pipeline::field::{FieldFormat, field_not_acceptable, field_representations};
use crate::pipeline::operators::operator_not_acceptable;
use crate::pipeline::smooth::smooth_not_acceptable;
use crate::service::problem::Problem;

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
    negotiate(headers, &CURVATURE_OFFERS).or_refuse(Representation::Json, not_acceptable)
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
    negotiate(headers, offers).or_refuse(Representation::Json, || {
        complex_not_acceptable(smooth).into()
    })
}

/// The mesh formats a smoothing result is offered in, by media type, GLB (the default) first:
/// each format's own type (what the response's `Content-Type` says), then the other upload
/// types of [`super::content_type::UPLOAD_TYPES`] that name it. glTF JSON is not offered (GLB
/// is).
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
    negotiate(headers, offers)
        .or_refuse(MeshFormat::Glb, || {
            smooth_not_acceptable(input_format).into()
        })
        .map(Representation::Mesh)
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
    negotiate(headers, &offers)
        .or_refuse(offered[0], || field_not_acceptable(smooth, format).into())
}

/// The operators route's representations, the default first: MatrixMarket (also for
/// `text/plain`, and so for `*/*` and `text/*`), scipy's CSR `.npz` (`application/zip` is its
/// other name; the first `application/` offer, so `application/*` gets it) and COO JSON.
const OPERATOR_OFFERS: [(&str, Representation); 5] = [
    ("text/x-matrix-market", Representation::MatrixMarket),
    ("text/plain", Representation::MatrixMarket),
    ("application/x-npz", Representation::Npz),
    ("application/zip", Representation::Npz),
    ("application/json", Representation::Json),
];

/// Chooses an operator's representation from `Accept` ([`negotiate`] over
/// [`OPERATOR_OFFERS`]; a missing header means MatrixMarket).
pub fn choose_operator_representation(headers: &HeaderMap) -> Result<Representation, Problem> {
    negotiate(headers, &OPERATOR_OFFERS).or_refuse(Representation::MatrixMarket, || {
        operator_not_acceptable().into()
    })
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

impl<R> Accepted<R> {
    /// The best offer, or the route's `default` without an `Accept` header, or the route's
    /// 406 (`refused`) when nothing on offer is acceptable.
    pub fn or_refuse(self, default: R, refused: impl FnOnce() -> Problem) -> Result<R, Problem> {
        match self {
            Accepted::Absent => Ok(default),
            Accepted::Best(r) => Ok(r),
            Accepted::Nothing => Err(refused()),
        }
    }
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
        // `POST /v1/curvature`'s choice for each `Accept`, wildcards and q-values included
        // (`None`: nothing acceptable).
        use Representation::{Glb, Json, Npz};
        for (accept, expected) in [
            ("*/*", Some(Json)),
            ("application/x-npz", Some(Npz)),
            ("application/json;q=0.5, model/gltf-binary", Some(Glb)),
            ("model/gltf-binary;q=0, */*;q=0.1", Some(Json)),
            ("text/html", None),
            ("application/*", Some(Json)),
            ("model/*", Some(Glb)),
            ("application/*, application/json;q=0", Some(Npz)),
            ("*/*;q=0.5, model/gltf-binary;Q=0.6", Some(Glb)),
            // q above 1.
            ("application/x-npz;q=2", None),
            ("*/json, text/*", None),
        ] {
            let chosen = choose_representation(&headers(&[("accept", accept)])).ok();
            assert_eq!(chosen, expected, "{accept}");
        }
        let p = preferences(&headers(&[("prefer", "respond-async, wait=7")]));
        assert!(p.respond_async);
        assert_eq!(p.wait, Some(Duration::from_secs(7)));
    }

    /// One negotiation for every route: `type/*`, `*/*`, q-values and the most specific
    /// range's q, with the same ties (the curvature route's cases are in `accept_and_prefer`).
    #[test]
    fn wildcards_and_q_values_on_every_route() {
        let accept = |v: &'static str| headers(&[("accept", v)]);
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
        // The field routes: `Accept`, smoothing or not, and the input's format.
        for (v, smooth, format, expected) in [
            (
                "application/*",
                false,
                FieldFormat::Npy,
                Some(Representation::Json),
            ),
            (
                "application/*;q=0.4, application/x-npz",
                false,
                FieldFormat::Png,
                Some(Representation::Npz),
            ),
            (
                "application/*",
                true,
                FieldFormat::Json,
                Some(Representation::Json),
            ),
            ("image/*", true, FieldFormat::Png, Some(Representation::Png)),
            ("image/*", true, FieldFormat::Npy, None),
        ] {
            let chosen = choose_field_representation(&accept(v), smooth, format).ok();
            assert_eq!(chosen, expected, "{v} {smooth} {format:?}");
        }
        // The operators route: MatrixMarket for everything textual or unspecified.
        let operator = |v| choose_operator_representation(&accept(v)).ok();
        for (v, expected) in [
            ("*/*", Some(Representation::MatrixMarket)),
            ("text/*", Some(Representation::MatrixMarket)),
            ("text/plain", Some(Representation::MatrixMarket)),
            ("application/*", Some(Representation::Npz)),
            ("application/zip", Some(Representation::Npz)),
            ("application/json", Some(Representation::Json)),
            ("model/gltf-binary", None),
        ] {
            assert_eq!(operator(v), expected, "{v}");
        }
        // No header: each route's default.
        assert_eq!(
            negotiate(&HeaderMap::new(), &CURVATURE_OFFERS),
            Accepted::Absent
        );
    }
}
