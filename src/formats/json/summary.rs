//! The `summary` of a curvature result, typed: built from one analysis, added up over the
//! meshes of a glTF document ([`ResultSummary::merge`]), written in its documented key order
//! ([`ResultSummary::write_json`]) or as a JSON value ([`ResultSummary::to_value`], whose
//! object keys serde_json sorts, as the glTF result has always written them).

use serde_json::{Map, Value, json};

use crate::engine::CurvatureAnalysis;
use crate::engine::estimators::EstimatorSummary;
use crate::engine::geometry::AreaKind;
use crate::engine::status::VertexStatus;
use crate::formats::json::values::push_number;

/// The summary's integer counts, in the order they are written.
pub const COUNT_NAMES: [&str; 12] = [
    "welded_vertex_count",
    "merged_vertices",
    "collapsed_faces",
    "degenerate_faces",
    "edges",
    "boundary_edges",
    "boundary_loops",
    "components",
    "non_manifold_edges",
    "non_manifold_vertices",
    "inconsistent_edges",
    "isolated_vertices",
];

/// One mesh's (or a document's added-up) summary. A total that is not finite (a
/// `gauss_bonnet_residual` on a non-manifold mesh, an overflow) is NaN here and `null` in JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultSummary {
    /// Mesh units squared.
    pub total_area: f64,
    pub euler_characteristic: i64,
    /// Radians.
    pub total_gaussian_curvature: f64,
    /// Radians.
    pub total_boundary_turning: f64,
    /// Radians; NaN where Gauss-Bonnet does not apply.
    pub gauss_bonnet_residual: f64,
    /// Mesh units.
    pub mean_edge_length: f64,
    pub area_kind: AreaKind,
    /// The counts of [`COUNT_NAMES`], in that order.
    pub counts: [usize; 12],
    /// Input vertices by primary status (`VertexStatus::NAMES`, then `ok`).
    pub status_counts: Vec<usize>,
    /// Input vertices carrying each flag (`VertexStatus::NAMES`).
    pub flag_counts: Vec<usize>,
    /// The neighbourhood estimator's summary (`summary.estimator`); `None` for the paper's
    /// operator (`?estimator=meyer`, the default), whose result is what it always was.
    pub estimator: Option<EstimatorSummary>,
}

impl ResultSummary {
    /// The summary of one analysis, its vertex counts over the input vertices.
    pub fn of(analysis: &CurvatureAnalysis, area_kind: AreaKind) -> Self {
        let s = &analysis.summary;
        let t = &s.topology;
        let (status_counts, flag_counts) = status_counts(
            (0..analysis.input_vertex_count())
                .map(|v| analysis.vertices.status[analysis.welded_vertex(v)]),
        );
        Self {
            total_area: s.total_area,
            euler_characteristic: s.euler_characteristic,
            total_gaussian_curvature: s.total_gaussian_curvature,
            total_boundary_turning: s.total_boundary_turning,
            gauss_bonnet_residual: s.gauss_bonnet_residual.unwrap_or(f64::NAN),
            mean_edge_length: s.mean_edge_length,
            area_kind,
            counts: [
                analysis.welded.mesh.vertex_count(),
                analysis.welded.merged_vertices,
                analysis.welded.collapsed_faces.len(),
                s.degenerate_faces,
                t.edges,
                t.boundary_edges,
                t.boundary_loops,
                t.components,
                t.non_manifold_edges,
                t.non_manifold_vertices,
                t.inconsistent_edges,
                t.isolated_vertices,
            ],
            status_counts,
            flag_counts,
            estimator: analysis.estimator.clone(),
        }
    }

    fn edges(&self) -> usize {
        self.counts[4]
    }

    /// Adds `other` (a disjoint surface) to this summary: totals and counts add (so the
    /// Gauss-Bonnet residual, additive over disjoint surfaces, adds, and is NaN if either is);
    /// `mean_edge_length` is the mean weighted by edge count; `area_kind` stays.
    pub fn merge(&mut self, other: &ResultSummary) {
        let (ea, eb) = (self.edges() as f64, other.edges() as f64);
        self.mean_edge_length = if self.mean_edge_length.is_finite()
            && other.mean_edge_length.is_finite()
            && ea + eb > 0.0
        {
            (self.mean_edge_length * ea + other.mean_edge_length * eb) / (ea + eb)
        } else {
            f64::NAN
        };
        self.total_area += other.total_area;
        self.euler_characteristic += other.euler_characteristic;
        self.total_gaussian_curvature += other.total_gaussian_curvature;
        self.total_boundary_turning += other.total_boundary_turning;
        self.gauss_bonnet_residual += other.gauss_bonnet_residual;
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        for (a, b) in self.status_counts.iter_mut().zip(&other.status_counts) {
            *a += b;
        }
        for (a, b) in self.flag_counts.iter_mut().zip(&other.flag_counts) {
            *a += b;
        }
        if let (Some(mine), Some(theirs)) = (&mut self.estimator, &other.estimator) {
            mine.merge(theirs, (ea, eb));
        }
    }

    /// The totals by name, in the written order.
    fn totals(&self) -> [(&'static str, f64); 4] {
        [
            ("total_area", self.total_area),
            ("total_gaussian_curvature", self.total_gaussian_curvature),
            ("total_boundary_turning", self.total_boundary_turning),
            ("gauss_bonnet_residual", self.gauss_bonnet_residual),
        ]
    }

    /// The JSON object in its documented key order: `total_area`, `euler_characteristic`,
    /// `total_gaussian_curvature`, `total_boundary_turning`, `gauss_bonnet_residual`,
    /// `mean_edge_length`, `area_kind`, the [`COUNT_NAMES`], `status_counts`, `flag_counts`.
    pub fn write_json(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(1024);
        let key = |out: &mut Vec<u8>, name: &str| {
            out.push(if out.is_empty() { b'{' } else { b',' });
            out.push(b'"');
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(b"\":");
        };
        let totals = self.totals();
        key(&mut out, totals[0].0);
        push_number(&mut out, totals[0].1);
        key(&mut out, "euler_characteristic");
        out.extend_from_slice(self.euler_characteristic.to_string().as_bytes());
        for (name, value) in &totals[1..] {
            key(&mut out, name);
            push_number(&mut out, *value);
        }
        key(&mut out, "mean_edge_length");
        push_number(&mut out, self.mean_edge_length);
        key(&mut out, "area_kind");
        out.extend_from_slice(format!("\"{}\"", self.area_kind.name()).as_bytes());
        for (name, value) in COUNT_NAMES.iter().zip(&self.counts) {
            key(&mut out, name);
            out.extend_from_slice(value.to_string().as_bytes());
        }
        let (primary, flags) = counts_json(&self.status_counts, &self.flag_counts);
        key(&mut out, "status_counts");
        out.extend_from_slice(&primary);
        key(&mut out, "flag_counts");
        out.extend_from_slice(&flags);
        if let Some(e) = &self.estimator {
            key(&mut out, "estimator");
            serde_json::to_writer(&mut out, &estimator_value(e))
                .expect("writing to memory does not fail");
        }
        out.push(b'}');
        out
    }

    /// The summary as a JSON value (an object, keys sorted by serde_json; non-finite totals
    /// `null`).
    pub fn to_value(&self) -> Value {
        let number = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let mut m = Map::new();
        for (name, value) in self.totals() {
            m.insert(name.into(), number(value));
        }
        m.insert(
            "euler_characteristic".into(),
            json!(self.euler_characteristic),
        );
        m.insert("mean_edge_length".into(), number(self.mean_edge_length));
        m.insert("area_kind".into(), json!(self.area_kind.name()));
        for (name, value) in COUNT_NAMES.iter().zip(&self.counts) {
            m.insert((*name).into(), json!(value));
        }
        let names = status_names();
        let object = |counts: &[usize]| {
            Value::Object(
                names
                    .iter()
                    .zip(counts)
                    .enumerate()
                    .filter(|&(k, _)| listed(k, counts))
                    .map(|(_, (n, c))| ((*n).to_string(), json!(c)))
                    .collect(),
            )
        };
        m.insert("status_counts".into(), object(&self.status_counts));
        m.insert("flag_counts".into(), object(&self.flag_counts));
        if let Some(e) = &self.estimator {
            m.insert("estimator".into(), estimator_value(e));
        }
        Value::Object(m)
    }
}

/// `summary.estimator`: the estimator's name, the radius in units of `h` (`radius_h`) and in
/// mesh units (`radius`), `h` (the mean edge length) and the neighbourhood sizes over the
/// vertices it computed (`neighbourhood`: `unit`, `min`, `median`, `max`; sizes `null` when
/// it computed none).
fn estimator_value(e: &EstimatorSummary) -> Value {
    let number = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let sizes = e.neighbourhood_sizes();
    json!({
        "name": e.estimator.name(),
        "radius_h": number(e.radius_in_h),
        "radius": number(e.radius()),
        "h": number(e.mean_edge_length),
        "neighbourhood": {
            "unit": e.estimator.neighbourhood_unit(),
            "min": sizes.map(|s| s.0),
            "median": sizes.map(|s| s.1),
            "max": sizes.map(|s| s.2),
        },
    })
}

/// The status names of the counts: every flag's, then `ok`.
fn status_names() -> Vec<&'static str> {
    VertexStatus::NAMES
        .iter()
        .map(|(_, n)| *n)
        .chain(["ok"])
        .collect()
}

/// Whether entry `k` of a `status_counts` or `flag_counts` (indexed like [`status_names`]) is
/// written: always, but for the flags of [`VertexStatus::LISTED_WHEN_PRESENT`] at count 0.
fn listed(k: usize, counts: &[usize]) -> bool {
    VertexStatus::NAMES
        .get(k)
        .is_none_or(|(flag, _)| !VertexStatus::LISTED_WHEN_PRESENT.contains(*flag) || counts[k] > 0)
}

/// Vertices by primary status (every status, then `ok`) and by flag.
pub fn status_counts(statuses: impl Iterator<Item = VertexStatus>) -> (Vec<usize>, Vec<usize>) {
    let mut primary = vec![0usize; VertexStatus::NAMES.len() + 1];
    let mut flags = vec![0usize; VertexStatus::NAMES.len()];
    for status in statuses {
        let first = VertexStatus::NAMES
            .iter()
            .position(|(f, _)| status.contains(*f))
            .unwrap_or(VertexStatus::NAMES.len());
        primary[first] += 1;
        for (k, (f, _)) in VertexStatus::NAMES.iter().enumerate() {
            flags[k] += status.contains(*f) as usize;
        }
    }
    (primary, flags)
}

/// The summary's `status_counts` (vertices by primary status, every status named; they add up
/// to the vertex count) and `flag_counts` (vertices carrying each flag) objects.
pub fn status_counts_json(statuses: impl Iterator<Item = VertexStatus>) -> (Vec<u8>, Vec<u8>) {
    let (primary, flags) = status_counts(statuses);
    counts_json(&primary, &flags)
}

/// The `status_counts` and `flag_counts` objects of [`status_counts`]' counts.
pub fn counts_json(primary: &[usize], flags: &[usize]) -> (Vec<u8>, Vec<u8>) {
    let names = status_names();
    let object = |counts: &[usize]| {
        let mut o = vec![b'{'];
        for (k, c) in counts.iter().enumerate() {
            if !listed(k, counts) {
                continue;
            }
            if o.len() > 1 {
                o.push(b',');
            }
            o.extend_from_slice(format!("\"{}\":{c}", names[k]).as_bytes());
        }
        o.push(b'}');
        o
    };
    (object(primary), object(flags))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::shapes::octahedron_sphere;
    use crate::engine::{AnalysisParams, analyze_curvature};

    /// The typed merge gives what the old JSON merge by key name gave: totals and counts
    /// added, the edge-weighted mean edge length, NaN (null) residuals kept null.
    #[test]
    fn merge_adds_totals_and_weights_the_mean_edge_length() {
        let a = analyze_curvature(octahedron_sphere(1), &AnalysisParams::default()).unwrap();
        let b = analyze_curvature(octahedron_sphere(2), &AnalysisParams::default()).unwrap();
        let (sa, sb) = (
            ResultSummary::of(&a, AreaKind::Mixed),
            ResultSummary::of(&b, AreaKind::Mixed),
        );
        let mut m = sa.clone();
        m.merge(&sb);
        assert_eq!(m.total_area, sa.total_area + sb.total_area);
        assert_eq!(m.euler_characteristic, 4);
        assert_eq!(m.counts[4], sa.counts[4] + sb.counts[4]);
        let (ea, eb) = (sa.counts[4] as f64, sb.counts[4] as f64);
        let mean = (sa.mean_edge_length * ea + sb.mean_edge_length * eb) / (ea + eb);
        assert_eq!(m.mean_edge_length, mean);
        assert_eq!(
            m.status_counts.iter().sum::<usize>(),
            a.input_vertex_count() + b.input_vertex_count()
        );
        let mut non_manifold = sb.clone();
        non_manifold.gauss_bonnet_residual = f64::NAN;
        m.merge(&non_manifold);
        assert_eq!(m.to_value()["gauss_bonnet_residual"], Value::Null);
        // The written object and the value agree, key order aside.
        let written: Value = serde_json::from_slice(&sa.write_json()).unwrap();
        assert_eq!(written, sa.to_value());
    }
}
