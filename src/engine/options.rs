//! The names of the engine's option enums: one vocabulary for the HTTP query, the CLI's flags
//! and the docs. Each enum has its `NAMES` (in the order the docs list them), `name()` and a
//! `FromStr` whose error says what was expected (`expected implicit or anisotropic, got 'x'`);
//! the service's query parser and clap both parse through it, and defaults stay each type's
//! `Default`.

use std::fmt;
use std::str::FromStr;

use crate::engine::estimators::Estimator;
use crate::engine::geometry::AreaKind;
use crate::engine::linalg::cg::CgParams;
use crate::engine::mesh::WeldMode;
use crate::engine::nd::{EdgeIndicator, FlowMethod, StoppingFunction};
use crate::engine::smoothing::{MeshSolver, Mollifier, SmoothMethod};

/// `"a, b or c"`.
fn alternatives(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_string(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

/// The error of a name that is none of `names`.
pub(crate) fn unknown(names: &[&str], got: &str) -> String {
    format!("expected {}, got '{got}'", alternatives(names))
}

/// Implements `NAMES`, `name()`, `FromStr` and `Display` for an enum of named choices. A
/// variant with a field names the value it parses to, `Variant(value) => "name"`. Also used by
/// the formats' own option enums (the plot's colormap and material).
macro_rules! named_options {
    ($type:ty { $($variant:ident $(($value:expr))? => $name:literal),+ $(,)? }) => {
        impl $type {
            /// Every accepted name, in the docs' order.
            pub const NAMES: &'static [&'static str] = &[$($name),+];

            /// The name in queries, flags and results.
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant { .. } => $name),+
                }
            }
        }

        impl ::std::str::FromStr for $type {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($name => Ok(Self::$variant $(($value))?),)+
                    _ => Err($crate::engine::options::unknown(Self::NAMES, s)),
                }
            }
        }

        impl ::std::fmt::Display for $type {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}
pub(crate) use named_options;

named_options!(Estimator {
    Meyer => "meyer",
    Rusinkiewicz => "rusinkiewicz",
    Jet => "jet",
    Icc => "icc",
});
named_options!(SmoothMethod { Implicit => "implicit", Anisotropic => "anisotropic" });
named_options!(Mollifier { GuidedNormals => "guided", Linear => "linear" });
named_options!(AreaKind { Mixed => "mixed", Voronoi => "voronoi", Barycentric => "barycentric" });
named_options!(FlowMethod { Isotropic => "isotropic", Anisotropic => "anisotropic" });
named_options!(StoppingFunction { Tukey => "tukey", PeronaMalik => "perona_malik" });
named_options!(EdgeIndicator {
    Auto => "auto",
    ValueGradient => "value_gradient",
    MeanCurvature => "mean_curvature",
});

// `iterative` takes the default [`CgParams`].
named_options!(MeshSolver {
    Auto => "auto",
    Direct => "direct",
    Iterative(CgParams::default()) => "iterative",
});

/// `exact`, `none`, or a positive, finite distance in mesh units.
impl FromStr for WeldMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "exact" => Ok(WeldMode::Exact),
            "none" => Ok(WeldMode::None),
            _ => match s.parse::<f64>() {
                Ok(d) if d > 0.0 && d.is_finite() => Ok(WeldMode::Tolerance(d)),
                _ => Err(format!(
                    "expected exact, none or a positive distance, got '{s}'"
                )),
            },
        }
    }
}

impl fmt::Display for WeldMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WeldMode::Exact => f.write_str("exact"),
            WeldMode::None => f.write_str("none"),
            WeldMode::Tolerance(d) => write!(f, "{d}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_errors_list_them() {
        for &n in SmoothMethod::NAMES {
            assert_eq!(n.parse::<SmoothMethod>().unwrap().name(), n);
        }
        for &n in MeshSolver::NAMES {
            assert_eq!(n.parse::<MeshSolver>().unwrap().name(), n);
        }
        for &n in AreaKind::NAMES {
            assert_eq!(n.parse::<AreaKind>().unwrap().to_string(), n);
        }
        assert_eq!(
            "x".parse::<MeshSolver>().unwrap_err(),
            "expected auto, direct or iterative, got 'x'"
        );
        assert_eq!(
            "x".parse::<SmoothMethod>().unwrap_err(),
            "expected implicit or anisotropic, got 'x'"
        );
        assert_eq!("1e-6".parse::<WeldMode>(), Ok(WeldMode::Tolerance(1e-6)));
        assert!("0".parse::<WeldMode>().is_err());
        assert!("-1".parse::<WeldMode>().is_err());
        for &n in Estimator::NAMES {
            assert_eq!(n.parse::<Estimator>().unwrap().name(), n);
        }
        assert_eq!(
            "x".parse::<Estimator>().unwrap_err(),
            "expected meyer, rusinkiewicz, jet or icc, got 'x'"
        );
        assert_eq!(Estimator::default().name(), "meyer");
        assert_eq!(SmoothMethod::default().name(), "implicit");
        assert_eq!(Mollifier::default().name(), "guided");
    }
}
