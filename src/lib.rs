//! articulate: Contextual Prior Prediction (CPP) for articulated-object interaction.
//!
//! A simulated robot opens sliders and doors it has never seen, by learning from images which
//! actions are likely to work. Modules follow the domain:
//!
//! - [`fsutil`], [`linalg`], [`raster`], [`stats`]: the bottom layer (atomic writes, vector
//!   kernels, RGB images, quantiles);
//! - [`config`]: every number of the reference system, in one serde struct;
//! - [`mechanism`]: busyboxes with one slider or door, drawn from a seed;
//! - [`action`]: parameterised prismatic / revolute actions and their trajectories;
//! - [`sim`]: the one simulation core (rapier), steppable one physics step at a time;
//! - [`urdf`]: a busybox as URDF, for PyBullet and MuJoCo;
//! - [`render`]: offscreen context images through the reference camera (bevy / wgpu);
//! - [`gp`]: exact GP regression with a prior mean, and GP-UCB acquisition search;
//! - [`prior`]: the CPP network (tch) that predicts reward from image and action;
//! - [`agent`]: Random, GP-UCB, CPP and NN-only agents on one step API;
//! - [`episode`]: test → stop → explore, the one episode state machine evaluation and explorer drive;
//! - [`experiment`]: data collection, evaluation and the paper's protocol;
//! - [`explorer`]: the interactive 3D explorer (bevy + egui), windowed or headless.

pub mod action;
pub mod agent;
pub mod config;
pub mod episode;
pub mod experiment;
pub mod explorer;
pub mod fsutil;
pub mod gp;
pub mod host;
pub mod linalg;
pub mod mechanism;
pub mod prior;
pub mod raster;
pub mod render;
pub mod sim;
pub mod stats;
pub mod urdf;

/// Git hash of the build, recorded in results and checkpoints.
pub const GIT_HASH: &str = env!("ARTICULATE_GIT_HASH");

#[cfg(test)]
mod architecture_test;
