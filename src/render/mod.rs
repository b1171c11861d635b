//! Context images (spec §3): the busybox through the fixed reference camera, rendered with
//! bevy's renderer (wgpu) into an offscreen texture and read back, with no window.
//!
//! [`ContextRenderer`] keeps one bevy app alive and renders mechanism after mechanism: only the
//! scene entities change between images. In the reference style (the default) materials are
//! flat and unlit, MSAA is off and there is no tonemapping or dithering, so every pixel is
//! exactly one palette colour. The realistic style (`[render] style = "realistic"`, `realistic`)
//! draws the same geometry lit, shadowed and textured, its look (`look`) drawn from the seed.

pub mod framing;
pub mod look;
pub mod realistic;
pub mod scene;
pub mod texture;

use crate::config::{Config, RenderStyle};
use crate::mechanism::Mechanism;
use bevy::app::PluginsState;
use bevy::asset::RenderAssetUsages;
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::render_resource::{PollType, TextureFormat, TextureUsages};
use bevy::render::renderer::RenderDevice;
use bevy::render::view::Msaa;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::window::ExitCondition;
use bevy::winit::WinitPlugin;
pub use framing::Framing;
use scene::{Role, Shape, busybox_scene};
use std::sync::{Arc, Mutex};

/// Why an image could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no GPU adapter found ({detail}). Install a Vulkan driver: on Debian/Ubuntu `apt-get install mesa-vulkan-drivers libvulkan1` gives the lavapipe software renderer"
    )]
    NoAdapter { detail: String },
    #[error("the renderer could not open its window surface ({detail}); is a display available? (headless: `xvfb-run -a …`)")]
    NoSurface { detail: String },
    #[error("the renderer failed while starting: {detail}")]
    StartupPanic { detail: String },
    #[error("the renderer did not deliver a frame after {updates} updates")]
    NoFrame { updates: usize },
    #[error("the renderer delivered a {width}×{height} capture without its pixels")]
    NoPixels { width: u32, height: u32 },
    #[error(transparent)]
    Raster(#[from] RasterError),
}

pub use crate::raster::{RasterError, RgbImage};

pub const FLAT_SHADER: Handle<Shader> = bevy::asset::uuid_handle!("9d4e2b71-58c3-4a6f-b0e2-7c1a3f5d8e90");

/// A flat colour (`shaders/flat.wgsl`).
#[derive(Asset, TypePath, bevy::render::render_resource::AsBindGroup, Debug, Clone)]
pub struct FlatMaterial {
    #[uniform(0)]
    pub color: LinearRgba,
}

impl Material for FlatMaterial {
    fn fragment_shader() -> bevy::shader::ShaderRef {
        bevy::shader::ShaderRef::Handle(FLAT_SHADER)
    }
}

/// The flat material and its shader, for any app that renders context images.
pub struct ContextRenderPlugin;

impl Plugin for ContextRenderPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins((MaterialPlugin::<FlatMaterial>::default(), framing::FramingPlugin));
        let mut shaders = app.world_mut().resource_mut::<Assets<Shader>>();
        insert_shader(&mut shaders, &FLAT_SHADER, include_str!("../../shaders/flat.wgsl"), "shaders/flat.wgsl");
    }
}

/// Registers an embedded WGSL shader under its fixed handle (a failure is logged: the
/// materials using it would then render nothing, which the tests of the images catch).
pub fn insert_shader(shaders: &mut Assets<Shader>, handle: &Handle<Shader>, source: &'static str, path: &'static str) {
    if let Err(e) = shaders.insert(handle, Shader::from_wgsl(source, path)) {
        tracing::error!("cannot register the shader {path}: {e}");
    }
}

use bevy::camera::visibility::RenderLayers;

#[derive(Resource)]
struct SceneAssets {
    cube: Handle<Mesh>,
    cylinder: Handle<Mesh>,
    materials: Vec<(Role, Handle<FlatMaterial>)>,
    floor: Handle<FlatMaterial>,
}

/// A pending screenshot: the image lands here when the GPU readback completes.
pub type Captured = Arc<Mutex<Option<Image>>>;

/// Builds the default plugins without a window, for rendering into images only.
pub fn headless_plugins() -> bevy::app::PluginGroupBuilder {
    cpu_mesh_preprocessing(DefaultPlugins.build())
        .set(WindowPlugin { primary_window: None, exit_condition: ExitCondition::DontExit, ..default() })
        .set(RenderPlugin { synchronous_pipeline_compilation: true, ..default() })
        .disable::<WinitPlugin>()
        .disable::<bevy::log::LogPlugin>()
        // Batch work: Ctrl+C ends the process at once, and a second renderer in one process
        // (`priors --evaluate`, the tests) would only warn that the handler is taken.
        .disable::<bevy::app::TerminalCtrlCHandlerPlugin>()
}

/// Mesh uniforms built on the CPU, in every app that renders (offscreen or in a window).
/// bevy's default builds them in a compute pass per view and frame; on a software rasteriser
/// (lavapipe) that pass costs more than the few dozen meshes it serves (the explorer: a mean
/// 20.4 → 21.6 fps, docs/explorer.md), and the pixels are the same (every style's context
/// images compared byte for byte there).
pub fn cpu_mesh_preprocessing(plugins: bevy::app::PluginGroupBuilder) -> bevy::app::PluginGroupBuilder {
    plugins.set(bevy::pbr::PbrPlugin { use_gpu_instance_buffer_builder: false, ..default() }).add(CpuPreprocessingPlugin)
}

/// Tells the render app that GPU preprocessing is off, so that its render phases batch for
/// the CPU-built mesh uniforms (`PbrPlugin`'s switch alone leaves them expecting GPU-built ones,
/// and then nothing is drawn). bevy measures the device's support at `RenderStartup`; this
/// runs after it.
struct CpuPreprocessingPlugin;

impl Plugin for CpuPreprocessingPlugin {
    fn build(&self, app: &mut App) {
        use bevy::render::batching::gpu_preprocessing::{GpuPreprocessingMode, GpuPreprocessingSupport};
        fn cpu_only(mut support: ResMut<GpuPreprocessingSupport>) {
            support.max_supported_mode = GpuPreprocessingMode::None;
        }
        if let Some(render_app) = app.get_sub_app_mut(bevy::render::RenderApp) {
            render_app.add_systems(bevy::render::RenderStartup, cpu_only.after(bevy::render::init_gpu_resource::<GpuPreprocessingSupport>));
        }
    }
}

thread_local! {
    /// Set while [`guard_adapter`] runs on this thread: its expected panic is not printed.
    static GUARDING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Installs, once per process, a panic hook that stays quiet on a guarding thread and defers
/// to the previous hook everywhere else — so parallel tests never see the hook swapped.
fn install_quiet_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !GUARDING.with(|g| g.get()) {
                previous(info);
            }
        }));
    });
}

/// Runs `build` and turns a start-up panic (bevy's "Unable to find a GPU", a window surface
/// that cannot be made, anything else) into a typed error.
pub fn guard_adapter<T>(build: impl FnOnce() -> T) -> Result<T, RenderError> {
    install_quiet_hook();
    GUARDING.with(|g| g.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(build));
    GUARDING.with(|g| g.set(false));
    result.map_err(|payload| {
        let detail = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "renderer initialisation panicked".into());
        startup_failure(detail.lines().next().unwrap_or_default())
    })
}

/// Names a start-up panic by its message: only bevy's own no-adapter message (and wgpu's
/// adapter errors) mean "install a driver"; a surface that cannot be made means no display;
/// anything else is reported as it is, not dressed up as a missing GPU.
fn startup_failure(detail: &str) -> RenderError {
    let lower = detail.to_lowercase();
    let detail = detail.to_string();
    if lower.contains("unable to find a gpu") || lower.contains("adapter") {
        RenderError::NoAdapter { detail }
    } else if lower.contains("surface") || lower.contains("window handle") {
        RenderError::NoSurface { detail }
    } else {
        RenderError::StartupPanic { detail }
    }
}

/// Finishes plugin set-up for an app that is pumped by hand.
pub fn finish_app(app: &mut App) -> Result<(), RenderError> {
    while app.plugins_state() == PluginsState::Adding {
        bevy::tasks::tick_global_task_pools_on_main_thread();
    }
    app.finish();
    app.cleanup();
    if app.world().get_resource::<RenderDevice>().is_none() {
        return Err(RenderError::NoAdapter { detail: "bevy created no render device".into() });
    }
    Ok(())
}

/// Waits for the GPU to finish the submitted work.
pub fn wait_for_gpu(world: &World) {
    if let Some(device) = world.get_resource::<RenderDevice>()
        && let Err(e) = device.wgpu_device().poll(PollType::Wait { submission_index: None, timeout: None })
    {
        tracing::warn!("waiting for the GPU: {e}");
    }
}

/// A render target image usable as a camera target and for screenshots.
pub fn new_target_image(images: &mut Assets<Image>, width: u32, height: u32) -> Handle<Image> {
    let mut target = Image::new_target_texture(width, height, TextureFormat::Rgba8UnormSrgb, None);
    target.asset_usage = RenderAssetUsages::RENDER_WORLD;
    target.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    images.add(target)
}

/// Spawns a screenshot of `target` whose image lands in the returned slot.
pub fn request_capture(world: &mut World, target: Handle<Image>) -> Captured {
    let slot: Captured = Arc::new(Mutex::new(None));
    let sink = slot.clone();
    world.spawn(Screenshot::image(target)).observe(move |ev: On<ScreenshotCaptured>| {
        if let Ok(mut s) = sink.lock() {
            *s = Some(ev.image.clone());
        }
    });
    slot
}

/// Pumps `app` until the capture arrives; converts RGBA to RGB.
pub fn wait_for_capture(app: &mut App, slot: &Captured, max_updates: usize) -> Result<RgbImage, RenderError> {
    Ok(wait_for_captures(app, std::slice::from_ref(slot), max_updates)?.remove(0))
}

/// Pumps `app` until every capture has arrived.
pub fn wait_for_captures(app: &mut App, slots: &[Captured], max_updates: usize) -> Result<Vec<RgbImage>, RenderError> {
    let mut images: Vec<Option<RgbImage>> = vec![None; slots.len()];
    for _ in 0..max_updates {
        app.update();
        wait_for_gpu(app.world());
        if take_ready(slots, &mut images)? {
            return Ok(images.into_iter().flatten().collect());
        }
    }
    Err(RenderError::NoFrame { updates: max_updates })
}

/// Moves every capture that has arrived into `images`; true once all have.
fn take_ready(slots: &[Captured], images: &mut [Option<RgbImage>]) -> Result<bool, RenderError> {
    for (slot, out) in slots.iter().zip(images.iter_mut()) {
        if out.is_none()
            && let Some(img) = slot.lock().ok().and_then(|mut s| s.take())
        {
            *out = Some(rgba_to_rgb(img)?);
        }
    }
    Ok(images.iter().all(Option::is_some))
}

/// A captured RGBA (or BGRA) image as RGB; an error if the capture came without its pixels.
pub fn rgba_to_rgb(img: Image) -> Result<RgbImage, RenderError> {
    let (width, height) = (img.width(), img.height());
    // Offscreen targets are RGBA; window surfaces are often BGRA.
    let bgra = matches!(img.texture_descriptor.format, TextureFormat::Bgra8Unorm | TextureFormat::Bgra8UnormSrgb);
    let rgba = img.data.filter(|d| d.len() == 4 * width as usize * height as usize).ok_or(RenderError::NoPixels { width, height })?;
    let data = rgba.chunks_exact(4).flat_map(|p| if bgra { [p[2], p[1], p[0]] } else { [p[0], p[1], p[2]] }).collect();
    Ok(RgbImage { width, height, data })
}

/// Renders context images of mechanism after mechanism through the reference camera.
///
/// Per-frame overhead dominates on a software renderer, so a frame renders up to
/// [`ContextRenderer::SLOTS`] mechanisms at once: each slot has its own camera, target and
/// render layer, and all slots are read back together.
pub struct ContextRenderer {
    app: App,
    targets: Vec<Handle<Image>>,
    cameras: Vec<Entity>,
    config: Config,
    framing: Framing,
    warmed_up: bool,
}

/// Whether a frame shows the busybox (a blank frame, black or sky, does not): in the reference
/// style an eighth of its pixels are the board's colour; in the realistic style, whose board
/// colour varies, an eighth differ from the top-left pixel (a blank frame is one colour).
pub fn shows_board(img: &RgbImage, config: &Config) -> bool {
    let wanted = (img.width * img.height / 8) as usize;
    match config.render.style {
        RenderStyle::Reference => {
            let board = Role::Board.flat_rgb(config);
            img.data.chunks_exact(3).filter(|p| *p == board).count() > wanted
        }
        RenderStyle::Realistic => {
            let corner = &img.data[..3.min(img.data.len())];
            img.data.chunks_exact(3).filter(|p| *p != corner).count() > wanted
        }
    }
}

/// Background colour outside the busybox (never part of the network's crop).
pub const SKY: [u8; 3] = [200, 214, 229];

/// Which slot a context-scene entity belongs to (so the next mechanism can replace it).
#[derive(Component)]
pub(crate) struct Slot(pub(crate) usize);

impl ContextRenderer {
    /// Mechanisms rendered per frame.
    pub const SLOTS: usize = 8;

    pub fn new(config: &Config) -> Result<Self, RenderError> {
        let cam = &config.camera;
        let mut app = guard_adapter(|| {
            let mut app = App::new();
            app.add_plugins(headless_plugins()).add_plugins(ContextRenderPlugin);
            app
        })?;
        finish_app(&mut app)?;
        let world = app.world_mut();
        insert_scene_assets(world, config);
        let mut targets = Vec::new();
        let mut cameras = Vec::new();
        let size = Framing::Crop.size(cam);
        for slot in 0..Self::SLOTS {
            let target = new_target_image(&mut world.resource_mut::<Assets<Image>>(), size.x, size.y);
            cameras.push(spawn_context_camera(world, config, target.clone(), slot, Framing::Crop));
            targets.push(target);
        }
        Ok(ContextRenderer { app, targets, cameras, config: config.clone(), framing: Framing::Crop, warmed_up: false })
    }

    /// Points every slot's camera at new targets of `framing`'s size (a batch of the other
    /// framing than the last one); the next batch warms up again.
    fn reframe(&mut self, framing: Framing) {
        if self.framing == framing {
            return;
        }
        let cam = &self.config.camera;
        let size = framing.size(cam);
        let world = self.app.world_mut();
        for (target, &camera) in self.targets.iter_mut().zip(&self.cameras) {
            let new = new_target_image(&mut world.resource_mut::<Assets<Image>>(), size.x, size.y);
            let old = std::mem::replace(target, new.clone());
            world.resource_mut::<Assets<Image>>().remove(&old);
            let Ok(mut e) = world.get_entity_mut(camera) else { continue };
            e.insert(RenderTarget::Image(new.into()));
            if let Some(mut c) = e.get_mut::<Camera>() {
                c.sub_camera_view = Some(framing.sub_view(cam));
            }
        }
        self.framing = framing;
        self.warmed_up = false;
    }

    fn set_scene(&mut self, slot: usize, m: &Mechanism) {
        spawn_context_scene(self.app.world_mut(), m, &self.config, slot, self.cameras[slot]);
    }

    /// Full 205 × 154 frames of many mechanisms.
    pub fn render_full_batch(&mut self, mechanisms: &[Mechanism]) -> Result<Vec<RgbImage>, RenderError> {
        self.render_batch(mechanisms, Framing::Full)
    }

    /// Frames of many mechanisms in `framing`, [`Self::SLOTS`] per rendered frame.
    ///
    /// Pipelined: a chunk's scene is extracted by the update that renders it, so the next
    /// chunk is set up right after while the previous readbacks are still in flight.
    fn render_batch(&mut self, mechanisms: &[Mechanism], framing: Framing) -> Result<Vec<RgbImage>, RenderError> {
        self.reframe(framing);
        self.warm_up(mechanisms.first())?;
        let mut slots: Vec<Captured> = Vec::with_capacity(mechanisms.len());
        for chunk in mechanisms.chunks(Self::SLOTS) {
            self.set_chunk(chunk);
            for i in 0..chunk.len() {
                slots.push(request_capture(self.app.world_mut(), self.targets[i].clone()));
            }
            self.app.update();
            wait_for_gpu(self.app.world());
        }
        // The last chunk's readbacks may already be in; otherwise keep pumping (a renderer beside
        // the explorer's window, `explore --continual`, can take dozens of updates on lavapipe).
        let mut images: Vec<Option<RgbImage>> = vec![None; slots.len()];
        for _ in 0..Self::PUMPS {
            if take_ready(&slots, &mut images)? {
                return Ok(images.into_iter().flatten().collect());
            }
            self.app.update();
            wait_for_gpu(self.app.world());
        }
        Err(RenderError::NoFrame { updates: Self::PUMPS })
    }

    /// Updates a batch's last readbacks may take before the renderer gives up.
    const PUMPS: usize = 128;

    /// Puts a chunk's scenes into the slots and switches idle slots off (each active view
    /// costs a full pass on a software renderer).
    fn set_chunk(&mut self, chunk: &[Mechanism]) {
        for (slot, m) in chunk.iter().enumerate() {
            self.set_scene(slot, m);
        }
        for (slot, &camera) in self.cameras.iter().enumerate() {
            if let Some(mut cam) = self.app.world_mut().get_mut::<Camera>(camera) {
                let active = slot < chunk.len();
                if cam.is_active != active {
                    cam.is_active = active;
                }
            }
        }
    }

    /// The first frames read back blank (black, or the sky) while meshes and pipelines
    /// upload: render until slot 0 shows the board.
    fn warm_up(&mut self, first: Option<&Mechanism>) -> Result<(), RenderError> {
        let Some(m) = first.filter(|_| !self.warmed_up) else { return Ok(()) };
        self.set_chunk(std::slice::from_ref(m));
        for _ in 0..20 {
            let slot = request_capture(self.app.world_mut(), self.targets[0].clone());
            let img = wait_for_capture(&mut self.app, &slot, 16)?;
            if shows_board(&img, &self.config) {
                self.warmed_up = true;
                return Ok(());
            }
        }
        Err(RenderError::NoFrame { updates: 20 })
    }

    /// Context images (the network input) of many mechanisms: the crop alone is drawn.
    pub fn render_context_batch(&mut self, mechanisms: &[Mechanism]) -> Result<Vec<RgbImage>, RenderError> {
        self.render_batch(mechanisms, Framing::Crop)
    }

    /// Context images of many mechanisms under look draw `k` of the randomisation
    /// (`RenderConfig::draw`, `training.looks`); draw 0 is [`Self::render_context_batch`].
    pub fn render_context_draw(&mut self, mechanisms: &[Mechanism], k: usize) -> Result<Vec<RgbImage>, RenderError> {
        let base = self.config.render.clone();
        self.config.render = base.draw(k);
        let images = self.render_context_batch(mechanisms);
        self.config.render = base;
        images
    }

    /// The full 205 × 154 frame.
    pub fn render_full(&mut self, m: &Mechanism) -> Result<RgbImage, RenderError> {
        Ok(self.render_full_batch(std::slice::from_ref(m))?.remove(0))
    }

    /// The 116 × 118 network input: the full frame cropped as in §3.2.
    pub fn render_context(&mut self, m: &Mechanism) -> Result<RgbImage, RenderError> {
        Ok(self.render_context_batch(std::slice::from_ref(m))?.remove(0))
    }
}

/// The meshes and materials the configured style's scenes use.
pub fn insert_scene_assets(world: &mut World, config: &Config) {
    insert_context_assets(world, config);
    if config.render.style == RenderStyle::Realistic {
        realistic::insert_realistic_assets(world, config);
    }
}

/// Replaces `slot`'s scene with `m` in the configured style (the realistic style also poses
/// `camera`, whose pose, background and fill are part of the look).
pub fn spawn_context_scene(world: &mut World, m: &Mechanism, config: &Config, slot: usize, camera: Entity) {
    clear_flat_scene(world, slot);
    match config.render.style {
        RenderStyle::Reference => spawn_flat_scene(world, m, config, slot),
        RenderStyle::Realistic => realistic::spawn_realistic_scene(world, m, config, slot, camera),
    }
}

/// The flat-colour meshes and materials every context scene uses.
pub fn insert_context_assets(world: &mut World, config: &Config) {
    let cube = world.resource_mut::<Assets<Mesh>>().add(Cuboid::new(1.0, 1.0, 1.0));
    let cylinder = world.resource_mut::<Assets<Mesh>>().add(Cylinder::new(1.0, 1.0));
    let flat = |rgb: [u8; 3]| FlatMaterial { color: Color::srgb_u8(rgb[0], rgb[1], rgb[2]).to_linear() };
    let roles = [Role::Board, Role::Base, Role::Track, Role::SliderHandle, Role::DoorPlate, Role::DoorHandle];
    let mut mats = world.resource_mut::<Assets<FlatMaterial>>();
    let materials = roles.iter().map(|&r| (r, mats.add(flat(r.flat_rgb(config))))).collect();
    // The reference's floor is a checkered plane outside the crop; a flat floor stands in.
    let floor = mats.add(flat([96, 110, 134]));
    world.insert_resource(SceneAssets { cube, cylinder, materials, floor });
}

/// The reference camera rendering render layer `slot + 1` into `target`.
pub fn spawn_context_camera(world: &mut World, config: &Config, target: Handle<Image>, slot: usize, framing: Framing) -> Entity {
    let cam = &config.camera;
    let eye = Vec3::from_array(cam.eye.map(|v| v as f32));
    let look = Vec3::from_array(cam.target.map(|v| v as f32));
    world
        .spawn((
            Camera3d::default(),
            Camera {
                clear_color: ClearColorConfig::Custom(Color::srgb_u8(SKY[0], SKY[1], SKY[2])),
                // A sub-pixel shift of the whole view reproduces the reference's pixel sampling.
                sub_camera_view: Some(framing.sub_view(cam)),
                order: slot as isize,
                ..default()
            },
            RenderTarget::Image(target.clone().into()),
            Projection::Perspective(PerspectiveProjection {
                fov: (cam.vertical_fov_deg as f32).to_radians(),
                aspect_ratio: cam.width as f32 / cam.height as f32,
                near: 0.01,
                far: 100.0,
                ..default()
            }),
            Transform::from_translation(eye).looking_at(look, Vec3::Z),
            RenderLayers::layer(slot + 1),
            // GPU-driven indirect drawing adds compute passes per view, which dominate
            // small frames on a software rasteriser.
            bevy::render::view::NoIndirectDrawing,
        ))
        .insert(match config.render.style {
            RenderStyle::Reference => (Msaa::Off, Tonemapping::None, DebandDither::Disabled),
            RenderStyle::Realistic => {
                let msaa = if config.render.msaa == 4 { Msaa::Sample4 } else { Msaa::Off };
                (msaa, Tonemapping::TonyMcMapface, DebandDither::Disabled)
            }
        })
        .id()
}

/// Removes the context scene of `slot`.
pub fn clear_flat_scene(world: &mut World, slot: usize) {
    let old: Vec<Entity> = world.query::<(Entity, &Slot)>().iter(world).filter(|(_, s)| s.0 == slot).map(|(e, _)| e).collect();
    for e in old {
        world.despawn(e);
    }
}

/// Spawns the flat-coloured busybox for the context camera of `slot`.
pub fn spawn_flat_scene(world: &mut World, m: &Mechanism, config: &Config, slot: usize) {
    let layer = RenderLayers::layer(slot + 1);
    let assets = world.resource::<SceneAssets>();
    let (cube, cylinder, floor) = (assets.cube.clone(), assets.cylinder.clone(), assets.floor.clone());
    let materials = assets.materials.clone();
    let (moving_t, moving_r) = crate::sim::rest_pose(m, config);
    let world_from_moving = Transform::from_translation(moving_t.as_vec3()).with_rotation(moving_r);
    for p in busybox_scene(m, config) {
        let local = primitive_transform(&p);
        let transform = if p.moving { world_from_moving * local } else { local };
        let mesh = match p.shape {
            Shape::Box { .. } => cube.clone(),
            Shape::Cylinder { .. } => cylinder.clone(),
        };
        let mat = materials.iter().find(|(r, _)| *r == p.role).map(|(_, h)| h.clone()).unwrap_or_default();
        world.spawn((Mesh3d(mesh), MeshMaterial3d(mat), transform, Slot(slot), layer.clone()));
    }
    world.spawn((
        Mesh3d(cube),
        MeshMaterial3d(floor),
        Transform::from_xyz(0.0, 0.0, -0.0005).with_scale(Vec3::new(6.0, 6.0, 0.001)),
        Slot(slot),
        layer,
    ));
}

/// Transform of a primitive built on unit meshes (unit cube; cylinder of radius 1, length 1 along y).
pub fn primitive_transform(p: &scene::Primitive) -> Transform {
    let scale = match p.shape {
        Shape::Box { size } => size.as_vec3(),
        Shape::Cylinder { radius, length } => Vec3::new(radius as f32, length as f32, radius as f32),
    };
    Transform { translation: p.translation.as_vec3(), rotation: p.rotation.as_quat(), scale }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::render::render_resource::{Extent3d, TextureDimension};

    /// A start-up panic is named by what it says: bevy's no-GPU message asks for a driver, a
    /// surface failure for a display, and any other panic keeps its own words.
    #[test]
    fn a_startup_panic_is_not_always_a_missing_gpu() {
        let missing = guard_adapter(|| panic!("Unable to find a GPU! Make sure you have installed required drivers!"));
        assert!(matches!(missing, Err(RenderError::NoAdapter { .. })), "{missing:?}");
        assert!(missing.unwrap_err().to_string().contains("mesa-vulkan-drivers"));
        let surface = guard_adapter(|| panic!("Failed to create wgpu surface: no display"));
        assert!(matches!(surface, Err(RenderError::NoSurface { .. })), "{surface:?}");
        let other = guard_adapter::<()>(|| panic!("index out of bounds: the len is 3 but the index is 7\nsecond line"));
        match other {
            Err(RenderError::StartupPanic { detail }) => assert_eq!(detail, "index out of bounds: the len is 3 but the index is 7"),
            e => panic!("expected StartupPanic, got {e:?}"),
        }
        assert_eq!(guard_adapter(|| 5).unwrap(), 5);
    }

    /// Every renderer builds its mesh uniforms on the CPU (`cpu_mesh_preprocessing`), and its
    /// render phases know it: with the GPU's path still announced they would draw nothing. (The
    /// render world is inspected with pipelined rendering off, which keeps it in the app.)
    #[test]
    fn meshes_are_preprocessed_on_the_cpu_and_still_drawn() {
        use bevy::render::batching::gpu_preprocessing::{GpuPreprocessingMode, GpuPreprocessingSupport};
        let mut app = guard_adapter(|| {
            let mut app = App::new();
            app.add_plugins(headless_plugins().disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>());
            app
        })
        .expect("a GPU adapter (mesa-vulkan-drivers)");
        finish_app(&mut app).expect("a render device");
        app.update();
        let support = app.sub_app(bevy::render::RenderApp).world().resource::<GpuPreprocessingSupport>();
        assert!(support.max_supported_mode == GpuPreprocessingMode::None, "GPU preprocessing still announced");
        let c = Config::default();
        let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
        let m = Mechanism::from_seed(crate::mechanism::MechanismKind::Slider, 3, &c);
        let img = renderer.render_context(&m).expect("a frame");
        let red = scene::Role::SliderHandle.flat_rgb(&c);
        assert!((0..img.height).any(|y| (0..img.width).any(|x| img.pixel(x, y) == red)), "the handle is drawn");
    }

    /// Context images are drawn as the crop alone (`Framing::Crop`). In the reference style they
    /// are the full frames' crops byte for byte; in the realistic style the narrower projection
    /// moves a few edge samples by float rounding (at most 0.1 % of the pixels: the shadows'
    /// cascade is the full frame's). Switching framing and back gives the same images.
    #[test]
    fn context_images_are_the_full_frames_cropped() {
        use crate::mechanism::MechanismKind::{Door, Slider};
        let mut randomised = Config::default();
        randomised.render.style = RenderStyle::Realistic;
        randomised.render.randomise = Some(crate::config::Randomise::default());
        for (c, most_differing) in [(Config::default(), 0), (randomised, 14)] {
            // Ten mechanisms: a full chunk of slots and a part of one.
            let mechs: Vec<Mechanism> = (0..5).flat_map(|s| [Slider, Door].map(|k| Mechanism::from_seed(k, s, &c))).collect();
            let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
            let crops = renderer.render_context_batch(&mechs).expect("context images");
            let full = renderer.render_full_batch(&mechs).expect("full frames");
            assert_eq!(renderer.render_context_batch(&mechs).expect("context images"), crops, "{}", c.render.label());
            for (k, (crop, frame)) in crops.iter().zip(&full).enumerate() {
                let want = frame.crop(c.camera.crop_rows, c.camera.crop_cols);
                assert_eq!((crop.width, crop.height, frame.width), (want.width, want.height, c.camera.width));
                let differing = crop.data.chunks_exact(3).zip(want.data.chunks_exact(3)).filter(|(a, b)| a != b).count();
                assert!(differing <= most_differing, "{} image {k}: {differing} pixels differ", c.render.label());
            }
        }
    }

    #[test]
    fn captures_convert_to_rgb_and_a_capture_without_pixels_is_an_error() {
        let size = Extent3d { width: 2, height: 1, depth_or_array_layers: 1 };
        let px = vec![10, 20, 30, 255, 40, 50, 60, 255];
        let rgba = Image::new(size, TextureDimension::D2, px.clone(), TextureFormat::Rgba8UnormSrgb, RenderAssetUsages::all());
        assert_eq!(rgba_to_rgb(rgba).unwrap().data, [10, 20, 30, 40, 50, 60]);
        let bgra = Image::new(size, TextureDimension::D2, px, TextureFormat::Bgra8UnormSrgb, RenderAssetUsages::all());
        assert_eq!(rgba_to_rgb(bgra).unwrap().data, [30, 20, 10, 60, 50, 40], "window surfaces are BGRA");
        let mut empty = Image::new_uninit(size, TextureDimension::D2, TextureFormat::Rgba8UnormSrgb, RenderAssetUsages::all());
        empty.data = None;
        assert!(matches!(rgba_to_rgb(empty), Err(RenderError::NoPixels { width: 2, height: 1 })));
    }
}
