//! The `articulate` command line: the explorer (default) and the headless tools.

mod bench;

use anyhow::{Context, Result, bail};
use articulate::action::{Action, PolicyType, parse_action_list};
use articulate::agent::AgentKind;
use articulate::config::Config;
use articulate::experiment::{CollectSpec, EvaluateSpec, Strategy};
use articulate::explorer::{self, ExplorerOptions};
use articulate::gp::PriorMean;
use articulate::mechanism::{Mechanism, MechanismKind, rng_for, streams};
use articulate::prior::dataset::Dataset;
use articulate::prior::train::{Batching, TrainOptions};
use articulate::prior::{NetworkPrior, load_checkpoint};
use articulate::render::ContextRenderer;
use articulate::sim;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
#[command(name = "articulate", version, about = "Contextual Prior Prediction: learn visual priors for opening sliders and doors")]
struct Cli {
    /// TOML file overriding any of the reference defaults (see src/config.rs).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the interactive 3D explorer (the default).
    Explore {
        #[arg(long, value_enum, default_value_t = MechanismKind::Slider)]
        domain: MechanismKind,
        /// Mechanism seed (evaluation seeds start at 1,000,000; the shipped priors were trained on 0–99).
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        /// Agent to step.
        #[arg(long, value_enum, default_value_t = AgentKind::Cpp)]
        agent: AgentKind,
        /// Prior network (cpp, nn-only); default assets/priors/DOMAIN.safetensors.
        #[arg(long)]
        prior: Option<PathBuf>,
        /// Run offscreen and write screenshots instead of opening a window.
        #[arg(long)]
        headless: bool,
        /// Headless: at most this many exploration actions (the episode may stop earlier).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Headless: a screenshot after every N-th exploration action (0: only the last).
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// Headless: folder for the PNG screenshots.
        #[arg(long)]
        screenshots: Option<PathBuf>,
        /// Start stepping the agent at once.
        #[arg(long)]
        play: bool,
        /// Open with the key-help overlay shown (F1 toggles it).
        #[arg(long)]
        help_overlay: bool,
        /// Also run GP-UCB and Random on the mechanism for the convergence plot.
        #[arg(long)]
        compare: bool,
        #[arg(long, default_value_t = 1280)]
        width: u32,
        #[arg(long, default_value_t = 720)]
        height: u32,
    },
    /// Execute actions on one mechanism and report the reward.
    Act {
        #[arg(long, value_enum)]
        domain: MechanismKind,
        #[arg(long)]
        seed: u64,
        /// Parameters: "pitch,q" for sliders, "pitch,radius,q" for doors.
        #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["ground_truth", "random"])]
        action: Option<String>,
        /// The mechanism's ground-truth action.
        #[arg(long, conflicts_with = "random")]
        ground_truth: bool,
        /// K uniformly random matched actions.
        #[arg(long)]
        random: Option<usize>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Render a mechanism's context image through the reference camera.
    Render {
        #[arg(long, value_enum)]
        domain: MechanismKind,
        #[arg(long)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// The full 205 × 154 frame instead of the 116 × 118 network input.
        #[arg(long)]
        full: bool,
    },
    /// Collect training data: L mechanisms × M interactions with rendered context images.
    Collect {
        #[arg(long, value_enum)]
        domain: MechanismKind,
        #[arg(long, value_enum, default_value_t = Strategy::GpUcb)]
        strategy: Strategy,
        /// L, the number of training mechanisms.
        #[arg(long, default_value_t = 100)]
        mechanisms: usize,
        /// M, interactions per mechanism.
        #[arg(long, default_value_t = 100)]
        interactions: usize,
        #[arg(long, default_value_t = 0)]
        seed_start: u64,
        /// Output folder (resumable: a killed run continues from its log).
        #[arg(long)]
        out: PathBuf,
    },
    /// Train the prior network on collected data.
    Train {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        epochs: Option<usize>,
        #[arg(long)]
        batch_size: Option<usize>,
        #[arg(long)]
        hidden: Option<i64>,
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long, value_enum, default_value_t = Batching::Grouped)]
        batching: Batching,
        /// Grouped batching: mechanisms per batch (default `training.mechanisms_per_batch`).
        #[arg(long)]
        mechanisms_per_batch: Option<usize>,
        /// Grouped batching: interactions of each mechanism per batch (default `training.interactions_per_mechanism`).
        #[arg(long)]
        interactions_per_mechanism: Option<usize>,
        /// libtorch threads (default `training.threads`).
        #[arg(long)]
        threads: Option<i32>,
        /// Normalise action inputs to [−1, 1] (`network.normalise_actions`; the reference feeds them raw).
        #[arg(long)]
        normalise_actions: bool,
        /// Training-data augmentation (default `training.augment`, none as the reference).
        #[arg(long, value_enum)]
        augment: Option<articulate::config::Augment>,
        /// Learning-rate schedule (default `training.schedule`, constant as the reference).
        #[arg(long, value_enum)]
        schedule: Option<articulate::config::Schedule>,
        /// Action encoder input (default `network.action_features`, raw as the reference).
        #[arg(long, value_enum)]
        action_features: Option<articulate::config::ActionFeatures>,
        /// Image-action conditioning (default `network.conditioning`, concat as the reference).
        #[arg(long, value_enum)]
        conditioning: Option<articulate::config::Conditioning>,
        /// Initial spatial-softmax temperature (default `network.initial_temperature`, 1.0).
        #[arg(long)]
        temperature: Option<f64>,
        /// Use only the first L mechanisms and M interactions of each.
        #[arg(long)]
        l: Option<usize>,
        #[arg(long)]
        m: Option<usize>,
    },
    /// Evaluate an agent on novel mechanisms with seeds S..S+N−1.
    Evaluate {
        #[arg(long, value_enum)]
        domain: MechanismKind,
        #[arg(long, value_enum)]
        agent: AgentKind,
        /// Prior network checkpoint (cpp, nn-only, cpp-t).
        #[arg(long)]
        prior: Option<PathBuf>,
        /// CPP-T: GP-UCB steps before the best estimate.
        #[arg(long)]
        t: Option<usize>,
        #[arg(long, default_value_t = 1_000_000)]
        seed_start: u64,
        #[arg(long, default_value_t = 20)]
        count: usize,
        /// Write the results JSON here (atomically).
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Diagnose a prior on novel mechanisms: search argmax against a dense grid, keypoint
    /// entropy and spread, a linear probe from the keypoints (docs/RESULTS.md).
    Diagnose {
        #[arg(long, value_enum)]
        domain: MechanismKind,
        /// Prior network checkpoint (default assets/priors/DOMAIN.safetensors).
        #[arg(long)]
        prior: Option<PathBuf>,
        #[arg(long, default_value_t = 1_000_000)]
        seed_start: u64,
        #[arg(long, default_value_t = 50)]
        count: usize,
        /// Mechanisms the probe is fitted on (training seeds: the probe never sees the evaluated ones).
        #[arg(long, default_value_t = 0)]
        probe_seed_start: u64,
        #[arg(long, default_value_t = 100)]
        probe_count: usize,
        /// Write the JSON (summary and per mechanism) here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Run (or resume) a whole protocol: `articulate experiment --config experiments/NAME.toml`.
    Experiment {
        /// Output folder (overrides the experiment's `out`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Benchmarks; `--json` prints one object of timings.
    Bench {
        #[arg(long)]
        json: bool,
        /// Also write the JSON to this file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip groups by name (physics, physics_ecs, gp, render, prior).
        #[arg(long, value_delimiter = ',')]
        skip: Vec<String>,
    },
}

fn load_config(path: &Option<PathBuf>) -> Result<Config> {
    match path {
        Some(p) => Config::from_toml_file(p).with_context(|| "fix the config file or drop --config to use the reference defaults"),
        None => Ok(Config::default()),
    }
}

fn main() {
    private_runtime_dir();
    if let Err(e) = run() {
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}

/// winit and wgpu warn "XDG_RUNTIME_DIR is invalid or not set" on every render when the
/// variable is missing (a plain `cargo run`, CI): point it at the folder the Makefile uses.
fn private_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let dir = std::env::temp_dir().join("articulate-xdg");
    let made = std::fs::create_dir_all(&dir).and_then(|()| {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700))
    });
    match made {
        // SAFETY: called first thing in `main`, before any other thread exists.
        Ok(()) => unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) },
        Err(e) => eprintln!("warning: cannot make a runtime folder {}: {e}", dir.display()),
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    if let Some(Command::Experiment { out }) = &cli.command {
        // Here --config names the experiment file (which carries its own [config] overrides).
        let path = cli.config.clone().context("say which experiment to run: articulate experiment --config experiments/quick.toml")?;
        let mut exp = articulate::experiment::protocol::ExperimentConfig::load(&path).map_err(|e| anyhow::anyhow!("{e}"))?;
        if let Some(o) = out {
            exp.out = Some(o.clone());
        }
        let t0 = std::time::Instant::now();
        let units = articulate::experiment::protocol::run(&exp, &mut |line| eprintln!("[{:>7.1} s] {line}", t0.elapsed().as_secs_f64()))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        eprintln!("{} units in {:.1} s; results in {}", units.len(), t0.elapsed().as_secs_f64(), exp.out_dir().display());
        return Ok(());
    }
    let config = load_config(&cli.config)?;
    let command = cli.command.unwrap_or(Command::Explore {
        domain: MechanismKind::Slider,
        seed: 1_000_000,
        agent: AgentKind::Cpp,
        prior: None,
        headless: false,
        play: false,
        help_overlay: false,
        compare: false,
        steps: 5,
        every: 1,
        screenshots: None,
        width: 1280,
        height: 720,
    });
    match command {
        Command::Explore {
            domain,
            seed,
            agent,
            prior,
            headless,
            play,
            help_overlay,
            compare,
            steps,
            every,
            screenshots,
            width,
            height,
        } => {
            let options = ExplorerOptions { config, domain, seed, agent, prior, width, height, play, help: help_overlay, compare };
            if headless {
                let dir = screenshots.unwrap_or_else(|| PathBuf::from("screenshots"));
                let report = explorer::run_headless(options, steps, every, &dir)?;
                for p in &report.screenshots {
                    eprintln!("wrote {}", p.display());
                }
                match &report.session.outcome {
                    Some(o) => eprintln!(
                        "episode: {} after {} (final regret {:.3})",
                        if o.success { "success" } else { "no success" },
                        o.interactions,
                        o.final_regret
                    ),
                    None => eprintln!("episode: still running after {} exploration actions", report.session.steps.len()),
                }
                eprintln!("wrote {}", dir.join("session.json").display());
                eprintln!(
                    "{} frames, mean {:.1} ms per frame (offscreen, screenshots included); heatmap refreshes (state change to upload): {:?} ms",
                    report.frames,
                    report.mean_frame_ms,
                    report.heatmap_update_ms.iter().map(|v| (v * 10.0).round() / 10.0).collect::<Vec<_>>()
                );
                return Ok(());
            }
            explorer::run_windowed(options)?;
            Ok(())
        }
        Command::Act { domain, seed, action, ground_truth, random, json } => act(&config, domain, seed, action, ground_truth, random, json),
        Command::Render { domain, seed, out, full } => {
            let m = Mechanism::from_seed(domain, seed, &config);
            let mut renderer = ContextRenderer::new(&config)?;
            let img = if full { renderer.render_full(&m)? } else { renderer.render_context(&m)? };
            img.save_png(&out)?;
            eprintln!("wrote {} ({}×{})", out.display(), img.width, img.height);
            Ok(())
        }
        Command::Evaluate { domain, agent, prior, t, seed_start, count, json } => {
            let t0 = std::time::Instant::now();
            let prior_path = prior.unwrap_or_else(|| PathBuf::from(format!("assets/priors/{domain}.safetensors")));
            let priors = if agent.uses_prior() { Some(network_priors(&config, domain, &prior_path, seed_start, count)?) } else { None };
            let spec =
                EvaluateSpec { domain, agent, seed_start, count, t, prior: agent.uses_prior().then(|| prior_path.display().to_string()) };
            let bar = progress_bar(count as u64, &format!("{} on {}", agent.name(), domain));
            let outcomes = articulate::experiment::evaluate(&spec, &config, priors.as_deref(), &|_| bar.inc(1))?;
            bar.finish_and_clear();
            let out = articulate::experiment::evaluation_json(&spec, &config, &outcomes);
            let s = &out["summary"];
            eprintln!(
                "{} on {} {}: median {} (q25 {}, q75 {}), mean {:.2}, capped {} — {:.1} s",
                agent.name(),
                count,
                domain,
                s["median"],
                s["q25"],
                s["q75"],
                s["mean"].as_f64().unwrap_or(f64::NAN),
                s["capped"],
                t0.elapsed().as_secs_f64()
            );
            let text = serde_json::to_string_pretty(&out)?;
            match json {
                Some(path) => articulate::fsutil::write_atomic(&path, &text).with_context(|| format!("writing {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(())
        }
        Command::Collect { domain, strategy, mechanisms, interactions, seed_start, out } => {
            let spec = CollectSpec { domain, strategy, mechanisms, interactions, seed_start };
            let t0 = std::time::Instant::now();
            let bar = progress_bar(mechanisms as u64, &format!("collect {domain} ({strategy:?})"));
            let collected =
                articulate::experiment::collect(&spec, &config, &out.join("collect-log.jsonl"), &|n| bar.set_position(n as u64))
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            bar.finish_and_clear();
            let t_sim = t0.elapsed().as_secs_f64();
            let mechs: Vec<Mechanism> = collected.iter().map(|c| c.mechanism).collect();
            let mut renderer = ContextRenderer::new(&config)?;
            let images = renderer.render_context_batch(&mechs)?;
            let info =
                serde_json::json!({"collect": spec, "resolved": config, "git_hash": articulate::GIT_HASH, "simulation_seconds": t_sim});
            let ds = articulate::experiment::dataset_from(domain, info, &collected, images);
            ds.save(&out)?;
            eprintln!(
                "wrote {} ({} mechanisms, {} interactions) in {:.1} s",
                out.display(),
                ds.mechanisms.len(),
                ds.samples.len(),
                t0.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Train {
            data,
            out,
            epochs,
            batch_size,
            hidden,
            seed,
            batching,
            mechanisms_per_batch,
            interactions_per_mechanism,
            threads,
            normalise_actions,
            augment,
            schedule,
            action_features,
            conditioning,
            temperature,
            l,
            m,
        } => {
            let ds = Dataset::load(&data)?;
            let ds = ds.prefix(l.unwrap_or(usize::MAX), m.unwrap_or(usize::MAX));
            let mut config = config;
            let n = &mut config.network;
            n.action_features = action_features.unwrap_or(n.action_features);
            n.conditioning = conditioning.unwrap_or(n.conditioning);
            n.initial_temperature = temperature.unwrap_or(n.initial_temperature);
            config.validate().context("the train flags give an invalid network")?;
            let mut opts = TrainOptions::from_config(&config);
            opts.epochs = epochs.unwrap_or(opts.epochs);
            opts.batch_size = batch_size.unwrap_or(opts.batch_size);
            opts.hidden = hidden.unwrap_or(opts.hidden);
            opts.seed = seed.unwrap_or(opts.seed);
            opts.batching = batching;
            opts.mechanisms_per_batch = mechanisms_per_batch.unwrap_or(opts.mechanisms_per_batch).max(1);
            opts.interactions_per_mechanism = interactions_per_mechanism.unwrap_or(opts.interactions_per_mechanism).max(1);
            opts.threads = threads.unwrap_or(opts.threads).max(1);
            opts.normalise_actions |= normalise_actions;
            opts.augment = augment.unwrap_or(opts.augment);
            opts.schedule = schedule.unwrap_or(opts.schedule);
            let bar = progress_bar(opts.epochs as u64, &format!("train on {} interactions", ds.samples.len()));
            let meta = std::collections::HashMap::from([("dataset".to_string(), data.display().to_string())]);
            let logs = articulate::experiment::train_to_checkpoint(&ds, &config, &opts, &out, meta, &mut |e| {
                bar.inc(1);
                let line =
                    format!("epoch {:>3}: train {:.3e}  validation {:.3e}  {:.1} s", e.epoch, e.train_loss, e.validation_loss, e.seconds);
                if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) }
            })
            .map_err(|e| anyhow::anyhow!("{e}"))?;
            bar.finish_and_clear();
            let best = logs.iter().filter(|e| e.validation_loss.is_finite()).map(|e| e.validation_loss).fold(f64::INFINITY, f64::min);
            eprintln!("wrote {} (best validation loss {best:.3e}) and {}", out.display(), out.with_extension("csv").display());
            Ok(())
        }
        Command::Diagnose { domain, prior, seed_start, count, probe_seed_start, probe_count, json } => {
            let path = prior.unwrap_or_else(|| PathBuf::from(format!("assets/priors/{domain}.safetensors")));
            diagnose(&config, domain, &path, (seed_start, count), (probe_seed_start, probe_count), json)
        }
        Command::Experiment { .. } => unreachable!("handled above"),
        Command::Bench { json, out, skip } => bench::run(&config, json, out, &skip),
    }
}

/// `articulate diagnose`: the diagnostics of `experiment::diagnose` on seeds `eval`, the probe
/// fitted on seeds `fit`.
fn diagnose(
    config: &Config,
    domain: MechanismKind,
    path: &std::path::Path,
    eval: (u64, usize),
    fit: (u64, usize),
    json: Option<PathBuf>,
) -> Result<()> {
    use articulate::experiment::diagnose as d;
    let (net, _) =
        load_checkpoint(path, Some(domain), config, tch::Device::Cpu).with_context(|| format!("loading the prior {}", path.display()))?;
    let mut renderer = ContextRenderer::new(config)?;
    let policy = PolicyType::matched(domain);
    let mut run = |(start, count): (u64, usize)| -> Result<(Vec<Mechanism>, Vec<d::MechanismDiagnosis>)> {
        let mechs: Vec<Mechanism> = (0..count as u64).map(|i| Mechanism::from_seed(domain, start + i, config)).collect();
        let images = renderer.render_context_batch(&mechs)?;
        let priors = images.iter().map(|img| NetworkPrior::new(&net, policy, img, config).map(Arc::new)).collect::<Result<Vec<_>, _>>()?;
        let diagnoses = d::diagnose(&mechs, &priors, config).context("executing the diagnosed actions")?;
        Ok((mechs, diagnoses))
    };
    let (mechs, diagnoses) = run(eval)?;
    let (fit_mechs, fit_diagnoses) = run(fit)?;
    let summary = d::summarise(&diagnoses, &fit_diagnoses, &mechs, &fit_mechs, config);
    let temperature = net.temperature().context("reading the spatial softmax's temperature")?;
    eprintln!("{}\nlearned spatial-softmax temperature {temperature:.4}", serde_json::to_string_pretty(&summary)?);
    let out = serde_json::json!({
        "temperature": temperature,
        "config": {"prior": path.display().to_string(), "seed_start": eval.0, "count": eval.1, "probe_seed_start": fit.0, "probe_count": fit.1, "resolved": config, "git_hash": articulate::GIT_HASH},
        "summary": summary,
        "per_mechanism": diagnoses,
    });
    if let Some(path) = json {
        articulate::fsutil::write_atomic(&path, serde_json::to_string_pretty(&out)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Loads a prior checkpoint and encodes the context image of each evaluated mechanism.
fn network_priors(
    config: &Config,
    domain: MechanismKind,
    path: &std::path::Path,
    seed_start: u64,
    count: usize,
) -> Result<Vec<Arc<dyn PriorMean>>> {
    let (net, _) = load_checkpoint(path, Some(domain), config, tch::Device::Cpu)
        .with_context(|| format!("loading the prior {} (train one with `articulate train`, or pass --prior)", path.display()))?;
    let mechs: Vec<Mechanism> = (0..count as u64).map(|i| Mechanism::from_seed(domain, seed_start + i, config)).collect();
    let mut renderer = ContextRenderer::new(config)?;
    let images = renderer.render_context_batch(&mechs)?;
    let policy = PolicyType::matched(domain);
    images
        .iter()
        .map(|img| Ok(Arc::new(NetworkPrior::new(&net, policy, img, config).context("encoding a context image")?) as Arc<dyn PriorMean>))
        .collect()
}

/// A progress bar on a terminal, plain lines otherwise.
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(len);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(what.to_string());
        bar
    } else {
        eprintln!("{what}: {len} items");
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length(len);
        bar
    }
}

fn act(
    config: &Config,
    domain: MechanismKind,
    seed: u64,
    action: Option<String>,
    ground_truth: bool,
    random: Option<usize>,
    json: bool,
) -> Result<()> {
    let m = Mechanism::from_seed(domain, seed, config);
    let policy = PolicyType::matched(domain);
    let actions: Vec<Action> = if let Some(text) = action {
        let params = parse_action_list(&text).map_err(anyhow::Error::msg).context("--action takes comma-separated numbers")?;
        vec![Action::new(policy, params, &config.actions).context("the action is not valid for this mechanism type")?]
    } else if ground_truth {
        vec![Action::ground_truth(&m, config)]
    } else if let Some(k) = random {
        let mut rng = rng_for(seed, streams::RANDOM_ACTIONS);
        (0..k).map(|_| Action::random(policy, &mut rng, &config.actions)).collect()
    } else {
        bail!("say which action to execute: --action a,b[,c], --ground-truth or --random K");
    };
    let mut results = Vec::new();
    for a in &actions {
        let r = sim::execute(&m, a, config).with_context(|| format!("executing {:?}", a.params))?;
        results.push(r);
    }
    if json {
        let out = serde_json::json!({
            "mechanism": {"kind": m.kind(), "seed": seed, "params": m.params_json()},
            "results": results.iter().map(|r| serde_json::json!({
                "action": r.action.params, "net_motion": r.net_motion, "regret": r.regret, "steps": r.steps,
                "end": r.end,
            })).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{} seed {}: r* = {:.4} m", m.kind(), seed, m.max_net_motion(config));
        for r in &results {
            let params: Vec<String> = r.action.params.iter().map(|v| format!("{v:+.4}")).collect();
            println!("  [{}]  motion {:.4} m  regret {:+.3}  steps {}", params.join(", "), r.net_motion, r.regret, r.steps);
        }
    }
    Ok(())
}
