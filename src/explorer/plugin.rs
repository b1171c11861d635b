//! The explorer as bevy plugins, one per concern (bevy's examples), shared by the windowed and
//! the headless app, and the order of a frame's work ([`ExplorerSet`]).

use super::camera::{self, PointerOverUi};
use super::heatmap::{self, HeatmapMaterial, HeatmapTask};
use super::launch::ExplorerOptions;
use super::requests::{Request, Requests};
use super::state::ExplorerState;
use super::{continual, convergence, fault, frame_time, gripper, keys, maps, on_demand, prior_cache, record, truth, ui, view};
use bevy::prelude::*;
use bevy_egui::EguiPrimaryContextPass;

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
        // The launch options are the requests the window's controls send.
        for request in launch_requests(o) {
            state.apply(request);
        }
        // The primary egui context goes on the main camera explicitly: the explorer has
        // several cameras (context image, heatmaps) and egui's auto-attach picks any of them.
        app.insert_resource(bevy_egui::EguiGlobalSettings { auto_create_primary_context: false, ..default() });
        app.insert_resource(state).init_resource::<Requests>().insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)));
        use ExplorerSet::*;
        app.configure_sets(Update, (Simulate, Prior, Maps, Scene, Input, Frame).chain())
            // Set-up order matters across concerns: the scene and cameras before the views that use them.
            .add_systems(
                Startup,
                (view::setup_view, gripper::setup_gripper, camera::spawn_camera, view::setup_context_view, heatmap::setup_heatmaps).chain(),
            )
            .init_resource::<convergence::Comparison>()
            .init_resource::<truth::TruthMap>()
            // The background jobs the panels ask for are started and picked up here, not in the panels.
            .add_systems(Update, (advance_simulation, poll_comparison, truth::truth_system).chain().in_set(Simulate))
            .add_plugins((ScenePlugin, PriorPlugin, MapsPlugin, InputPlugin, PanelsPlugin));
        if let Some(exp) = &o.continual {
            app.add_plugins(ContinualPlugin { exp: exp.clone(), domain: o.domain });
        }
    }
}

/// `--continual`: the closed loop's driver after the simulation, and its panel.
struct ContinualPlugin {
    exp: crate::experiment::continual::ContinualConfig,
    domain: crate::mechanism::MechanismKind,
}

impl Plugin for ContinualPlugin {
    fn build(&self, app: &mut App) {
        use continual::{ContinualDriver, ContinualView};
        let opened = crate::experiment::continual::Loop::open(&self.exp, self.domain).and_then(ContinualDriver::new);
        match opened {
            Ok((driver, view)) => {
                app.insert_non_send(driver).insert_resource(view);
            }
            Err(e) => {
                let fault = fault::Fault::Continual(std::sync::Arc::new(continual::ContinualFault::Open(e)));
                app.insert_resource(ContinualView { error: Some(fault), ..default() });
            }
        }
        app.add_systems(Update, continual::continual_system.after(advance_simulation).in_set(ExplorerSet::Simulate))
            .add_systems(EguiPrimaryContextPass, continual_panel_system.after(ui::panel_system));
    }
}

fn continual_panel_system(
    mut contexts: bevy_egui::EguiContexts,
    view: Res<continual::ContinualView>,
    state: Res<ExplorerState>,
    mut requests: ResMut<Requests>,
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    continual::continual_panel(&ctx, &view, state.view().fast_forward, &mut requests);
    Ok(())
}

/// The 3D view and the context view: scene, moving part, paths and arrows, camera framing.
struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(MaterialPlugin::<view::ShadedMaterial>::default())
            .add_plugins(MaterialPlugin::<super::realistic_view::LitMaterial>::default())
            .add_plugins(crate::render::ContextRenderPlugin)
            .add_systems(
                Update,
                (view::rebuild_scene, view::sync_moving_part, gripper::sync_gripper, view::draw_paths, camera::frame_mechanism_system)
                    .chain()
                    .in_set(ExplorerSet::Scene),
            )
            .add_systems(Update, on_demand::render_on_demand_system.in_set(ExplorerSet::Frame));
    }
}

/// The network prior: one context capture per mechanism, encoded by prior A (and B).
struct PriorPlugin;

impl Plugin for PriorPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<prior_cache::PriorCapture>()
            .insert_non_send(prior_cache::PriorFiles::default())
            .add_systems(Update, (view::sync_context_view, prior_cache::prior_system).chain().in_set(ExplorerSet::Prior));
    }
}

/// The four polar maps, computed on the async pool and drawn by their shader.
struct MapsPlugin;

impl Plugin for MapsPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(MaterialPlugin::<HeatmapMaterial>::default())
            .init_resource::<HeatmapTask>()
            .init_resource::<heatmap::HeatmapLatency>()
            .init_resource::<maps::ShownHeatmaps>()
            .add_systems(Update, maps::heatmap_system.in_set(ExplorerSet::Maps));
    }
}

/// Mouse and keys: the orbit camera and the shortcuts (both yield to egui).
struct InputPlugin;

impl Plugin for InputPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PointerOverUi>()
            .init_resource::<record::WindowRecorder>()
            .add_systems(Update, (camera::orbit_camera_system, keys::keyboard_system, keys::record_system).in_set(ExplorerSet::Input));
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
        app.init_resource::<ui::PanelMaps>()
            .add_systems(Update, frame_time::frame_time_system.in_set(ExplorerSet::Frame))
            .add_systems(EguiPrimaryContextPass, ui::panel_system);
    }
}

/// What the command line's options ask for, as the requests the window's controls send.
fn launch_requests(o: &ExplorerOptions) -> Vec<Request> {
    let mut requests: Vec<Request> = o.prior.iter().map(|p| Request::SetPriorPath(p.clone())).collect();
    requests.push(Request::SetPriorB(o.prior_b.clone()));
    requests.extend([Request::ShowTrueMap(o.true_map), Request::SetRealistic(o.realistic), Request::SetFastForward(o.fast)]);
    requests.extend(o.help.then_some(Request::ToggleHelp));
    requests.extend(o.play.then_some(Request::TogglePlay));
    requests
}

/// Applies the GUI's requests in order (a comparison starts its job), then advances physics
/// and the episode.
fn advance_simulation(
    time: Res<Time>,
    mut requests: ResMut<Requests>,
    mut state: ResMut<ExplorerState>,
    mut comparison: ResMut<convergence::Comparison>,
) {
    for request in requests.take() {
        match request {
            Request::Compare => comparison.start(state.mechanism(), state.config(), state.prior_b().map(|b| b.mean.clone())),
            request => state.apply(request),
        }
    }
    state.advance(time.delta_secs());
}

/// Picks up the comparison's curves (dropped when the mechanism changed); a failure is shown.
fn poll_comparison(mut comparison: ResMut<convergence::Comparison>, mut state: ResMut<ExplorerState>) {
    if let Some(e) = comparison.poll(state.mechanism()) {
        state.report(e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::AgentKind;
    use crate::mechanism::MechanismKind;

    /// The panel's button only sends `Request::Compare`: the simulate system starts the job and
    /// picks up its curves, and a new mechanism drops them.
    #[test]
    fn a_compare_request_starts_the_job_and_its_curves_arrive() {
        bevy::tasks::AsyncComputeTaskPool::get_or_init(bevy::tasks::TaskPool::default);
        let mut config = crate::config::Config::default();
        config.protocol.max_interactions = 4;
        let mut app = App::new();
        app.init_resource::<Time>()
            .init_resource::<Requests>()
            .init_resource::<convergence::Comparison>()
            .insert_resource(ExplorerState::new(config, MechanismKind::Slider, 1_000_001, AgentKind::GpUcb))
            .add_systems(Update, (advance_simulation, poll_comparison).chain());
        app.world_mut().resource_mut::<Requests>().push(Request::Compare);
        app.update();
        assert!(app.world().resource::<convergence::Comparison>().task.is_some(), "started by the system");
        for _ in 0..2_000 {
            if app.world().resource::<convergence::Comparison>().task.is_none() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
            app.update();
        }
        let agents: Vec<_> = app.world().resource::<convergence::Comparison>().curves.iter().map(|c| c.agent).collect();
        assert_eq!(agents, [AgentKind::GpUcb, AgentKind::GpUcbFitted, AgentKind::Random]);
        assert!(app.world().resource::<ExplorerState>().error().is_none());
        app.world_mut().resource_mut::<Requests>().push(Request::Load(MechanismKind::Slider, 1_000_002));
        app.update();
        assert!(app.world().resource::<convergence::Comparison>().curves.is_empty(), "another mechanism's curves are dropped");
    }
}
