//! The `beltrami` binary: the file subcommands of [`beltrami::cli`] and the service's `serve`
//! and `health`. This is the one place that sees both front ends; they never import each other.

use std::process::ExitCode;
use std::time::Duration;

use beltrami::cli::{self, CliError};
use beltrami::service::{self, ServiceConfig};
use clap::{Parser, Subcommand};

/// Discrete differential-geometry operators (Meyer et al. 2002).
#[derive(Parser, Debug)]
#[command(name = "beltrami", version)]
struct Beltrami {
    /// Without a subcommand, `beltrami` runs the service (`serve` with its defaults and the
    /// `BELTRAMI_*` environment), so that plain `cargo run --release` starts it.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    #[command(flatten)]
    File(cli::Command),
    /// Runs the HTTP service (flags or `BELTRAMI_*` variables; see `beltrami serve --help`).
    Serve(ServiceConfig),
    /// Exits 0 if `URL/healthz` answers 200 (plain HTTP; for container health checks).
    Health {
        /// Base URL of the service, e.g. `http://127.0.0.1:8080`.
        #[arg(default_value = "http://127.0.0.1:8080")]
        url: String,
    },
}

/// `serve`'s configuration from the environment alone.
#[derive(Parser, Debug)]
struct ServeDefaults {
    #[command(flatten)]
    config: ServiceConfig,
}

fn main() -> ExitCode {
    let command = Beltrami::parse()
        .command
        .unwrap_or_else(|| Command::Serve(ServeDefaults::parse_from(["beltrami"]).config));
    let result = match command {
        Command::File(command) => command.run(),
        Command::Serve(config) => service::serve_main(config).map_err(|e| CliError {
            message: format!("serve: {e}"),
            status: 1,
        }),
        Command::Health { url } => {
            service::health::check(&url, Duration::from_secs(5)).map_err(|e| CliError {
                message: format!("health: {e}"),
                status: 1,
            })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("beltrami: {}", e.message);
            ExitCode::from(e.status)
        }
    }
}
