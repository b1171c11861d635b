//! `articulate continual`: the closed loop (library: `experiment::continual`).

use anyhow::{Context, Result};
use articulate::experiment::continual::{self, ContinualConfig, Progress};
use articulate::experiment::protocol::Shard;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ContinualArgs {
    /// Output folder (overrides the file's `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Evaluation seeds from S (overrides the file's `eval_seed_start`; e.g. validation seeds 900000).
    #[arg(long)]
    pub eval_seed_start: Option<u64>,
    /// Run only shard INDEX/COUNT of the domains; then `--merge` writes the results.
    #[arg(long, conflicts_with = "merge")]
    pub shard: Option<Shard>,
    /// Compute nothing: read every domain's pieces from the output folder and write the results.
    #[arg(long)]
    pub merge: bool,
}

impl ContinualArgs {
    /// `file` is the continual file named by `--config`.
    pub fn run(self, file: Option<PathBuf>) -> Result<()> {
        let path = file.context("say which loop to run: articulate continual --config experiments/continual.toml")?;
        let mut exp = ContinualConfig::load(&path).context("loading the continual file")?;
        if let Some(o) = self.out {
            exp.out = Some(o);
        }
        if let Some(s) = self.eval_seed_start {
            exp.eval_seed_start = s;
        }
        let t0 = std::time::Instant::now();
        let bar = super::progress_bar((exp.mechanisms * exp.domains.len()) as u64, "stream mechanisms");
        let report = |domain, p: Progress| {
            match p {
            Progress::Stream { .. } => bar.inc(1),
            Progress::Epoch { mechanisms, epoch, of } => bar.set_message(format!("{domain}: retraining on {mechanisms}, epoch {epoch}/{of}")),
            Progress::Evaluated(c) => bar.suspend(|| tracing::info!(
                "[{:>7.1} s] {domain} after {:>4} mechanisms ({:>6} interactions): CPP {} ({}-{}), NN-only {:.0} %, CPP-T {:.0} %, stream {} (retrain {:.1} s)",
                t0.elapsed().as_secs_f64(),
                c.mechanisms,
                c.interactions_spent,
                c.cpp_median,
                c.cpp_q25,
                c.cpp_q75,
                100.0 * c.nn_only_success_rate,
                100.0 * c.cpp_t_success_rate,
                c.stream_median,
                c.train_seconds
            )),
        }
        };
        continual::run(&exp, articulate::experiment::run_folder::Mode::of(self.shard, self.merge), &report)
            .context("running the closed loop")?;
        bar.finish_and_clear();
        tracing::info!("done in {:.1} s; results in {}", t0.elapsed().as_secs_f64(), exp.out_dir().display());
        Ok(())
    }
}
