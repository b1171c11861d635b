//! The explorer as bevy plugins, one per concern (bevy's examples), shared by the windowed and
//! the headless app, and the order of a frame's work ([`ExplorerSet`]).

use super::camera::{self, PointerOverUi};
use super::heatmap::{self, HeatmapMaterial, HeatmapTask};
use super::launch::ExplorerOptions;
use super::requests::Requests;
use super::state::{self, ExplorerState};
use super::{continual, convergence, frame_time, gripper, keys, maps, on_demand, prior_cache, record, ui, view};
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
        if let Some(p) = &o.prior {
            state.prior_path = p.clone();
        }
        if o.play {
            state.playback = state::Playback::Running;
        }
        state.view.show_help = o.help;
        state.prior_b_path = o.prior_b.clone();
        state.view.show_true_map = o.true_map;
        state.view.realistic = o.realistic;
        state.view.fast_forward = o.fast;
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
            .add_systems(Update, advance_simulation.in_set(Simulate))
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
                app.insert_resource(ContinualView { error: Some(format!("cannot open the closed loop: {e}")), ..default() });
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
    continual::continual_panel(&ctx, &view, state.view.fast_forward, &mut requests);
    Ok(())
}

/// The 3D view and the context view: scene, moving part, paths and arrows, camera framing.
struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(MaterialPlugin::<view::ShadedMaterial>::default())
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
        app.init_resource::<convergence::Comparison>()
            .init_resource::<ui::PanelMaps>()
            .add_systems(Update, frame_time::frame_time_system.in_set(ExplorerSet::Frame))
            .add_systems(EguiPrimaryContextPass, ui::panel_system);
    }
}

/// Applies the GUI's requests in order, then advances physics and the episode.
fn advance_simulation(time: Res<Time>, mut requests: ResMut<Requests>, mut state: ResMut<ExplorerState>) {
    for request in requests.take() {
        state.apply(request);
    }
    state.advance(time.delta_secs());
}
