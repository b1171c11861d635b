//! The protocol's trainings: the models of every L (the warm-start chain, or each L from
//! scratch), the pre-trained GP's kernels, and their timing lines.

use super::*;

/// A model's collected data, how many of its interactions per mechanism a training uses
/// (M per collecting pass of the strategy), and the config its domain trains with.
#[derive(Clone, Copy)]
pub(super) struct TrainingData<'a> {
    pub(super) dataset: &'a Dataset,
    pub(super) per_mechanism: usize,
    pub(super) config: &'a Config,
    /// Where the trainings' timings go.
    pub(super) run: &'a RunFolder,
}

/// The models of every L: the warm-start chain, or each L from scratch (those not written yet).
pub(super) fn train_models(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ckpt_of: &(dyn Fn(usize) -> PathBuf + Sync),
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    if exp.warm_start {
        return train_chain(exp, data, tag, model, ckpt_of, log);
    }
    let mut missing: Vec<usize> = exp.ls.iter().copied().filter(|&l| !ckpt_of(l).exists()).collect();
    missing.sort_unstable_by(|a, b| b.cmp(a));
    train_all(exp, data, tag, model, &missing, ckpt_of, log)
}

/// The pre-trained GP of each L: the blind checkpoint with one kernel fitted across its L
/// training mechanisms (`pretrain::fit_shared_kernel`), written beside it.
pub(super) fn pretrain_kernels(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    layout: &ProtocolFolder,
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let domain = data.dataset.domain;
    for &l in &exp.ls {
        let out = layout.pretrained_prior(tag, l);
        if out.exists() {
            continue;
        }
        let t0 = std::time::Instant::now();
        let (mut net, info) = load_checkpoint(&layout.blind_checkpoint(tag, l), Some(domain), data.config, tch::Device::Cpu)?;
        let fitted = crate::experiment::pretrain::fit_shared_kernel(&data.dataset.prefix(l, data.per_mechanism), &net, data.config)?;
        net.pretrained_kernel = Some(fitted.kernel.clone());
        crate::prior::save_checkpoint(&net, &out, domain, &info.provenance)?;
        let seconds = t0.elapsed().as_secs_f64();
        data.run.note_time("pretrain-kernel", tag, Some(l), seconds, None)?;
        let k = &fitted.kernel;
        log(&format!(
            "{tag} L={l}: pre-trained kernel σ_f² {:.3e}, ℓ {:.3?}, σₙ² {:.1e} in {seconds:.1} s",
            k.signal_variance, k.length_scales, k.noise_variance
        ));
    }
    Ok(())
}

/// The warm-start chain (`warm_start`): the model of each L in increasing order, each starting
/// from the previous L's checkpoint (the smallest from scratch). Checkpoints already written are
/// kept and start the next, so a killed chain resumes at its first missing L.
fn train_chain(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ckpt_of: &dyn Fn(usize) -> PathBuf,
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let mut ls = exp.ls.clone();
    ls.sort_unstable();
    ls.dedup();
    let mut config = data.config.clone();
    config.training.seed = model as u64;
    let device = crate::prior::train::tch_device(config.training.device)?;
    // A curriculum's starting checkpoint; the no-image twin starts from scratch.
    let start = exp.warm_start_from(data.dataset.domain).filter(|_| !config.network.blind);
    let mut previous: Option<PathBuf> = start.map(Path::to_path_buf);
    let mut previous_l = 0;
    let epochs = config.training.epochs;
    for l in ls {
        let path = ckpt_of(l);
        config.training.epochs = link_epochs(epochs, exp.warm_start_min_epochs, previous_l, l);
        previous_l = l;
        if !path.exists() {
            let t0 = std::time::Instant::now();
            let init = previous.as_ref().map(|p| load_checkpoint(p, Some(data.dataset.domain), &config, device)).transpose()?;
            let from = previous.as_ref().map(|p| p.display().to_string());
            let ds = data.dataset.prefix(l, data.per_mechanism);
            let logs = crate::experiment::train_to_checkpoint_from(
                &ds,
                &config,
                init.as_ref().map(|(net, _)| net),
                from,
                &path,
                tag,
                &mut |_| {},
            )?;
            let seconds = t0.elapsed().as_secs_f64();
            note_training(data.run, tag, l, seconds, &logs)?;
            log(&format!("{tag} L={l}: trained in {seconds:.1} s (warm start)"));
        }
        previous = Some(path);
    }
    Ok(())
}

/// The epochs of the chain's link from `previous_l` to `l` mechanisms (`warm_start_min_epochs`).
fn link_epochs(epochs: usize, min_epochs: Option<usize>, previous_l: usize, l: usize) -> usize {
    match min_epochs {
        Some(min) if previous_l > 0 => (epochs * (l - previous_l)).div_ceil(l).max(min).min(epochs),
        _ => epochs,
    }
}

/// Trains a model for each L in `ls` (largest first), `exp.training_workers` at a time.
fn train_all(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ls: &[usize],
    ckpt_of: &(dyn Fn(usize) -> PathBuf + Sync),
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let workers = exp.training_workers.clamp(1, ls.len().max(1));
    let threads = if workers > 1 { 1 } else { data.config.training.threads };
    let queue = std::sync::Mutex::new(ls.to_vec());
    let (tx, rx) = std::sync::mpsc::channel::<Result<String, ExperimentError>>();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let (tx, queue) = (tx.clone(), &queue);
            scope.spawn(move || {
                while let Some(l) = queue.lock().ok().and_then(|mut q| if q.is_empty() { None } else { Some(q.remove(0)) }) {
                    let t0 = std::time::Instant::now();
                    let ds = data.dataset.prefix(l, data.per_mechanism);
                    // Model k trains with seed k (resolved.json says so; each checkpoint records it).
                    let mut config = data.config.clone();
                    config.training.seed = model as u64;
                    config.training.threads = threads;
                    let done = crate::experiment::train_to_checkpoint(&ds, &config, &ckpt_of(l), tag, &mut |_| {}).and_then(|logs| {
                        let seconds = t0.elapsed().as_secs_f64();
                        note_training(data.run, tag, l, seconds, &logs)?;
                        Ok(format!("{tag} L={l}: trained in {seconds:.1} s"))
                    });
                    let failed = done.is_err();
                    if tx.send(done).is_err() || failed {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for message in rx {
            log(&message?);
        }
        Ok(())
    })
}

/// The training's timing lines: its whole seconds, then its parts summed over the epochs
/// (`EpochProfile`) with the images the encoder ran on.
fn note_training(
    run: &RunFolder,
    tag: &str,
    l: usize,
    seconds: f64,
    logs: &[crate::prior::train::EpochLog],
) -> Result<(), ExperimentError> {
    let p = crate::prior::train::EpochProfile::total(logs);
    let epochs: f64 = logs.iter().map(|e| e.seconds).sum();
    run.note_time("train", tag, Some(l), seconds, Some(p.train_encodes + p.validation_encodes))?;
    let parts = [
        ("train.data", p.data_s, None),
        ("train.encoder-forward", p.encoder_s, Some(p.train_encodes)),
        ("train.head-forward", p.head_s, None),
        ("train.backward-step", p.backward_s, None),
        ("train.validation", p.validation_s, Some(p.validation_encodes)),
        ("train.other", (seconds - p.data_s - p.encoder_s - p.head_s - p.backward_s - p.validation_s).max(0.0), None),
        ("train.epochs", epochs, None),
    ];
    for (phase, s, n) in parts {
        run.note_time(phase, tag, Some(l), s, n)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chain's epochs per link: the recipe's everywhere unless asked, then in proportion to
    /// the new mechanisms with a floor, never more than the recipe's.
    #[test]
    fn link_epochs_follow_the_new_data() {
        assert_eq!([10, 20, 100].map(|l| link_epochs(40, None, l - 10, l)), [40, 40, 40]);
        assert_eq!(link_epochs(40, Some(10), 0, 10), 40, "the first link from scratch");
        assert_eq!(link_epochs(40, Some(10), 10, 20), 20);
        assert_eq!(link_epochs(40, Some(10), 90, 100), 10, "4 by the data, the floor");
        assert_eq!(link_epochs(40, Some(50), 10, 20), 40, "never above the recipe");
    }
}
