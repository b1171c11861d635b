//! Jobs side by side (`model_workers`): each worker thread takes the next job in the protocol's
//! order and runs it with its own [`Runner`] (its own renderer; the output folder is shared,
//! its writes are per unit or locked). Units come back in job order, as one at a time gives them.

use super::{ExperimentConfig, ExperimentError, Job, ProtocolFolder, Runner, Unit};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, mpsc};

/// What a worker tells the thread that logs.
enum Message {
    Log(String),
    Done(usize, Result<Vec<Unit>, ExperimentError>),
}

/// Runs `jobs` (index, job) `exp.model_workers` at a time; the first failed job's error (in job
/// order) is returned once the jobs already started have finished, and no further job starts.
pub(super) fn side_by_side(
    exp: &ExperimentConfig,
    layout: &ProtocolFolder,
    jobs: Vec<(usize, Job)>,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Unit>, ExperimentError> {
    let workers = exp.model_workers.clamp(1, jobs.len().max(1));
    let queue = Mutex::new(VecDeque::from(jobs));
    let failed = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Message>();
    let mut done = vec![];
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let (tx, queue, failed) = (tx.clone(), &queue, &failed);
            scope.spawn(move || {
                // libtorch's intra-op threads are per calling thread: one each, so that the jobs
                // share the cores instead of oversubscribing them (and the bits do not depend
                // on which worker ran a job).
                tch::set_num_threads(1);
                let mut runner = Runner::new(exp, layout.clone(), Some(1));
                while !failed.load(Ordering::SeqCst) {
                    let Some((k, job)) = queue.lock().ok().and_then(|mut q| q.pop_front()) else { break };
                    // The receiver outlives every worker (this scope drains it), so a send
                    // fails only if the logging thread itself panicked.
                    let mut say = |m: &str| drop(tx.send(Message::Log(m.to_string())));
                    let result = runner.job(job, &mut say);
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
    let mut units = vec![];
    for (_, result) in done {
        units.extend(result?);
    }
    Ok(units)
}
