//! What the explorer opens ([`ExplorerOptions`]) and why it could not ([`ExplorerError`]).

use super::fault::Fault;
use super::record;
use crate::agent::AgentKind;
use crate::config::Config;
use crate::mechanism::MechanismKind;
use std::path::PathBuf;

/// Why the explorer could not start.
#[derive(Debug, thiserror::Error)]
pub enum ExplorerError {
    #[error(
        "no display found (DISPLAY and WAYLAND_DISPLAY are unset). Run it under a virtual display \
         (`xvfb-run -s \"-screen 0 1280x720x24\" articulate explore`) or headless \
         (`articulate explore --headless --steps 5 --screenshots screenshots/`)"
    )]
    NoDisplay,
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Raster(#[from] crate::raster::RasterError),
    #[error("cannot write screenshots to {path}: {cause}")]
    Screenshots { path: String, cause: std::io::Error },
    #[error(transparent)]
    Session(Fault),
    #[error("cannot serialise session.json: {0}")]
    SessionJson(serde_json::Error),
    #[error(transparent)]
    Record(#[from] record::RecordError),
}

/// What to open.
#[derive(Debug, Clone)]
pub struct ExplorerOptions {
    pub config: Config,
    pub domain: MechanismKind,
    pub seed: u64,
    pub agent: AgentKind,
    pub prior: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    /// Start stepping the agent at once.
    pub play: bool,
    /// Open with the key-help overlay shown (F1 toggles it).
    pub help: bool,
    /// Start the GP-UCB and Random comparison runs for the convergence plot at once.
    pub compare: bool,
    /// Headless: record the whole session as an animated GIF here.
    pub gif: Option<PathBuf>,
    /// A second prior to compare with (its map, and its CPP run when comparing).
    pub prior_b: Option<PathBuf>,
    /// Open with the simulated true reward map shown.
    pub true_map: bool,
    /// Open the 3D view in the realistic style.
    pub realistic: bool,
    /// Window: record from the start until the episode ends, as a GIF here.
    pub record: Option<PathBuf>,
    /// Run this closed loop live (`--continual FILE`) on `domain`.
    pub continual: Option<crate::experiment::continual::ContinualConfig>,
    /// Start the closed loop in fast-forward.
    pub fast: bool,
}

/// Whether a window can be opened at all.
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|v| !v.is_empty()) || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|v| !v.is_empty())
}
