//! The interactive explorer: a bevy + egui app over the same simulation core, agents, GP and
//! rendering as batch work, in a window or headless.
//!
//! The GUI observes [`state::ExplorerState`] and sends it [`requests::Request`]s; physics
//! advances through [`crate::sim::Interaction::step`] at the chosen speed; heatmap grids are
//! computed on the async compute pool and drawn by `shaders/heatmap.wgsl`.
//!
//! Modules, each importing only from those above it in this list:
//!
//! | module | its job |
//! |---|---|
//! | `fault`, `record`, `on_demand` | errors the explorer shows; GIF recording; cameras that render on demand |
//! | `heatmap`, `truth` | the maps' grid jobs, texture and shader; the simulated true map |
//! | `requests` | [`requests::Request`] and the queue the GUI and keys push to |
//! | `state` | [`state::ExplorerState`]: the episode, animation, playback and view; applies requests |
//! | `session` | the session as data (`session.json`) |
//! | `continual` | `--continual`: the closed loop's stream shown live, retrains on threads |
//! | `convergence` | the comparison runs (GP-UCB, Random, prior B) and the convergence plot |
//! | `camera`, `realistic_view`, `view`, `gripper` | cameras (3D, egui, on demand, orbit); the 3D scene (reference or realistic style, the gripper) and the context view |
//! | `frame_time`, `maps`, `prior_cache` | systems: frame time; keeping the maps current; loading and encoding priors |
//! | `keys`, `ui` | the input and the panels: they read the state and send requests |
//! | `launch`, `plugin` | options and errors; the plugins and the frame's order |
//! | `windowed`, `headless` | the two apps |

pub mod fault;
pub mod on_demand;
pub mod record;

pub mod heatmap;
pub mod truth;

pub mod requests;
pub mod state;

pub mod session;

pub mod continual;

pub mod convergence;

pub mod camera;
pub mod gripper;
pub mod realistic_view;
pub mod view;

mod frame_time;
mod maps;
mod prior_cache;

mod keys;
mod ui;

mod launch;
mod plugin;

mod headless;
mod windowed;

pub use headless::{HeadlessReport, run_headless};
pub use launch::{ExplorerError, ExplorerOptions, display_available};
pub use plugin::{ExplorerPlugin, ExplorerSet};
pub use windowed::run_windowed;
