//! The same app offscreen: drives the episode step by step, captures the whole UI as PNGs (and
//! a GIF), and writes the session as `session.json` — what CI and the README's figures use.

use super::camera::HeadlessTarget;
use super::convergence::Comparison;
use super::heatmap::{self, HeatmapTask};
use super::launch::{ExplorerError, ExplorerOptions};
use super::plugin::ExplorerPlugin;
use super::requests::{Request, Requests};
use super::state::ExplorerState;
use super::truth::TruthMap;
use super::{record, session};
use bevy::prelude::*;
use bevy_egui::EguiPlugin;
use std::path::PathBuf;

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
    let (mut app, target) = headless_app(&options)?;
    let mut frames = 0usize;
    let t_all = std::time::Instant::now();
    for _ in 0..5 {
        update(&mut app, &mut frames);
    }
    settle(&mut app, &mut frames);
    session_error(&app)?;
    if options.continual.is_some() {
        return run_continual(&mut app, &target, &options, steps, dir, &mut |app| update(app, &mut frames));
    }
    if options.compare {
        // After the priors are encoded, so that prior B's CPP run can join.
        app.world_mut().resource_mut::<Requests>().push(Request::Compare);
        settle(&mut app, &mut frames);
    }
    if let Some(path) = options.gif.clone() {
        record_session(&mut app, &target, steps, &path, &mut |app| update(app, &mut frames))?;
    }
    // The window's N key, `every` presses a frame (or all of them): a press after the end does nothing.
    let mut shots = vec![];
    let mut pressed = 0;
    while pressed < steps {
        let presses = if every > 0 { every.min(steps - pressed) } else { steps - pressed };
        for _ in 0..presses {
            app.world_mut().resource_mut::<Requests>().push(Request::NextStep);
        }
        pressed += presses;
        update(&mut app, &mut frames);
        session_error(&app)?;
        let more = app.world().resource::<ExplorerState>().goes_on();
        shots.push(capture_step(&mut app, &target, &options, dir, &mut frames)?);
        if !more {
            break;
        }
    }
    let session = write_session(&app, dir)?;
    let mean_frame_ms = t_all.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64;
    let latency = app.world().resource::<heatmap::HeatmapLatency>().0.clone();
    Ok(HeadlessReport { screenshots: shots, frames, mean_frame_ms, heatmap_update_ms: latency, session })
}

/// The explorer's app drawing into an offscreen target of the options' size.
fn headless_app(options: &ExplorerOptions) -> Result<(App, Handle<Image>), ExplorerError> {
    let mut app = crate::render::guard_adapter(|| {
        let mut app = App::new();
        app.add_plugins(crate::render::headless_plugins());
        app
    })?;
    let target = crate::render::new_target_image(&mut app.world_mut().resource_mut::<Assets<Image>>(), options.width, options.height);
    app.insert_resource(HeadlessTarget(target.clone()));
    app.add_plugins(EguiPlugin::default()).add_plugins(ExplorerPlugin { options: options.clone() });
    crate::render::finish_app(&mut app)?;
    Ok((app, target))
}

/// One frame, its GPU work waited for, counted.
fn update(app: &mut App, frames: &mut usize) {
    app.update();
    crate::render::wait_for_gpu(app.world());
    *frames += 1;
}

/// Frames until the prior is encoded (if needed), the heatmaps are up to date and no
/// comparison or truth map is computing (at most 200).
fn settle(app: &mut App, frames: &mut usize) {
    for _ in 0..200 {
        update(app, frames);
        let s = app.world().resource::<ExplorerState>();
        let waiting_prior = s.waiting_for_prior() && s.error().is_none();
        let comparing = app.world().resource::<Comparison>().task.is_some() || app.world().resource::<TruthMap>().computing();
        let busy = s.view().heatmap_dirty || app.world().resource::<HeatmapTask>().0.is_some() || waiting_prior || comparing;
        if !busy {
            break;
        }
    }
}

/// The session's fault, if it has one, as the run's error.
fn session_error(app: &App) -> Result<(), ExplorerError> {
    match app.world().resource::<ExplorerState>().error() {
        Some(e) => Err(ExplorerError::Session(e.clone())),
        None => Ok(()),
    }
}

/// The whole UI after the settled step, as `explorer-DOMAIN-SEED-AGENT-stepNNN.png` in `dir`.
fn capture_step(
    app: &mut App,
    target: &Handle<Image>,
    options: &ExplorerOptions,
    dir: &std::path::Path,
    frames: &mut usize,
) -> Result<std::path::PathBuf, ExplorerError> {
    settle(app, frames);
    // Two more frames so egui shows the new state, then capture.
    update(app, frames);
    update(app, frames);
    let slot = crate::render::request_capture(app.world_mut(), target.clone());
    let img = crate::render::wait_for_capture(app, &slot, 16)?;
    let (domain, seed, agent) = (options.domain, options.seed, options.agent);
    let done = app.world().resource::<ExplorerState>().steps().len();
    let path = dir.join(format!("explorer-{domain}-{seed}-{}-step{done:03}.png", agent.name()));
    img.save_png(&path)?;
    Ok(path)
}

/// `dir/session.json`: the session as `evaluate --json` records it.
fn write_session(app: &App, dir: &std::path::Path) -> Result<session::SessionRecord, ExplorerError> {
    let session = session::SessionRecord::of(app.world().resource::<ExplorerState>());
    let path = dir.join("session.json");
    let text = serde_json::to_string_pretty(&session).map_err(ExplorerError::SessionJson)?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .map_err(|cause| ExplorerError::Screenshots { path: path.display().to_string(), cause })?;
    Ok(session)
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
        let s = app.world().resource::<ExplorerState>();
        let wanted = s.steps().len() < steps || s.is_animating();
        if wanted {
            app.world_mut().resource_mut::<Requests>().push(Request::PlayPhysics(CHUNK));
        }
        // The first frame plays the chunk; let a finished move's maps arrive before the frame is taken.
        for _ in 0..4 {
            update(app);
            if app.world().resource::<HeatmapTask>().0.is_none() && !app.world().resource::<ExplorerState>().view().heatmap_dirty {
                break;
            }
        }
        session_error(app)?;
        let more = wanted && app.world().resource::<ExplorerState>().playing();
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

/// `--continual` headless: frames until `steps` more stream mechanisms are done (or the loop
/// ends), a GIF frame every few frames when asked, and a screenshot of the end. The mean frame
/// time is over this loop's frames alone (their updates; not the settle frames before it, the
/// pauses that leave the retrain a core, or the GIF captures).
fn run_continual(
    app: &mut App,
    target: &Handle<Image>,
    options: &ExplorerOptions,
    steps: usize,
    dir: &std::path::Path,
    update: &mut dyn FnMut(&mut App),
) -> Result<HeadlessReport, ExplorerError> {
    use super::continual::{ContinualDriver, ContinualFault, ContinualView};
    let done = |app: &App| app.world().get_non_send::<ContinualDriver>().map(|d| (d.mechanisms_done(), d.is_done()));
    let Some((start, _)) = done(app) else {
        let why = app.world().get_resource::<ContinualView>().and_then(|v| v.error.clone());
        return Err(ExplorerError::Session(
            why.unwrap_or_else(|| super::fault::Fault::Continual(std::sync::Arc::new(ContinualFault::NotStarted))),
        ));
    };
    let mut rec = record::Recording::default();
    let (mut frames, mut updating) = (0usize, std::time::Duration::ZERO);
    loop {
        let t0 = std::time::Instant::now();
        update(app);
        updating += t0.elapsed();
        frames += 1;
        // Headless frames have no real-time clock worth animating by: each frame runs a move.
        if !app.world().resource::<ExplorerState>().view().fast_forward {
            app.world_mut().resource_mut::<Requests>().push(Request::FinishMove);
        }
        if let Some(e) = app.world().get_resource::<ContinualView>().and_then(|v| v.error.clone()) {
            return Err(ExplorerError::Session(e));
        }
        let (now, finished) = done(app).unwrap_or((start, true));
        if options.gif.is_some() && frames.is_multiple_of(8) && rec.len() < 300 {
            let slot = crate::render::request_capture(app.world_mut(), target.clone());
            rec.push(&crate::render::wait_for_capture(app, &slot, 16)?);
        }
        if finished || now >= start + steps {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    for _ in 0..3 {
        update(app);
    }
    let slot = crate::render::request_capture(app.world_mut(), target.clone());
    let img = crate::render::wait_for_capture(app, &slot, 16)?;
    let path = dir.join(format!("explorer-continual-{}.png", options.domain));
    img.save_png(&path)?;
    if let Some(gif) = &options.gif {
        rec.save_gif(gif, 10)?;
        bevy::log::info!("wrote {} ({} frames)", gif.display(), rec.len());
    }
    let session = session::SessionRecord::of(app.world().resource::<ExplorerState>());
    let mean_frame_ms = updating.as_secs_f64() * 1e3 / frames.max(1) as f64;
    Ok(HeadlessReport { screenshots: vec![path], frames, mean_frame_ms, heatmap_update_ms: vec![], session })
}
