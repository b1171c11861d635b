//! Jobs side by side (`model_workers`), in three phases: every model's data (collection and
//! renders, parallel inside), then the models' trainings `model_workers` at a time with one
//! libtorch thread each, then the baselines and evaluations (parallel inside), as many at a time.
//!
//! Why phases: collection and evaluation already fill both cores through rayon, and a
//! one-thread training beside them only time-slices; two trainings side by side are where the
//! second core gains (libtorch's two-thread convolutions of this size reach 1.5× one thread,
//! two one-thread trainings 1.6×: docs/results/studies/training-profile.md, "Jobs side by side").

use super::{ExperimentConfig, ExperimentError, Job, ProtocolFolder, Runner, Unit};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, mpsc};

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
        if let Job::Model(id) = job
            && let Some(dataset) = runner.model_data(id, log)?
        {
            trainings.push_back((k, (id, dataset)));
        }
    }
    in_workers(exp, layout, trainings, log, |runner, (id, dataset), say| runner.train_model(id, &dataset, say))?;
    // Evaluations side by side too: each one's longest sessions, which leave a core idle when
    // it runs alone, are filled by the other's.
    let units = in_workers(exp, layout, jobs.into_iter().collect(), log, |runner, job, say| match job {
        Job::Baseline { domain, agent } => Ok(vec![runner.baseline(domain, agent, say)?]),
        Job::Model(id) => runner.evaluate_model(id, say),
    })?;
    Ok(units.into_iter().flatten().collect())
}

/// What a worker tells the thread that logs.
enum Message<T> {
    Log(String),
    Done(usize, Result<T, ExperimentError>),
}

/// `work` on each (index, item), `exp.model_workers` at a time on threads with one libtorch
/// thread and a [`Runner`] each; the results in index order. A failure stops further items
/// from starting, and the first failed item's error (in index order) is returned.
fn in_workers<I: Send, T: Send>(
    exp: &ExperimentConfig,
    layout: &ProtocolFolder,
    items: VecDeque<(usize, I)>,
    log: &mut dyn FnMut(&str),
    work: impl Fn(&mut Runner, I, &mut dyn FnMut(&str)) -> Result<T, ExperimentError> + Sync,
) -> Result<Vec<T>, ExperimentError> {
    let workers = exp.model_workers.clamp(1, items.len().max(1));
    let queue = Mutex::new(items);
    let failed = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Message<T>>();
    let mut done = vec![];
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let (tx, queue, failed, work) = (tx.clone(), &queue, &failed, &work);
            scope.spawn(move || {
                tch::set_num_threads(1);
                let mut runner = Runner::new(exp, layout.clone(), Some(1));
                while !failed.load(Ordering::SeqCst) {
                    let Some((k, item)) = queue.lock().ok().and_then(|mut q| q.pop_front()) else { break };
                    // The receiver outlives every worker (this scope drains it), so a send
                    // fails only if the logging thread itself panicked.
                    let mut say = |m: &str| drop(tx.send(Message::Log(m.to_string())));
                    let result = work(&mut runner, item, &mut say);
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
    done.into_iter().map(|(_, result)| result).collect()
}
