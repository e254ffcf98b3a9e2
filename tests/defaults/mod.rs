//! The defaults the OpenAPI document states are the options' own `Default`s: one source for the
//! query parser, the CLI's flags and the docs.

use std::str::FromStr;

use beltrami::engine::geometry::AreaKind;
use beltrami::engine::mesh::WeldMode;
use beltrami::engine::nd::{
    EdgeIndicator, EdgeThreshold, FlowMethod, FlowParams, OperatorUpdate, StoppingFunction,
    ValueScale,
};
use beltrami::engine::smoothing::{MeshSolver, Mollifier, SmoothMethod};
use beltrami::formats::gltf::PlotMaterial;
use beltrami::formats::npy::Layout;
use beltrami::pipeline::field::{FieldCurvatureJobParams, FieldSmoothJobParams};
use beltrami::pipeline::operators::{OperatorMatrix, OperatorsJobParams};
use beltrami::pipeline::{CurvatureJobParams, SmoothJobParams};
use serde_json::Value;

/// `route`'s query parameter `name`'s default in the committed OpenAPI document.
fn documented(route: &str, name: &str) -> Value {
    let doc: Value = serde_json::from_str(include_str!("../../openapi/openapi.json")).unwrap();
    let parameters = doc["paths"][route]["post"]["parameters"]
        .as_array()
        .unwrap_or_else(|| panic!("{route} has no parameters"));
    parameters
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("{route} has no parameter {name}"))["schema"]["default"]
        .clone()
}

/// A documented name, parsed by the option's own `FromStr`.
fn named<T: FromStr>(route: &str, name: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    let value = documented(route, name);
    let text = value
        .as_str()
        .unwrap_or_else(|| panic!("{route} {name}: {value} is not a name"));
    text.parse().unwrap()
}

fn number(route: &str, name: &str) -> f64 {
    documented(route, name).as_f64().unwrap()
}

fn boolean(route: &str, name: &str) -> bool {
    documented(route, name).as_bool().unwrap()
}

#[test]
fn curvature_defaults_are_the_documented_ones() {
    let d = CurvatureJobParams::default();
    let route = "/v1/curvature";
    assert_eq!(documented(route, "color_by"), d.color_by.name());
    assert_eq!(
        named::<PlotMaterial>(route, "plot_material"),
        d.plot_material
    );
    // The colormap's default is by quantity: none is stated, none is set.
    assert_eq!(documented(route, "colormap"), Value::Null);
    assert_eq!(d.colormap, None);
    assert_eq!(named::<WeldMode>(route, "weld"), d.weld);
    assert_eq!(named::<AreaKind>(route, "area"), d.area);
}

#[test]
fn operator_defaults_are_the_documented_ones() {
    let d = OperatorsJobParams::default();
    let route = "/v1/operators";
    assert_eq!(named::<OperatorMatrix>(route, "matrix"), d.matrix);
    assert_eq!(named::<AreaKind>(route, "area"), d.area);
    assert_eq!(named::<WeldMode>(route, "weld"), d.weld);
}

#[test]
fn smoothing_defaults_are_the_documented_ones() {
    let d = SmoothJobParams::default();
    let (s, route) = (&d.smooth, "/v1/smooth");
    assert_eq!(named::<SmoothMethod>(route, "method"), s.method);
    assert_eq!(number(route, "steps"), f64::from(s.steps));
    assert_eq!(number(route, "time_step"), s.time_step);
    assert_eq!(number(route, "threshold"), s.weights.threshold);
    assert_eq!(number(route, "min_weight"), s.weights.min_weight);
    assert_eq!(number(route, "mollify"), s.weights.mollify);
    assert_eq!(named::<Mollifier>(route, "mollifier"), s.weights.mollifier);
    assert_eq!(boolean(route, "rebuild_operator"), s.rebuild_operator);
    assert_eq!(boolean(route, "preserve_volume"), s.preserve_volume);
    assert_eq!(boolean(route, "fix_boundary"), s.fix_boundary);
    assert_eq!(boolean(route, "straighten_features"), s.straighten_features);
    assert_eq!(named::<MeshSolver>(route, "solver"), s.solver);
    assert_eq!(named::<WeldMode>(route, "weld"), d.weld);
}

#[test]
fn field_defaults_are_the_documented_ones() {
    let curvature = FieldCurvatureJobParams::default();
    let smooth = FieldSmoothJobParams {
        flow: FlowParams::for_method(FlowMethod::default()),
        ..FieldSmoothJobParams::default()
    };
    for (route, input) in [
        ("/v1/fields/curvature", &curvature.input),
        ("/v1/fields/smooth", &smooth.input),
    ] {
        assert_eq!(named::<Layout>(route, "layout"), input.layout);
        assert_eq!(number(route, "spacing"), input.grid.spacing);
        assert_eq!(documented(route, "value_scale"), "auto");
        let ValueScale::Range { spacings } = input.grid.value_scale else {
            panic!("the default value scale is a range")
        };
        assert_eq!(number(route, "value_range"), spacings);
    }
    assert_eq!(
        named::<AreaKind>("/v1/fields/curvature", "area"),
        curvature.ring.area
    );
    let (flow, route) = (&smooth.flow, "/v1/fields/smooth");
    assert_eq!(named::<FlowMethod>(route, "method"), flow.method);
    assert_eq!(number(route, "steps"), flow.steps as f64);
    let EdgeThreshold::Relative(kappa) = flow.edge_stopping.threshold else {
        panic!("the default edge threshold is relative")
    };
    assert_eq!(number(route, "edge_threshold"), kappa);
    assert_eq!(
        named::<StoppingFunction>(route, "edge_stopping"),
        flow.edge_stopping.function
    );
    assert_eq!(
        named::<EdgeIndicator>(route, "edge_indicator"),
        flow.edge_stopping.indicator
    );
    assert_eq!(
        boolean(route, "rebuild_operator"),
        flow.operator == OperatorUpdate::EveryStep
    );
}
