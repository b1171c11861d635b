//! `articulate explore`: the explorer, in a window or headless.

use anyhow::{Context, Result};
use articulate::agent::AgentKind;
use articulate::config::Config;
use articulate::explorer::{self, ExplorerOptions};
use articulate::mechanism::MechanismKind;
use clap::{Args, Parser};
use std::path::PathBuf;

#[derive(Args)]
pub struct ExploreArgs {
    #[arg(long, value_enum, default_value_t = MechanismKind::Slider)]
    pub domain: MechanismKind,
    /// Mechanism seed (evaluation seeds start at 1,000,000; the shipped priors were trained on 0–99).
    #[arg(long, default_value_t = articulate::mechanism::EVAL_SEED_START)]
    pub seed: u64,
    /// Agent to step.
    #[arg(long, value_enum, default_value_t = AgentKind::Cpp)]
    pub agent: AgentKind,
    /// Prior network (cpp, nn-only); default assets/priors/DOMAIN.safetensors.
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Run offscreen and write screenshots instead of opening a window.
    #[arg(long)]
    pub headless: bool,
    /// Headless: at most this many exploration actions (the episode may stop earlier).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    /// Headless: a screenshot after every N-th exploration action (0: only the last).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Headless: folder for the PNG screenshots.
    #[arg(long)]
    pub screenshots: Option<PathBuf>,
    /// Start stepping the agent at once.
    #[arg(long)]
    pub play: bool,
    /// Open with the key-help overlay shown (F1 toggles it).
    #[arg(long)]
    pub help_overlay: bool,
    /// Also run GP-UCB and Random on the mechanism for the convergence plot.
    #[arg(long)]
    pub compare: bool,
    /// Headless: record the whole session as an animated GIF (then the screenshots).
    #[arg(long)]
    pub gif: Option<PathBuf>,
    /// A second prior to show beside the first (and, with --compare, to run CPP with).
    #[arg(long)]
    pub prior_b: Option<PathBuf>,
    /// Also simulate and show the true reward on the maps' slice.
    #[arg(long)]
    pub true_map: bool,
    /// Open the 3D view in the realistic style (lit, shadowed, textured; V toggles).
    #[arg(long)]
    pub realistic: bool,
    /// Window: record it from the start until the episode ends, as a GIF here (R toggles too).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Run this closed loop live (a continual file, e.g. experiments/continual.toml) on --domain;
    /// it resumes from, and writes to, the file's output folder (--continual-out overrides).
    #[arg(long)]
    pub continual: Option<PathBuf>,
    #[arg(long, requires = "continual")]
    pub continual_out: Option<PathBuf>,
    /// With --continual: start in fast-forward (each stream episode at once).
    #[arg(long, requires = "continual")]
    pub fast: bool,
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    #[arg(long, default_value_t = 720)]
    pub height: u32,
}

impl ExploreArgs {
    /// The explorer's defaults, as if `articulate explore` had been typed (one source: clap's).
    pub fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            args: ExploreArgs,
        }
        Only::parse_from(["articulate"]).args
    }

    pub fn run(self, config: Config) -> Result<()> {
        let ExploreArgs {
            domain,
            seed,
            agent,
            prior,
            headless,
            play,
            help_overlay,
            compare,
            gif,
            prior_b,
            true_map,
            realistic,
            record,
            steps,
            every,
            screenshots,
            continual,
            continual_out,
            fast,
            width,
            height,
        } = self;
        let continual = continual.map(|path| continual_stream(&path, domain, continual_out)).transpose()?;
        if gif.is_some() && !headless {
            anyhow::bail!("--gif records a headless session: add --headless (in a window: --record FILE, or R)");
        }
        if record.is_some() && headless {
            anyhow::bail!("--record records the window: headless, use --gif FILE");
        }
        let config = drawn_as_the_prior_saw(config, prior.as_deref())?;
        let options = ExplorerOptions {
            config,
            domain,
            seed,
            agent,
            prior,
            width,
            height,
            play,
            help: help_overlay,
            compare,
            gif,
            prior_b,
            true_map,
            realistic,
            record,
            continual,
            fast,
        };
        if !headless {
            explorer::run_windowed(options)?;
            return Ok(());
        }
        let dir = screenshots.unwrap_or_else(|| PathBuf::from("screenshots"));
        let report = explorer::run_headless(options, steps, every, &dir)?;
        log_headless(&report, &dir);
        Ok(())
    }
}

/// The closed loop `--continual FILE` plays: its `domain` stream, written to `out` if given.
fn continual_stream(
    path: &std::path::Path,
    domain: MechanismKind,
    out: Option<PathBuf>,
) -> Result<articulate::experiment::continual::ContinualConfig> {
    let mut exp = articulate::experiment::continual::ContinualConfig::load(path).context("loading the continual file")?;
    if !exp.domains.contains(&domain) {
        anyhow::bail!("{} has no {domain} stream: pick one of its domains with --domain", path.display());
    }
    if out.is_some() {
        exp.out = out;
    }
    Ok(exp)
}

/// What a headless session wrote and how it went, in the log.
fn log_headless(report: &explorer::HeadlessReport, dir: &std::path::Path) {
    for p in &report.screenshots {
        tracing::info!("wrote {}", p.display());
    }
    match &report.session.outcome {
        Some(o) => {
            let what = if o.success { "success" } else { "no success" };
            tracing::info!("episode: {what} after {} (final regret {:.3})", o.interactions, o.final_regret);
        }
        None => tracing::info!("episode: still running after {} exploration actions", report.session.steps.len()),
    }
    tracing::info!("wrote {}", dir.join("session.json").display());
    let refreshes: Vec<f64> = report.heatmap_update_ms.iter().map(|v| (v * 10.0).round() / 10.0).collect();
    tracing::info!(
        "{} frames, mean {:.1} ms per frame (offscreen, screenshots included); heatmap refreshes (state change to upload): {refreshes:?} ms",
        report.frames,
        report.mean_frame_ms,
    );
}

/// The context image shows what the prior saw: a prior trained on realistic images (its
/// provenance's `render`) switches a reference-style config to that style; a config that names
/// a realistic `[render]` keeps its own (a prior on images unlike its training ones, in batch:
/// `evaluate --config`).
fn drawn_as_the_prior_saw(mut config: Config, prior: Option<&std::path::Path>) -> Result<Config> {
    let Some(path) = prior.filter(|_| config.render.style == articulate::config::RenderStyle::Reference) else { return Ok(config) };
    let model = articulate::prior::PriorModel::load(path, None, &config, tch::Device::Cpu)
        .with_context(|| format!("reading the provenance of {}", path.display()))?;
    if let Some(render) = model.members().first().map(|(_, info)| info.provenance.render_for(&config.render))
        && render != config.render
    {
        tracing::info!("context images in the {} style, as {} was trained", render.style.name(), path.display());
        config.render = render;
    }
    Ok(config)
}
