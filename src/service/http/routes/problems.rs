//! The problem answers (`application/problem+json`) each job route documents beside
//! [`super::submit::JobResponses`]: one `utoipa::IntoResponses` enum per route, declared by
//! [`problem_responses!`] so that only what differs (a status, its variant name and the
//! route's own description of that status) is written per route.

/// Declares a `utoipa::IntoResponses` enum of problem answers, for a route's
/// `#[utoipa::path(responses(JobResponses, Name, ...))]`: each `status Variant: "description"`
/// becomes a response of that status whose body is a [`crate::service::problem::ProblemSchema`]
/// of type [`crate::service::problem::PROBLEM_JSON`].
macro_rules! problem_responses {
    ($(#[$meta:meta])* $name:ident { $($status:tt $variant:ident: $description:tt,)+ }) => {
        $(#[$meta])*
        #[derive(utoipa::IntoResponses)]
        #[allow(dead_code)] // documents the answers; the pipeline's rejections write them
        pub enum $name {
            $(
                #[response(
                    status = $status,
                    description = $description,
                    content_type = $crate::service::problem::PROBLEM_JSON
                )]
                $variant($crate::service::problem::ProblemSchema),
            )+
        }
    };
}

pub(super) use problem_responses;
