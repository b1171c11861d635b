//! The network prior in the explorer: prior files loaded once per path (A and B through the same
//! two methods), and one context-image capture per mechanism encoded by them.

use super::fault::{Fault, PriorStage};
use super::state::{ExplorerState, LoadedPrior};
use super::view;
use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::PriorModel;
use bevy::prelude::*;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Loaded prior files (one network or an ensemble) by path (libtorch tensors are not `Sync`: a
/// non-send resource). Priors A and B load and encode through the same two methods.
#[derive(Default)]
pub struct PriorFiles(HashMap<PathBuf, Result<PriorModel, Arc<crate::prior::PriorError>>>);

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
    ) -> Result<LoadedPrior, Fault> {
        let fault = |stage, source| Fault::Prior { stage, path: path.to_path_buf(), cause: source };
        let (load, encode) = if b { (PriorStage::LoadB, PriorStage::EncodeB) } else { (PriorStage::Load, PriorStage::Encode) };
        let policy = crate::action::PolicyType::matched(mechanism.kind());
        let model = self.load(path, mechanism.kind(), config).map_err(|e| fault(load, e))?;
        let prior = model.encode(policy, crop, config).map_err(|e| fault(encode, Arc::new(e)))?;
        Ok(LoadedPrior::new(prior, model.summary(), policy, config))
    }
}

/// The context-image capture that feeds the prior's image encoder.
#[derive(Resource, Default)]
pub struct PriorCapture {
    slot: Option<crate::render::Captured>,
    mechanism: Option<Mechanism>,
}

/// Encodes the current mechanism's context image with the prior network, once per mechanism.
pub fn prior_system(world: &mut World) {
    let (needed, mechanism, path, config) = {
        let s = world.resource::<ExplorerState>();
        (s.waiting_for_prior() && s.prior_error().is_none(), s.mechanism(), s.prior_path().to_path_buf(), s.config().clone())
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
        world.resource_mut::<ExplorerState>().prior_failed(e);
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
    // The context camera draws the network's crop alone (`render::Framing::Crop`).
    let crop = match crate::render::rgba_to_rgb(img) {
        Ok(crop) => crop,
        Err(e) => {
            world.resource_mut::<ExplorerState>().report(Fault::Capture(Arc::new(e)));
            return;
        }
    };
    if !crate::render::shows_board(&crop, &config) {
        // Rendered before the scene's assets were uploaded: capture again.
        world.resource_mut::<PriorCapture>().slot = None;
        return;
    }
    if let Some(path) = std::env::var_os("ARTICULATE_DUMP_CONTEXT")
        && let Err(e) = crop.save_png(std::path::Path::new(&path))
    {
        bevy::log::warn!("ARTICULATE_DUMP_CONTEXT: {e}");
    }
    let encoded = world.non_send_mut::<PriorFiles>().encode(&path, &crop, mechanism, &config, false);
    let mut s = world.resource_mut::<ExplorerState>();
    let loaded = match encoded {
        Ok(p) => p,
        Err(e) => return s.prior_failed(e),
    };
    if s.mechanism() == mechanism {
        s.set_prior(loaded);
        if let Some(path_b) = s.prior_b_path().map(std::path::Path::to_path_buf) {
            encode_prior_b(world, &path_b, &crop, mechanism, &config);
        }
    }
}

/// Loads the comparison prior B and encodes the same context image with it.
fn encode_prior_b(world: &mut World, path: &std::path::Path, crop: &crate::raster::RgbImage, mechanism: Mechanism, config: &Config) {
    let encoded = world.non_send_mut::<PriorFiles>().encode(path, crop, mechanism, config, true);
    let mut s = world.resource_mut::<ExplorerState>();
    match encoded {
        Ok(p) => s.set_prior_b(p),
        Err(e) => {
            s.prior_b_failed(e);
            world.non_send_mut::<PriorFiles>().forget(path);
        }
    }
}
