//! Jobs side by side (`model_workers`), in three phases: every model's data (collection and
//! renders, parallel inside), then the models' trainings `model_workers` at a time with one
//! libtorch thread each, then the baselines and evaluations (parallel inside) in job order.
//!
//! Why phases: collection and evaluation already fill both cores through rayon, and a
//! one-thread training beside them only time-slices; two trainings side by side are where the
//! second core gains (libtorch's two-thread convolutions of this size reach 1.5× one thread,
//! two one-thread trainings 1.6×: docs/results/studies/training-profile.md, "Jobs side by side").

use super::{ExperimentConfig, ExperimentError, Job, ProtocolFolder, Runner, Unit};
use crate::prior::dataset::Dataset;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, mpsc};

/// What a training worker tells the thread that logs.
enum Message {
    Log(String),
    Done(usize, Result<(), ExperimentError>),
}

/// Runs `jobs` (index, job) in the three phases; units come back in job order, the bytes of
/// one-thread trainings one at a time. A failed training stops the others from starting, and
/// its error (the first in job order) is returned before any evaluation.
pub(super) fn side_by_side(
    exp: &ExperimentConfig,
    layout: &ProtocolFolder,
    jobs: Vec<(usize, Job)>,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Unit>, ExperimentError> {
    // libtorch's intra-op threads are per calling thread: one here too, so that the
    // evaluations' image encodings are the same bits whichever thread runs them.
    let threads = tch::get_num_threads();
    tch::set_num_threads(1);
    let units = phases(exp, layout, jobs, log);
    tch::set_num_threads(threads);
    units
}

fn phases(
    exp: &ExperimentConfig,
    layout: &ProtocolFolder,
    jobs: Vec<(usize, Job)>,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Unit>, ExperimentError> {
    let mut runner = Runner::new(exp, layout.clone(), None);
    let mut trainings = VecDeque::new();
    for &(k, job) in &jobs {
        if let Job::Model { domain, strategy, model } = job
            && let Some(dataset) = runner.model_data(domain, strategy, model, log)?
        {
            trainings.push_back((k, job, dataset));
        }
    }
    train_side_by_side(exp, layout, trainings, log)?;
    let mut units = vec![];
    for (_, job) in jobs {
        match job {
            Job::Baseline { domain, agent } => units.push(runner.baseline(domain, agent, log)?),
            Job::Model { domain, strategy, model } => units.extend(runner.evaluate_model(domain, strategy, model, log)?),
        }
    }
    Ok(units)
}

/// The models' trainings, `exp.model_workers` at a time, each worker with one libtorch thread.
fn train_side_by_side(
    exp: &ExperimentConfig,
    layout: &ProtocolFolder,
    trainings: VecDeque<(usize, Job, Dataset)>,
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let workers = exp.model_workers.clamp(1, trainings.len().max(1));
    let queue = Mutex::new(trainings);
    let failed = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Message>();
    let mut done = vec![];
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let (tx, queue, failed) = (tx.clone(), &queue, &failed);
            scope.spawn(move || {
                tch::set_num_threads(1);
                let mut runner = Runner::new(exp, layout.clone(), Some(1));
                while !failed.load(Ordering::SeqCst) {
                    let Some((k, job, dataset)) = queue.lock().ok().and_then(|mut q| q.pop_front()) else { break };
                    let Job::Model { domain, strategy, model } = job else { continue };
                    // The receiver outlives every worker (this scope drains it), so a send
                    // fails only if the logging thread itself panicked.
                    let mut say = |m: &str| drop(tx.send(Message::Log(m.to_string())));
                    let result = runner.train_model(domain, strategy, model, &dataset, &mut say);
                    if result.is_err() {
                        failed.store(true, Ordering::SeqCst);
                    }
                    if tx.send(Message::Done(k, result)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for message in rx {
            match message {
                Message::Log(line) => log(&line),
                Message::Done(k, result) => done.push((k, result)),
            }
        }
    });
    done.sort_by_key(|(k, _)| *k);
    done.into_iter().try_for_each(|(_, result)| result)
}
