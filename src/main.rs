//! The `beltrami` binary: see [`beltrami::cli`].

/// The system allocator, or with `BELTRAMI_LARGE_PAGES=1` large arrays on transparent huge
/// pages: see [`beltrami::large_pages`].
#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOCATOR: beltrami::large_pages::LargePageAlloc = beltrami::large_pages::LargePageAlloc;

fn main() -> std::process::ExitCode {
    beltrami::cli::main()
}
