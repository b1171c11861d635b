//! The interactive explorer: a bevy + egui app over the same simulation core, agents, GP and
//! rendering as batch work, in a window or headless.
//!
//! The GUI observes [`state::ExplorerState`] and sends it commands; physics advances through
//! [`crate::sim::Interaction::step`] at the chosen speed; heatmap grids are computed on the
//! async compute pool and drawn by `shaders/heatmap.wgsl`.

pub mod camera;
pub mod convergence;
pub mod fault;
pub mod heatmap;
pub mod record;
pub mod session;
pub mod state;
pub mod truth;
mod ui;
pub mod view;

use crate::agent::AgentKind;
use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::PriorModel;
use bevy::camera::RenderTarget;
use bevy::prelude::*;
use bevy::window::{PresentMode, WindowResolution};
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};
use camera::{OrbitCamera, PointerOverUi, orbit_camera_system};
use fault::{Fault, PriorStage};
use heatmap::{HeatmapMaterial, HeatmapTask, HeatmapValues};
use state::ExplorerState;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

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
    /// Window: record from the start until the episode ends, as a GIF here.
    pub record: Option<PathBuf>,
}

/// Whether a window can be opened at all.
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|v| !v.is_empty()) || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|v| !v.is_empty())
}

/// The explorer's resources and systems, shared by the windowed and headless apps.
pub struct ExplorerPlugin {
    pub options: ExplorerOptions,
}

/// The order of the explorer's per-frame work: apply the GUI's requests and advance physics,
/// encode the prior, refresh the maps, pose the 3D scene, read the input, then render.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum ExplorerSet {
    Simulate,
    Prior,
    Maps,
    Scene,
    Input,
    Frame,
}

impl Plugin for ExplorerPlugin {
    fn build(&self, app: &mut App) {
        let o = &self.options;
        let mut state = ExplorerState::new(o.config.clone(), o.domain, o.seed, o.agent);
        if let Some(p) = &o.prior {
            state.prior_path = p.clone();
        }
        if o.play {
            state.playback = state::Playback::Running;
        }
        state.view.show_help = o.help;
        state.prior_b_path = o.prior_b.clone();
        state.view.show_true_map = o.true_map;
        // The primary egui context goes on the main camera explicitly: the explorer has
        // several cameras (context image, heatmaps) and egui's auto-attach picks any of them.
        app.insert_resource(bevy_egui::EguiGlobalSettings { auto_create_primary_context: false, ..default() });
        app.insert_resource(state).insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)));
        use ExplorerSet::*;
        app.configure_sets(Update, (Simulate, Prior, Maps, Scene, Input, Frame).chain())
            // Set-up order matters across concerns: the scene and cameras before the views that use them.
            .add_systems(Startup, (view::setup_view, spawn_camera, view::setup_context_view, heatmap::setup_heatmaps).chain())
            .add_systems(Update, advance_simulation.in_set(Simulate))
            .add_plugins((ScenePlugin, PriorPlugin, MapsPlugin, InputPlugin, PanelsPlugin));
    }
}

/// The 3D view and the context view: scene, moving part, paths and arrows, camera framing.
struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(MaterialPlugin::<view::ShadedMaterial>::default())
            .add_plugins(crate::render::ContextRenderPlugin)
            .add_systems(
                Update,
                (view::rebuild_scene, view::sync_moving_part, view::draw_paths, camera::frame_mechanism_system)
                    .chain()
                    .in_set(ExplorerSet::Scene),
            )
            .add_systems(Update, render_on_demand_system.in_set(ExplorerSet::Frame));
    }
}

/// The network prior: one context capture per mechanism, encoded by prior A (and B).
struct PriorPlugin;

impl Plugin for PriorPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PriorCapture>()
            .insert_non_send(PriorFiles::default())
            .add_systems(Update, (view::sync_context_view, prior_system).chain().in_set(ExplorerSet::Prior));
    }
}

/// The four polar maps, computed on the async pool and drawn by their shader.
struct MapsPlugin;

impl Plugin for MapsPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(MaterialPlugin::<HeatmapMaterial>::default())
            .init_resource::<HeatmapTask>()
            .init_resource::<heatmap::HeatmapLatency>()
            .init_resource::<ShownHeatmaps>()
            .add_systems(Update, heatmap_system.in_set(ExplorerSet::Maps));
    }
}

/// Mouse and keys: the orbit camera and the shortcuts (both yield to egui).
struct InputPlugin;

impl Plugin for InputPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PointerOverUi>()
            .init_resource::<record::WindowRecorder>()
            .add_systems(Update, (orbit_camera_system, ui::keyboard_system, ui::record_system).in_set(ExplorerSet::Input));
    }
}

/// The egui panels (controls, maps' overlays, convergence plot, history, help, errors).
struct PanelsPlugin;

impl Plugin for PanelsPlugin {
    fn build(&self, app: &mut App) {
        // After EguiPlugin (added first by both apps): replaces its shader by ours.
        let mut shaders = app.world_mut().resource_mut::<Assets<Shader>>();
        crate::render::insert_shader(
            &mut shaders,
            &bevy_egui::render::EGUI_SHADER_HANDLE,
            include_str!("../../shaders/egui.wgsl"),
            "shaders/egui.wgsl",
        );
        app.init_resource::<convergence::Comparison>()
            .init_resource::<ui::PanelMaps>()
            .add_systems(Update, frame_time_system.in_set(ExplorerSet::Frame))
            .add_systems(EguiPrimaryContextPass, ui::panel_system);
    }
}

/// A camera that renders only for a few frames after its content changed (its image keeps
/// the last frame): on a software renderer every active view costs a full pass.
#[derive(Component)]
pub struct RenderOnDemand(pub u32);

fn render_on_demand_system(mut q: Query<(&mut Camera, &mut RenderOnDemand)>) {
    for (mut cam, mut frames) in &mut q {
        let active = frames.0 > 0;
        if cam.is_active != active {
            cam.is_active = active;
        }
        frames.0 = frames.0.saturating_sub(1);
    }
}

/// Frames a camera keeps rendering after its content changed: the new data texture reaches
/// the GPU in the frame after the upload, so a few frames suffice (30 re-rendered the maps on
/// most frames of play: mean 21 → 23 fps on lavapipe when cut to 4).
const RENDER_FRAMES: u32 = 4;

/// Marks the context and heatmap cameras for a few frames of rendering.
pub fn request_render(world: &mut World, camera: Entity) {
    if let Some(mut r) = world.get_mut::<RenderOnDemand>(camera) {
        r.0 = r.0.max(RENDER_FRAMES);
    }
}

/// The 3D camera. Its viewport is the part of the window between the panels, so that the
/// software rasteriser shades no pixels that the panels cover.
#[derive(Component)]
pub struct MainCamera;

/// The camera that carries egui's primary context over the whole window. It shares the 3D
/// camera's main texture (same target, format and MSAA), draws nothing of its own and clears
/// nothing, so the frame costs one blit to the window, not two (the 3D camera skips its own).
#[derive(Component)]
pub struct UiCamera;

fn spawn_camera(mut commands: Commands, target: Option<Res<HeadlessTarget>>) {
    let orbit = OrbitCamera::default();
    let mut scene = commands.spawn((
        Camera3d::default(),
        Camera { output_mode: bevy::camera::CameraOutputMode::Skip, ..default() },
        orbit.transform(),
        orbit,
        bevy::render::view::Msaa::Off,
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        bevy::render::view::NoIndirectDrawing,
        MainCamera,
    ));
    if let Some(t) = &target {
        scene.insert(RenderTarget::Image(t.0.clone().into()));
    }
    let mut ui = commands.spawn((
        Camera2d,
        Camera {
            order: 1,
            output_mode: bevy::camera::CameraOutputMode::Write { blend_state: None, clear_color: ClearColorConfig::None },
            clear_color: ClearColorConfig::None,
            ..default()
        },
        bevy::camera::visibility::RenderLayers::none(),
        bevy::render::view::Msaa::Off,
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        UiCamera,
        bevy_egui::EguiContext::default(),
        bevy_egui::PrimaryEguiContext,
    ));
    if let Some(t) = target {
        ui.insert(RenderTarget::Image(t.0.clone().into()));
    }
}

fn advance_simulation(time: Res<Time>, mut state: ResMut<ExplorerState>) {
    state.advance(time.delta_secs());
}

/// Heatmap values currently uploaded (for the colour bars).
#[derive(Resource, Default)]
pub struct ShownHeatmaps(pub Option<HeatmapValues>);

/// Smoothed frame time for the status line.
#[derive(Resource, Default)]
pub struct FrameTime(pub f32);

fn frame_time_system(time: Res<Time>, mut ft: Local<f32>, mut log: Local<(f32, u32)>, mut commands: Commands) {
    let dt = time.delta_secs();
    *ft = if *ft == 0.0 { dt } else { 0.9 * *ft + 0.1 * dt };
    commands.insert_resource(FrameTime(*ft));
    // ARTICULATE_FPS_LOG=1 prints the mean frame rate every 5 s (for measurements).
    if std::env::var_os("ARTICULATE_FPS_LOG").is_some() {
        log.0 += dt;
        log.1 += 1;
        if log.0 >= 5.0 {
            bevy::log::info!("fps {:.1} ({} frames in {:.1} s)", log.1 as f32 / log.0, log.1, log.0);
            *log = (0.0, 0);
        }
    }
}

/// Starts a grid computation when the state changed, uploads finished ones.
fn heatmap_system(world: &mut World) {
    let done = world.resource_mut::<HeatmapTask>().0.as_mut().and_then(bevy::tasks::futures::check_ready);
    if let Some(values) = done {
        world.resource_mut::<HeatmapTask>().0 = None;
        if let Some(t0) = world.resource_mut::<HeatmapTask>().1.take() {
            world.resource_mut::<heatmap::HeatmapLatency>().0.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let door = world.resource::<ExplorerState>().domain == MechanismKind::Door;
        heatmap::upload(world, &values, door);
        let cam = world.resource::<heatmap::HeatmapView>().camera;
        request_render(world, cam);
        world.resource_mut::<ShownHeatmaps>().0 = Some(values);
    }
    if world.resource::<HeatmapTask>().0.is_some() || !world.resource::<ExplorerState>().view.heatmap_dirty {
        return;
    }
    let job = {
        let mut s = world.resource_mut::<ExplorerState>();
        s.view.heatmap_dirty = false;
        if s.view.slice_follows_best && s.domain == MechanismKind::Door {
            let best = s.shown_test().map(|t| t.result.action.params.clone());
            if let Some(p) = best {
                s.view.slice.fixed = match s.view.slice.radial {
                    heatmap::DoorRadial::Radius => p[2],
                    heatmap::DoorRadial::Q => p[1],
                };
            }
        }
        let gp = match s.shown_gp() {
            Ok(gp) => gp.into_owned(),
            Err(e) => {
                s.error = Some(Fault::Maps(Arc::new(e)));
                return;
            }
        };
        heatmap::HeatmapJob {
            gp,
            prior: s.prior_mean(),
            slice: s.view.slice,
            bounds: s.config.actions.clone(),
            acq: crate::gp::Acquisition::ucb(&s.config),
            r_star: s.mechanism.max_net_motion(&s.config),
        }
    };
    let t0 = std::time::Instant::now();
    let task = heatmap::spawn_job(job);
    *world.resource_mut::<HeatmapTask>() = HeatmapTask(Some(task), Some(t0));
}

/// Loaded prior files (one network or an ensemble) by path (libtorch tensors are not `Sync`: a
/// non-send resource). Priors A and B load and encode through the same two methods.
#[derive(Default)]
struct PriorFiles(HashMap<PathBuf, Result<PriorModel, Arc<crate::prior::PriorError>>>);

impl PriorFiles {
    /// The prior file at `path`, loaded on first use; a failed load stays until `forget`.
    fn load(
        &mut self,
        path: &std::path::Path,
        domain: MechanismKind,
        config: &Config,
    ) -> Result<&PriorModel, Arc<crate::prior::PriorError>> {
        self.0
            .entry(path.to_path_buf())
            .or_insert_with(|| PriorModel::load(path, Some(domain), config, tch::Device::Cpu).map_err(Arc::new))
            .as_ref()
            .map_err(Clone::clone)
    }

    /// So that the next `load` reads the file again (after the user retries or picks a path).
    fn forget(&mut self, path: &std::path::Path) {
        self.0.remove(path);
    }

    /// The context image `crop` encoded by the network at `path` (prior A, or B when `b`).
    fn encode(
        &mut self,
        path: &std::path::Path,
        crop: &crate::raster::RgbImage,
        mechanism: Mechanism,
        config: &Config,
        b: bool,
    ) -> Result<state::LoadedPrior, Fault> {
        let fault = |stage, source| Fault::Prior { stage, path: path.to_path_buf(), cause: source };
        let (load, encode) = if b { (PriorStage::LoadB, PriorStage::EncodeB) } else { (PriorStage::Load, PriorStage::Encode) };
        let policy = crate::action::PolicyType::matched(mechanism.kind());
        let model = self.load(path, mechanism.kind(), config).map_err(|e| fault(load, e))?;
        let prior = model.encode(policy, crop, config).map_err(|e| fault(encode, Arc::new(e)))?;
        Ok(state::LoadedPrior::new(prior, model.summary(), policy, config))
    }
}

/// The context-image capture that feeds the prior's image encoder.
#[derive(Resource, Default)]
struct PriorCapture {
    slot: Option<crate::render::Captured>,
    mechanism: Option<Mechanism>,
}

/// Encodes the current mechanism's context image with the prior network, once per mechanism.
fn prior_system(world: &mut World) {
    let (needed, mechanism, path, config) = {
        let s = world.resource::<ExplorerState>();
        (s.waiting_for_prior() && s.prior_error.is_none(), s.mechanism, s.prior_path.clone(), s.config.clone())
    };
    if !needed {
        return;
    }
    let domain = mechanism.kind();
    let loaded = world.non_send_mut::<PriorFiles>().load(&path, domain, &config).map(|_| ());
    if let Err(e) = loaded {
        // Shown until dismissed; not tried again until the user retries (or picks a path).
        let e = Fault::Prior { stage: PriorStage::Load, path: path.clone(), cause: e };
        world.non_send_mut::<PriorFiles>().forget(&path);
        let mut s = world.resource_mut::<ExplorerState>();
        s.error = Some(e.clone());
        s.prior_error = Some(e);
        return;
    }
    let target = world.resource::<view::ContextView>().target.clone();
    let (slot, for_mech) = {
        let c = world.resource::<PriorCapture>();
        (c.slot.clone(), c.mechanism)
    };
    let Some(slot) = slot.filter(|_| for_mech == Some(mechanism)) else {
        let slot = crate::render::request_capture(world, target);
        *world.resource_mut::<PriorCapture>() = PriorCapture { slot: Some(slot), mechanism: Some(mechanism) };
        return;
    };
    let Some(img) = slot.lock().ok().and_then(|mut s| s.take()) else { return };
    let full = match crate::render::rgba_to_rgb(img) {
        Ok(full) => full,
        Err(e) => {
            world.resource_mut::<ExplorerState>().error = Some(Fault::Capture(Arc::new(e)));
            return;
        }
    };
    let cam = &config.camera;
    if !crate::render::shows_board(&full, &config) {
        // Rendered before the scene's assets were uploaded: capture again.
        world.resource_mut::<PriorCapture>().slot = None;
        return;
    }
    let crop = full.crop(cam.crop_rows, cam.crop_cols);
    if let Some(path) = std::env::var_os("ARTICULATE_DUMP_CONTEXT")
        && let Err(e) = crop.save_png(std::path::Path::new(&path))
    {
        bevy::log::warn!("ARTICULATE_DUMP_CONTEXT: {e}");
    }
    let encoded = world.non_send_mut::<PriorFiles>().encode(&path, &crop, mechanism, &config, false);
    let mut s = world.resource_mut::<ExplorerState>();
    let loaded = match encoded {
        Ok(p) => p,
        Err(e) => {
            s.error = Some(e.clone());
            s.prior_error = Some(e);
            return;
        }
    };
    if s.mechanism == mechanism {
        s.set_prior(loaded);
        if let Some(path_b) = s.prior_b_path.clone() {
            encode_prior_b(world, &path_b, &crop, mechanism, &config);
        }
    }
}

/// Loads the comparison prior B and encodes the same context image with it.
fn encode_prior_b(world: &mut World, path: &std::path::Path, crop: &crate::raster::RgbImage, mechanism: Mechanism, config: &Config) {
    let encoded = world.non_send_mut::<PriorFiles>().encode(path, crop, mechanism, config, true);
    let mut s = world.resource_mut::<ExplorerState>();
    match encoded {
        Ok(p) => s.prior_b = Some(p),
        Err(e) => {
            s.error = Some(e);
            s.prior_b_path = None;
            world.non_send_mut::<PriorFiles>().forget(path);
        }
    }
}

/// Opens the explorer window and runs until it is closed.
pub fn run_windowed(options: ExplorerOptions) -> Result<(), ExplorerError> {
    if !display_available() {
        return Err(ExplorerError::NoDisplay);
    }
    let window = Window {
        title: "articulate — CPP explorer".into(),
        resolution: WindowResolution::new(options.width, options.height),
        present_mode: PresentMode::AutoVsync,
        ..default()
    };
    let mut app = crate::render::guard_adapter(|| {
        let mut app = App::new();
        app.add_plugins(DefaultPlugins.set(WindowPlugin { primary_window: Some(window), ..default() }).disable::<bevy::log::LogPlugin>());
        app
    })?;
    let record = options.record.clone();
    app.add_plugins(EguiPlugin::default()).add_plugins(ExplorerPlugin { options });
    if let Some(path) = record {
        app.insert_resource(record::WindowRecorder::until_episode_end(path));
    }
    app.run();
    Ok(())
}

/// Image the headless explorer renders the whole UI into.
#[derive(Resource, Clone)]
pub struct HeadlessTarget(pub Handle<Image>);

/// Measured while running headless.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HeadlessReport {
    pub screenshots: Vec<PathBuf>,
    pub frames: usize,
    pub mean_frame_ms: f64,
    /// From the step's end to the four maps' new values being uploaded (compute + pickup).
    pub heatmap_update_ms: Vec<f64>,
    /// The episode as data (also written as `session.json`).
    pub session: session::SessionRecord,
}

/// Runs the same app offscreen: drives the agent's episode for up to `steps` exploration
/// actions (each move run to its end) or until it stops, writes a PNG of the whole UI after
/// every `every`-th step and at the end (`every` = 0: only at the end), and the session as
/// `session.json` beside them.
pub fn run_headless(options: ExplorerOptions, steps: usize, every: usize, dir: &std::path::Path) -> Result<HeadlessReport, ExplorerError> {
    std::fs::create_dir_all(dir).map_err(|cause| ExplorerError::Screenshots { path: dir.display().to_string(), cause })?;
    let (w, h) = (options.width, options.height);
    let mut app = crate::render::guard_adapter(|| {
        let mut app = App::new();
        app.add_plugins(crate::render::headless_plugins());
        app
    })?;
    let target = crate::render::new_target_image(&mut app.world_mut().resource_mut::<Assets<Image>>(), w, h);
    app.insert_resource(HeadlessTarget(target.clone()));
    app.add_plugins(EguiPlugin::default()).add_plugins(ExplorerPlugin { options: options.clone() });
    crate::render::finish_app(&mut app)?;
    let mut frames = 0usize;
    let t_all = std::time::Instant::now();
    let mut update = |app: &mut App, frames: &mut usize| {
        app.update();
        crate::render::wait_for_gpu(app.world());
        *frames += 1;
    };
    let settle = |app: &mut App, frames: &mut usize, update: &mut dyn FnMut(&mut App, &mut usize)| {
        // Until the prior is encoded (if needed) and the heatmaps are up to date.
        for _ in 0..200 {
            update(app, frames);
            let s = app.world().resource::<ExplorerState>();
            let waiting_prior = s.waiting_for_prior() && s.error.is_none();
            let comparing = app.world().resource::<convergence::Comparison>().task.is_some()
                || app.world().resource::<ui::PanelMaps>().truth.computing();
            let busy = s.view.heatmap_dirty || app.world().resource::<HeatmapTask>().0.is_some() || waiting_prior || comparing;
            if !busy {
                break;
            }
        }
    };
    for _ in 0..5 {
        update(&mut app, &mut frames);
    }
    settle(&mut app, &mut frames, &mut update);
    if let Some(e) = &app.world().resource::<ExplorerState>().error {
        return Err(ExplorerError::Session(e.clone()));
    }
    if options.compare {
        // After the priors are encoded, so that prior B's CPP run can join.
        let (m, config, b) = {
            let s = app.world().resource::<ExplorerState>();
            (s.mechanism, s.config.clone(), s.prior_b.as_ref().map(|b| b.mean.clone()))
        };
        app.world_mut().resource_mut::<convergence::Comparison>().start(m, &config, b);
        settle(&mut app, &mut frames, &mut update);
    }
    if let Some(path) = options.gif.clone() {
        record_session(&mut app, &target, steps, &path, &mut |app| update(app, &mut frames))?;
    }
    let mut shots = vec![];
    for step in 1..=steps {
        let more = app.world_mut().resource_mut::<ExplorerState>().run_exploration_step();
        if let Some(e) = &app.world().resource::<ExplorerState>().error {
            return Err(ExplorerError::Session(e.clone()));
        }
        let last = !more || step == steps;
        if last || (every > 0 && step % every == 0) {
            settle(&mut app, &mut frames, &mut update);
            // Two more frames so egui shows the new state, then capture.
            update(&mut app, &mut frames);
            update(&mut app, &mut frames);
            let slot = crate::render::request_capture(app.world_mut(), target.clone());
            let img = crate::render::wait_for_capture(&mut app, &slot, 16)?;
            let (domain, seed, agent) = (options.domain, options.seed, options.agent);
            let done = app.world().resource::<ExplorerState>().steps().len();
            let path = dir.join(format!("explorer-{domain}-{seed}-{}-step{done:03}.png", agent.name()));
            img.save_png(&path)?;
            shots.push(path);
        }
        if !more {
            break;
        }
    }
    let session = session::SessionRecord::of(app.world().resource::<ExplorerState>());
    let path = dir.join("session.json");
    let text = serde_json::to_string_pretty(&session).map_err(ExplorerError::SessionJson)?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .map_err(|cause| ExplorerError::Screenshots { path: path.display().to_string(), cause })?;
    let mean_frame_ms = t_all.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64;
    let latency = app.world().resource::<heatmap::HeatmapLatency>().0.clone();
    Ok(HeadlessReport { screenshots: shots, frames, mean_frame_ms, heatmap_update_ms: latency, session })
}

/// Plays the episode (up to `steps` exploration actions) physics chunk by chunk, capturing
/// the whole UI after each chunk into a GIF at `path` (3× real time, half size).
fn record_session(
    app: &mut App,
    target: &Handle<Image>,
    steps: usize,
    path: &std::path::Path,
    update: &mut dyn FnMut(&mut App),
) -> Result<(), ExplorerError> {
    const CHUNK: usize = 72; // physics steps per frame: 0.3 s of simulated time at 240 Hz
    const MAX_FRAMES: usize = 600;
    let mut rec = record::Recording::default();
    while rec.len() < MAX_FRAMES {
        let more = {
            let mut s = app.world_mut().resource_mut::<ExplorerState>();
            if s.steps().len() >= steps && !s.is_animating() { false } else { s.play_physics(CHUNK) }
        };
        if let Some(e) = &app.world().resource::<ExplorerState>().error {
            return Err(ExplorerError::Session(e.clone()));
        }
        // Let a finished move's maps arrive before the frame is taken.
        for _ in 0..4 {
            update(app);
            if app.world().resource::<HeatmapTask>().0.is_none() && !app.world().resource::<ExplorerState>().view.heatmap_dirty {
                break;
            }
        }
        let slot = crate::render::request_capture(app.world_mut(), target.clone());
        rec.push(&crate::render::wait_for_capture(app, &slot, 16)?);
        if !more {
            break;
        }
    }
    rec.save_gif(path, 10)?;
    bevy::log::info!("wrote {} ({} frames)", path.display(), rec.len());
    Ok(())
}
