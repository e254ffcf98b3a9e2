//! The query parsers of the job routes, one file per route: each reads the query string's
//! `(key, value)` pairs ([`query_parameters`]) into the pipeline's typed parameters, through
//! the options' own `FromStr` and the parameters' `validate`, and answers 400 naming the
//! parameter otherwise. The scalar parsers all of them share are in [`values`].

mod curvature;
mod fields;
mod operators;
mod smooth;
mod values;

pub use self::curvature::job_params;
pub use self::fields::{field_curvature_params, field_smooth_params};
pub use self::operators::operator_params;
pub use self::smooth::smooth_params;
pub use self::values::{BOOLEAN_SPELLINGS, query_parameters};
