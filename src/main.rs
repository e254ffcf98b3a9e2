//! The `beltrami` binary: see [`beltrami::cli`].

fn main() -> std::process::ExitCode {
    beltrami::cli::main()
}
