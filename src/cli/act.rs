//! `articulate act`, `render` and `export-urdf`: one mechanism, by hand.

use anyhow::{Context, Result, bail};
use articulate::action::{Action, PolicyType, parse_action_list};
use articulate::config::Config;
use articulate::mechanism::{Mechanism, MechanismKind, rng_for, streams};
use articulate::render::ContextRenderer;
use articulate::render::look::Look;
use articulate::sim;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ActArgs {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    #[arg(long)]
    pub seed: u64,
    /// Parameters: "pitch,q" for sliders, "pitch,radius,q" for doors.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["ground_truth", "random"])]
    pub action: Option<String>,
    /// The mechanism's ground-truth action.
    #[arg(long, conflicts_with = "random")]
    pub ground_truth: bool,
    /// K uniformly random matched actions.
    #[arg(long)]
    pub random: Option<usize>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One mechanism and the file to write about it.
#[derive(Args)]
pub struct MechanismFile {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    #[arg(long)]
    pub seed: u64,
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub target: MechanismFile,
    /// The full 205 × 154 frame instead of the 116 × 118 network input.
    #[arg(long)]
    pub full: bool,
    /// Seeds SEED … SEED + COUNT − 1, one batch: OUT is then a folder of DOMAIN-SEED.png.
    #[arg(long)]
    pub count: Option<u64>,
}

#[derive(Args)]
pub struct ExportUrdfArgs {
    #[command(flatten)]
    pub target: MechanismFile,
}

impl ExportUrdfArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let MechanismFile { domain, seed, out } = self.target;
        let m = Mechanism::from_seed(domain, seed, config);
        let robot = articulate::urdf::Robot::busybox(&m, config);
        articulate::fsutil::write_atomic(&out, robot.to_xml()).with_context(|| format!("writing {}", out.display()))?;
        tracing::info!("wrote {} ({domain} {seed}: links {})", out.display(), robot.links.len());
        Ok(())
    }
}

impl RenderArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let MechanismFile { domain, seed, out } = self.target;
        let mut renderer = ContextRenderer::new(config)?;
        let Some(count) = self.count else {
            let m = Mechanism::from_seed(domain, seed, config);
            let img = if self.full { renderer.render_full(&m)? } else { renderer.render_context(&m)? };
            img.save_png(&out)?;
            let contrast = Look::of(&m, config).contrast(domain);
            tracing::info!(
                "wrote {} ({}×{}, {} style, least colour contrast ΔE {contrast:.1})",
                out.display(),
                img.width,
                img.height,
                config.render.style.name()
            );
            return Ok(());
        };
        let end = seed.checked_add(count).with_context(|| format!("--seed {seed} --count {count} runs past the last seed"))?;
        let mechs: Vec<Mechanism> = (seed..end).map(|s| Mechanism::from_seed(domain, s, config)).collect();
        let images = if self.full { renderer.render_full_batch(&mechs)? } else { renderer.render_context_batch(&mechs)? };
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let mut csv = String::from("file,seed,kind,least_pair,delta_e\n");
        let mut keypoints = String::from("file,seed,handle_col,handle_row,axis_a_col,axis_a_row,axis_b_col,axis_b_row\n");
        for (m, img) in mechs.iter().zip(&images) {
            let file = format!("{domain}-{}.png", m.seed);
            img.save_png(&out.join(&file))?;
            let look = Look::of(m, config);
            let (a, b, least) = look.least_pair(domain).context("every kind has visible pairs")?;
            csv += &format!("{file},{},{domain},{a:?}-{b:?},{least:.2}\n", m.seed);
            let px = articulate::render::look::supervised_pixels(m, config);
            keypoints += &format!("{file},{},{}\n", m.seed, px.iter().flatten().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(","));
        }
        articulate::fsutil::write_atomic(&out.join("contrast.csv"), csv).context("writing contrast.csv")?;
        if !self.full {
            articulate::fsutil::write_atomic(&out.join("keypoints.csv"), keypoints).context("writing keypoints.csv")?;
        }
        tracing::info!(
            "wrote {count} images, contrast.csv (each image's least colour contrast, ΔE*ab){} to {} ({} style)",
            if self.full { "" } else { " and keypoints.csv (the simulator's handle and axis ends, crop pixels)" },
            out.display(),
            config.render.style.name()
        );
        Ok(())
    }
}

impl ActArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let ActArgs { domain, seed, action, ground_truth, random, json } = self;
        let m = Mechanism::from_seed(domain, seed, config);
        let actions = chosen_actions(&m, config, action, ground_truth, random)?;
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
                    "end": r.end, "final_joint_position": r.final_joint_position,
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
}

fn chosen_actions(
    m: &Mechanism,
    config: &Config,
    action: Option<String>,
    ground_truth: bool,
    random: Option<usize>,
) -> Result<Vec<Action>> {
    let policy = PolicyType::matched(m.kind());
    Ok(if let Some(text) = action {
        let params = parse_action_list(&text).map_err(anyhow::Error::msg).context("--action takes comma-separated numbers")?;
        vec![Action::new(policy, params, &config.actions).context("the action is not valid for this mechanism type")?]
    } else if ground_truth {
        vec![Action::ground_truth(m, config)]
    } else if let Some(k) = random {
        let mut rng = rng_for(m.seed, streams::RANDOM_ACTIONS);
        (0..k).map(|_| Action::random(policy, &mut rng, &config.actions)).collect()
    } else {
        bail!("say which action to execute: --action a,b[,c], --ground-truth or --random K");
    })
}
