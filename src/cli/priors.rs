//! `articulate priors`: the shipped priors, their provenance read from the checkpoints, checked
//! against `assets/priors/manifest.toml`; `--evaluate` measures their test scores again.

use anyhow::{Context, Result, bail};
use articulate::config::Config;
use articulate::experiment::Summary;
use articulate::prior::PriorModel;
use articulate::prior::manifest::{Entry, Manifest, TestScores};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct PriorsArgs {
    /// The priors folder (its manifest.toml lists the files).
    #[arg(long, default_value = "assets/priors")]
    pub dir: PathBuf,
    /// Also evaluate each prior on its test seeds (CPP, NN-only and CPP-T from one CPP session
    /// per mechanism, as the protocol does) and compare with the manifest's scores.
    #[arg(long)]
    pub evaluate: bool,
    /// With --evaluate: these mechanisms instead of the manifest's test seeds (compared with the
    /// manifest only when they are the same seeds).
    #[arg(long, requires = "evaluate")]
    pub seed_start: Option<u64>,
    #[arg(long, requires = "evaluate")]
    pub count: Option<usize>,
    /// Only the entries of this tier (`articulate priors` lists them all).
    #[arg(long)]
    pub tier: Option<String>,
    /// Write what was listed (and measured) here as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

impl PriorsArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let manifest = Manifest::load(&self.dir).context("reading the priors' manifest")?;
        let mut problems: Vec<String> = manifest.unlisted(&self.dir).iter().map(ToString::to_string).collect();
        let shown = |e: &Entry| self.tier.as_ref().is_none_or(|t| &e.tier == t);
        let entries: Vec<&Entry> = manifest.priors.iter().filter(|e| shown(e)).collect();
        if entries.is_empty() {
            let mut tiers: Vec<&str> = vec![];
            for e in &manifest.priors {
                if !tiers.contains(&e.tier.as_str()) {
                    tiers.push(&e.tier);
                }
            }
            bail!("no prior of tier {:?} in the manifest (tiers: {})", self.tier, tiers.join(", "));
        }
        let scores_of = match (self.evaluate, self.seed_start.is_some() || self.count.is_some()) {
            (false, _) => "the manifest's",
            (true, false) => "measured now, on each prior's test seeds",
            (true, true) => "measured now",
        };
        println!("Shipped priors in {} (scores {scores_of}):\n", self.dir.display());
        println!("| file | tier | domain | provenance (from the checkpoint) | seeds | CPP | NN-only | CPP-T |");
        println!("|---|---|---|---|---|---|---|---|");
        let mut rows = vec![];
        // Every entry is checked, each file loaded once; the tier filter only chooses the rows.
        for e in &manifest.priors {
            let model = match e.load(&self.dir, config) {
                Ok(model) => model,
                Err(d) => {
                    problems.push(d.to_string());
                    continue;
                }
            };
            problems.extend(e.agrees_with(&model).iter().map(ToString::to_string));
            if !shown(e) {
                continue;
            }
            let seeds = (self.seed_start.unwrap_or(e.test.seed_start), self.count.unwrap_or(e.test.count));
            // Each prior sees the images it was trained on, unless --config names a style.
            let provenance = model.members().first().map(|(_, info)| info.provenance.clone()).unwrap_or_default();
            let config = &Config { render: provenance.render_for(&config.render), ..config.clone() };
            let measured = if self.evaluate { Some(measure(config, e, &model, seeds)?) } else { None };
            let comparable = seeds == (e.test.seed_start, e.test.count) && config.render == provenance.trained_render();
            if let Some(m) = measured.filter(|m| comparable && *m != e.test) {
                problems.push(format!("{}: measured {} but the manifest says {}", e.file.display(), scores(&m), scores(&e.test)));
            }
            println!("| {} | {} | {} | {} | {} |", e.file.display(), e.tier, e.domain, model.summary(), cells(&measured.unwrap_or(e.test)));
            rows.push(serde_json::json!({"entry": e, "provenance": model.summary(), "measured": measured, "render": config.render}));
        }
        println!("\nTo rebuild:");
        for e in &entries {
            println!("  {}: {}", e.file.display(), e.reproduce);
        }
        if let Some(path) = &self.json {
            let out = serde_json::json!({"priors": rows, "resolved": config, "git_hash": articulate::GIT_HASH});
            articulate::fsutil::write_atomic(path, serde_json::to_string_pretty(&out)?)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        if !problems.is_empty() {
            bail!("the priors and their manifest disagree:\n  {}", problems.join("\n  "));
        }
        Ok(())
    }
}

/// The entry's scores measured on `count` mechanisms from `seed_start`: one CPP session per mechanism gives all three.
fn measure(config: &Config, e: &Entry, model: &PriorModel, (seed_start, count): (u64, usize)) -> Result<TestScores> {
    anyhow::ensure!(count > 0, "--count 0 evaluates no mechanism: give at least 1");
    let path = e.file.display().to_string();
    let priors = articulate::experiment::mechanism_priors(model, e.domain, seed_start, count, config)
        .with_context(|| format!("encoding {path}'s test mechanisms"))?;
    let t = config.protocol.cpp_t_steps;
    tracing::info!("evaluating {path} on {count} {} from {seed_start}", e.domain);
    let out = articulate::experiment::evaluate_cpp_family(e.domain, seed_start, count, t, config, &priors)?;
    let cpp: Vec<_> = out.iter().map(|o| o.cpp.clone()).collect();
    let s = Summary::of(&cpp, config.protocol.max_interactions);
    let successes = |f: fn(&articulate::episode::CppFamilyOutcome) -> bool| out.iter().filter(|o| f(o)).count();
    Ok(TestScores {
        seed_start,
        count,
        cpp: [s.median, s.q25, s.q75],
        nn_only: successes(|o| o.nn_only.success),
        cpp_t: successes(|o| o.cpp_t.success),
    })
}

/// The seeds and score cells of one table row.
fn cells(s: &TestScores) -> String {
    let n = s.count;
    let last = s.seed_start + n as u64 - 1;
    format!("{}–{last} | {} ({}–{}) | {}/{n} | {}/{n}", s.seed_start, s.cpp[0], s.cpp[1], s.cpp[2], s.nn_only, s.cpp_t)
}

fn scores(s: &TestScores) -> String {
    format!("CPP {} ({}–{}), NN-only {}/{}, CPP-T {}/{}", s.cpp[0], s.cpp[1], s.cpp[2], s.nn_only, s.count, s.cpp_t, s.count)
}
