//! The `articulate` binary: sets up the process (runtime folder, logging) and hands the
//! command line to [`cli`].

mod bench;
mod cli;

use clap::Parser;

fn main() {
    private_runtime_dir();
    init_logging();
    if let Err(e) = cli::Cli::parse().run() {
        // The last word of a failed run goes to stderr whatever the log filter says.
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}

/// Log lines through `tracing` on stderr: plain (no colour, no time) when stderr is not a
/// terminal; `ARTICULATE_LOG` sets the filter (default: `info` for ours, `warn` for bevy's
/// renderer, whose adapter and feature lines are noise on every command that renders, and
/// `error` for its adapter module: lavapipe is a software rasteriser by design here, and its
/// "only supports software rendering" warning would otherwise open every rendering command;
/// `ARTICULATE_LOG=info` shows the adapter).
const DEFAULT_LOG: &str = "info,bevy_render=warn,bevy_render::renderer=error,bevy_pbr=warn";

fn init_logging() {
    use std::io::IsTerminal;
    let filter =
        tracing_subscriber::EnvFilter::try_from_env("ARTICULATE_LOG").unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .with_level(false)
        .init();
}

/// winit and wgpu warn "XDG_RUNTIME_DIR is invalid or not set" on every render when the
/// variable is missing (a plain `cargo run`, CI): point it at the folder the Makefile uses.
fn private_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let dir = std::env::temp_dir().join("articulate-xdg");
    let made = std::fs::create_dir_all(&dir).and_then(|()| {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700))
    });
    match made {
        // SAFETY: called first thing in `main`, before any other thread exists.
        Ok(()) => unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) },
        // Logging is not up yet: this one line goes straight to stderr.
        Err(e) => eprintln!("warning: cannot make a runtime folder {}: {e}", dir.display()),
    }
}
