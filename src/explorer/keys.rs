//! The keys and window recording: both read the state and send [`Request`]s.

use super::fault::Fault;
use super::record::WindowRecorder;
use super::requests::{Request, Requests};
use super::state::ExplorerState;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};

/// Every key the explorer understands (the F1 overlay lists them).
pub const KEYS: [(&str, &str); 16] = [
    ("Space", "play / pause the agent"),
    ("Right arrow", "one move (test or exploration), then pause"),
    ("N", "the next exploration action at once (its tests too), no animation"),
    ("End", "finish the animated move at once"),
    ("Left arrow", "back one step in history (heatmaps as they were)"),
    ("- / =", "slower / faster playback"),
    ("Backspace", "reset the session"),
    ("Tab", "hide / show the panels"),
    ("G", "show / hide the ground-truth action (green)"),
    ("V", "3D view: realistic (lit, shadowed, textured) / reference style"),
    ("F1", "this help"),
    ("Ctrl+P", "screenshot into screenshots/"),
    ("R", "start / stop recording the window as a GIF (screenshots/)"),
    ("Mouse", "left drag orbits, right drag pans, wheel zooms"),
    ("History", "click a step to scrub to it; replay re-runs its action"),
    ("Maps", "hover to read prior, mean, σ, UCB; click to execute that action"),
];

/// Window recording: captures every few frames while active; R toggles it, and a recording
/// started by `--record` stops at the episode's end. The GIF goes to screenshots/ (or the path).
pub fn record_system(
    keys: Res<ButtonInput<KeyCode>>,
    wants: Option<Res<bevy_egui::input::EguiWantsInput>>,
    mut recorder: ResMut<WindowRecorder>,
    state: Res<ExplorerState>,
    mut requests: ResMut<Requests>,
    mut commands: Commands,
) {
    let typing = wants.is_some_and(|w| w.wants_keyboard_input());
    let default_path = std::path::PathBuf::from(format!("screenshots/session-{}-{}.gif", state.domain(), state.seed()));
    let episode_over = state.outcome().is_some() && !state.is_animating();
    let stop = recorder.active && ((!typing && keys.just_pressed(KeyCode::KeyR)) || (recorder.until_episode_end && episode_over));
    if stop {
        match recorder.stop(&default_path) {
            Ok(path) => bevy::log::info!("wrote {}", path.display()),
            Err(e) => requests.push(Request::Report(Fault::Record(std::sync::Arc::new(e)))),
        }
        return;
    }
    if !recorder.active && !typing && keys.just_pressed(KeyCode::KeyR) {
        recorder.start();
    }
    if recorder.tick() {
        let sink = recorder.sink();
        commands.spawn(Screenshot::primary_window()).observe(move |ev: On<bevy::render::view::screenshot::ScreenshotCaptured>| {
            match crate::render::rgba_to_rgb(ev.image.clone()) {
                Ok(img) => {
                    if let Ok(mut r) = sink.lock() {
                        r.push(&img);
                    }
                }
                Err(e) => tracing::error!("recording: a frame is missing: {e}"),
            }
        });
    }
}

/// Keys in the MuJoCo tradition; none act while a text field has the keyboard.
pub fn keyboard_system(
    keys: Res<ButtonInput<KeyCode>>,
    wants: Option<Res<bevy_egui::input::EguiWantsInput>>,
    state: Res<ExplorerState>,
    mut requests: ResMut<Requests>,
    mut commands: Commands,
) {
    if wants.is_some_and(|w| w.wants_keyboard_input()) {
        return;
    }
    let pressed = |k| keys.just_pressed(k);
    let bindings = [
        (KeyCode::Space, Request::TogglePlay),
        (KeyCode::ArrowRight, Request::Step),
        (KeyCode::KeyN, Request::NextStep),
        (KeyCode::End, Request::FinishMove),
        (KeyCode::ArrowLeft, Request::ScrubBack),
        (KeyCode::Minus, Request::Slower),
        (KeyCode::Equal, Request::Faster),
        (KeyCode::Backspace, Request::Reset),
    ];
    for (key, request) in bindings {
        if pressed(key) {
            requests.push(request);
        }
    }
    if pressed(KeyCode::Tab) {
        requests.push(Request::TogglePanels);
    }
    if pressed(KeyCode::KeyG) {
        requests.push(Request::ShowTruth(!state.view().show_truth));
    }
    if pressed(KeyCode::KeyV) {
        requests.push(Request::SetRealistic(!state.view().realistic));
    }
    if pressed(KeyCode::F1) {
        requests.push(Request::ToggleHelp);
    }
    let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
    if ctrl && pressed(KeyCode::KeyP) {
        if let Err(e) = std::fs::create_dir_all("screenshots") {
            requests.push(Request::Report(Fault::Screenshots(std::sync::Arc::new(e))));
            return;
        }
        let name = format!("screenshots/explorer-{}-{}-{}.png", state.domain(), state.seed(), state.steps().len());
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(name));
    }
}
