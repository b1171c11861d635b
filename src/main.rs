//! The `articulate` command line: the explorer (default) and the headless tools.

mod bench;

use anyhow::{Context, Result, bail};
use articulate::action::{Action, PolicyType, parse_action_list};
use articulate::agent::AgentKind;
use articulate::experiment::EvaluateSpec;
use articulate::config::Config;
use articulate::explorer::{self, ExplorerOptions};
use articulate::mechanism::{Mechanism, MechanismKind, rng_for, streams};
use articulate::render::ContextRenderer;
use articulate::sim;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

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
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Run offscreen and write screenshots instead of opening a window.
        #[arg(long)]
        headless: bool,
        /// Headless: number of agent steps to drive.
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Headless: folder for the PNG screenshots.
        #[arg(long)]
        screenshots: Option<PathBuf>,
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
    /// Collect training data (L mechanisms × M interactions).
    Collect,
    /// Train the prior network on collected data.
    Train,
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
    /// Run a whole protocol from an experiment config.
    Experiment,
    /// Benchmarks; `--json` prints one object of timings.
    Bench {
        #[arg(long)]
        json: bool,
        /// Also write the JSON to this file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip groups by name (physics, physics_ecs, gp, render).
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
    if let Err(e) = run() {
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    let config = load_config(&cli.config)?;
    let command = cli.command.unwrap_or(Command::Explore {
        domain: MechanismKind::Slider,
        seed: 0,
        headless: false,
        steps: 5,
        screenshots: None,
        width: 1280,
        height: 720,
    });
    match command {
        Command::Explore { domain, seed, headless, width, height, .. } => {
            let options = ExplorerOptions { config, domain, seed, width, height };
            if headless {
                return Err(explorer::ExplorerError::HeadlessNotImplemented.into());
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
            if agent.uses_prior() {
                bail!("the {} agent needs the prior network, which is not implemented yet (issue 6); random and gp-ucb work", agent.name());
            }
            let spec = EvaluateSpec { domain, agent, seed_start, count, t, prior: prior.map(|p| p.display().to_string()) };
            let bar = progress_bar(count as u64, &format!("{} on {}", agent.name(), domain));
            let t0 = std::time::Instant::now();
            let outcomes = articulate::experiment::evaluate(&spec, &config, None, &|_| bar.inc(1))?;
            bar.finish_and_clear();
            let out = articulate::experiment::evaluation_json(&spec, &config, &outcomes);
            let s = &out["summary"];
            eprintln!("{} on {} {}: median {} (q25 {}, q75 {}), mean {:.2}, capped {} — {:.1} s", agent.name(), count, domain, s["median"], s["q25"], s["q75"], s["mean"].as_f64().unwrap_or(f64::NAN), s["capped"], t0.elapsed().as_secs_f64());
            let text = serde_json::to_string_pretty(&out)?;
            match json {
                Some(path) => articulate::experiment::write_atomic(&path, &text).with_context(|| format!("writing {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(())
        }
        Command::Collect | Command::Train | Command::Experiment => {
            bail!("this subcommand is not implemented yet (see the open issues); nothing was run")
        }
        Command::Bench { json, out, skip } => bench::run(&config, json, out, &skip),
    }
}

/// A progress bar on a terminal, plain lines otherwise.
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(len);
        bar.set_style(indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})").unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
        bar.set_message(what.to_string());
        bar
    } else {
        eprintln!("{what}: {len} items");
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length(len);
        bar
    }
}

fn act(config: &Config, domain: MechanismKind, seed: u64, action: Option<String>, ground_truth: bool, random: Option<usize>, json: bool) -> Result<()> {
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
