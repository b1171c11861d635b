//! The paper's protocol (spec §10): for each domain, data strategy and independently trained
//! model, collect L_max × M interactions, train from scratch on the nested prefixes L, and
//! evaluate on N novel mechanisms; plus the Random and GP-UCB baselines.
//!
//! Every unit of work (a dataset, a model, an evaluation) is written to its own file under the
//! output folder as soon as it is done, and skipped when it already exists: a killed run
//! restarts where it stopped, with nothing lost or duplicated.

use super::{CollectSpec, EvaluateSpec, Strategy, Summary, evaluate, write_atomic};
use crate::action::PolicyType;
use crate::agent::{AgentKind, EvalOutcome};
use crate::config::Config;
use crate::gp::PriorMean;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::dataset::Dataset;
use crate::prior::train::TrainOptions;
use crate::prior::{NetworkPrior, load_checkpoint};
use crate::render::{ContextRenderer, RgbImage};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

type BoxError = Box<dyn std::error::Error + Send + Sync>;

fn d_epochs() -> usize {
    10
}
fn d_agents() -> Vec<AgentKind> {
    vec![AgentKind::Cpp, AgentKind::NnOnly, AgentKind::CppT]
}
fn d_baselines() -> Vec<AgentKind> {
    vec![AgentKind::Random, AgentKind::GpUcb]
}
fn d_t() -> usize {
    10
}
fn d_eval_seed() -> u64 {
    1_000_000
}

/// An experiment file (`experiments/NAME.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub name: String,
    pub domains: Vec<MechanismKind>,
    pub strategies: Vec<Strategy>,
    /// Training-set sizes L (nested prefixes of one collected sequence per model).
    pub ls: Vec<usize>,
    /// Interactions per training mechanism.
    pub m: usize,
    /// Evaluation mechanisms (the same for every L, model and method).
    pub n: usize,
    /// Independently trained models (own data and seed each).
    pub models: usize,
    #[serde(default = "d_epochs")]
    pub epochs: usize,
    #[serde(default = "d_agents")]
    pub agents: Vec<AgentKind>,
    #[serde(default = "d_baselines")]
    pub baselines: Vec<AgentKind>,
    /// CPP-T's T.
    #[serde(default = "d_t")]
    pub t: usize,
    #[serde(default = "d_eval_seed")]
    pub eval_seed_start: u64,
    /// Output folder (default runs/experiments/NAME).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Overrides of the reference defaults, as in `--config`.
    #[serde(default)]
    pub config: Config,
}

impl ExperimentConfig {
    pub fn load(path: &Path) -> Result<Self, BoxError> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let c: ExperimentConfig = toml::from_str(&text).map_err(|e| format!("{} is not a valid experiment: {e}", path.display()))?;
        c.config.validate()?;
        if c.ls.is_empty() || c.models == 0 || c.n == 0 || c.m == 0 {
            return Err(format!("{}: ls, models, n and m must be non-empty / positive", path.display()).into());
        }
        Ok(c)
    }

    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from("runs/experiments").join(&self.name))
    }

    fn l_max(&self) -> usize {
        self.ls.iter().copied().max().unwrap_or(0)
    }
}

/// One evaluated (agent, model, L) combination, or a baseline.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Unit {
    pub domain: MechanismKind,
    pub agent: AgentKind,
    pub strategy: Option<Strategy>,
    pub model: Option<usize>,
    pub l: Option<usize>,
    pub outcomes: Vec<EvalOutcome>,
    pub seconds: f64,
}

/// Training data seeds: model k uses seeds k·100,000 onwards (never the evaluation seeds).
pub fn data_seed(model: usize) -> u64 {
    model as u64 * 100_000
}

fn strategy_name(s: Strategy) -> &'static str {
    match s {
        Strategy::Random => "random",
        Strategy::GpUcb => "gp-ucb",
    }
}

/// Runs (or resumes) the whole protocol; returns all units.
pub fn run(exp: &ExperimentConfig, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, BoxError> {
    let out = exp.out_dir();
    std::fs::create_dir_all(out.join("units"))?;
    let config = &exp.config;
    let resolved = serde_json::json!({"experiment": exp, "git_hash": crate::GIT_HASH, "counting": super::COUNTING,
        "seeds": {"training_data": "model k: k*100000 + i", "training": "model k: seed k", "evaluation": exp.eval_seed_start}});
    write_atomic(&out.join("resolved.json"), &serde_json::to_string_pretty(&resolved)?)?;
    let mut units = vec![];
    let mut renderer: Option<ContextRenderer> = None;
    for &domain in &exp.domains {
        // Context images of the evaluation mechanisms, rendered once per domain.
        let eval_mechs: Vec<Mechanism> = (0..exp.n as u64).map(|i| Mechanism::from_seed(domain, exp.eval_seed_start + i, config)).collect();
        let mut eval_images: Option<Vec<RgbImage>> = None;
        for &agent in &exp.baselines {
            let path = out.join("units").join(format!("{domain}-baseline-{}.json", agent.name()));
            let unit = cached(&path, || {
                let t0 = std::time::Instant::now();
                let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
                let outcomes = evaluate(&spec, config, None, &|_| {})?;
                Ok(Unit { domain, agent, strategy: None, model: None, l: None, outcomes, seconds: t0.elapsed().as_secs_f64() })
            })?;
            log(&format!(
                "{domain} baseline {}: median {}",
                agent.name(),
                Summary::of(&unit.outcomes, config.protocol.max_interactions).median
            ));
            units.push(unit);
        }
        for &strategy in &exp.strategies {
            for model in 0..exp.models {
                let tag = format!("{domain}-{}-model{model}", strategy_name(strategy));
                let data_dir = out.join("data").join(&tag);
                let dataset = if data_dir.join("dataset.json").exists() {
                    Dataset::load(&data_dir)?
                } else {
                    let t0 = std::time::Instant::now();
                    let spec = CollectSpec { domain, strategy, mechanisms: exp.l_max(), interactions: exp.m, seed_start: data_seed(model) };
                    let collected = super::collect(&spec, config, &data_dir.join("collect-log.jsonl"), &|_| {})?;
                    let mechs: Vec<Mechanism> = collected.iter().map(|c| c.mechanism).collect();
                    let r = renderer.get_or_insert(ContextRenderer::new(config)?);
                    let images = r.render_context_batch(&mechs)?;
                    let ds =
                        super::dataset_from(domain, serde_json::json!({"collect": spec, "git_hash": crate::GIT_HASH}), &collected, images);
                    ds.save(&data_dir)?;
                    log(&format!("{tag}: collected {} × {} in {:.1} s", exp.l_max(), exp.m, t0.elapsed().as_secs_f64()));
                    ds
                };
                for &l in &exp.ls {
                    let ckpt = out.join("models").join(format!("{tag}-L{l}.safetensors"));
                    if !ckpt.exists() {
                        let t0 = std::time::Instant::now();
                        let ds = dataset.prefix(l, exp.m);
                        let opts = TrainOptions { epochs: exp.epochs, seed: model as u64, ..TrainOptions::from_config(config) };
                        super::train_to_checkpoint(
                            &ds,
                            config,
                            &opts,
                            &ckpt,
                            HashMap::from([("dataset".to_string(), tag.clone())]),
                            &mut |_| {},
                        )?;
                        log(&format!("{tag} L={l}: trained in {:.1} s", t0.elapsed().as_secs_f64()));
                    }
                    let mut priors: Option<Vec<Arc<dyn PriorMean>>> = None;
                    for &agent in &exp.agents {
                        let path = out.join("units").join(format!("{tag}-L{l}-{}.json", agent.name()));
                        let unit = cached(&path, || {
                            let t0 = std::time::Instant::now();
                            if priors.is_none() {
                                if eval_images.is_none() {
                                    let r = renderer.get_or_insert(ContextRenderer::new(config)?);
                                    eval_images = Some(r.render_context_batch(&eval_mechs)?);
                                }
                                let (net, _) = load_checkpoint(&ckpt, Some(domain), config, tch::Device::Cpu)?;
                                let policy = PolicyType::matched(domain);
                                let imgs = eval_images.as_ref().expect("rendered");
                                priors = Some(
                                    imgs.iter()
                                        .map(|img| Arc::new(NetworkPrior::new(&net, policy, img, config)) as Arc<dyn PriorMean>)
                                        .collect(),
                                );
                            }
                            let spec = EvaluateSpec {
                                domain,
                                agent,
                                seed_start: exp.eval_seed_start,
                                count: exp.n,
                                t: Some(exp.t),
                                prior: Some(ckpt.display().to_string()),
                            };
                            let outcomes = evaluate(&spec, config, priors.as_deref(), &|_| {})?;
                            Ok(Unit {
                                domain,
                                agent,
                                strategy: Some(strategy),
                                model: Some(model),
                                l: Some(l),
                                outcomes,
                                seconds: t0.elapsed().as_secs_f64(),
                            })
                        })?;
                        log(&format!(
                            "{tag} L={l} {}: median {} ({:.1} s)",
                            agent.name(),
                            Summary::of(&unit.outcomes, config.protocol.max_interactions).median,
                            unit.seconds
                        ));
                        units.push(unit);
                    }
                }
            }
        }
    }
    write_results(exp, &units, &out)?;
    Ok(units)
}

/// Loads a unit from `path`, or computes and writes it.
fn cached(path: &Path, compute: impl FnOnce() -> Result<Unit, BoxError>) -> Result<Unit, BoxError> {
    if let Ok(text) = std::fs::read_to_string(path)
        && let Ok(u) = serde_json::from_str::<Unit>(&text)
    {
        return Ok(u);
    }
    let u = compute()?;
    write_atomic(path, &serde_json::to_string(&u)?)?;
    Ok(u)
}

fn pooled(units: &[Unit], f: impl Fn(&Unit) -> bool, value: impl Fn(&EvalOutcome) -> f64) -> Option<(f64, f64, f64)> {
    let mut v: Vec<f64> = units.iter().filter(|u| f(u)).flat_map(|u| u.outcomes.iter().map(&value)).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some((super::quantile(&v, 0.5), super::quantile(&v, 0.25), super::quantile(&v, 0.75)))
}

/// (L, median, q25, q75) of `value` pooled over models and mechanisms, for each L with data.
fn band_vs_l(
    exp: &ExperimentConfig,
    units: &[Unit],
    domain: MechanismKind,
    agent: AgentKind,
    strategy: Strategy,
    value: impl Fn(&EvalOutcome) -> f64 + Copy,
) -> Vec<(f64, f64, f64, f64)> {
    exp.ls
        .iter()
        .filter_map(|&l| {
            pooled(units, |u| u.domain == domain && u.agent == agent && u.strategy == Some(strategy) && u.l == Some(l), value)
                .map(|(m, a, b)| (l as f64, m, a, b))
        })
        .collect()
}

/// results.json / results.csv and the PNG figures.
pub fn write_results(exp: &ExperimentConfig, units: &[Unit], out: &Path) -> Result<(), BoxError> {
    use plotters::style::RGBColor;
    let cap = exp.config.protocol.max_interactions;
    let mut csv = String::from("domain,agent,strategy,model,L,seed,interactions,success,final_regret\n");
    for u in units {
        for o in &u.outcomes {
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                u.domain,
                u.agent.name(),
                u.strategy.map(strategy_name).unwrap_or("-"),
                u.model.map(|m| m.to_string()).unwrap_or_default(),
                u.l.map(|m| m.to_string()).unwrap_or_default(),
                o.seed,
                o.interactions,
                o.success,
                o.final_regret
            ));
        }
    }
    write_atomic(&out.join("results.csv"), &csv)?;
    let mut summary = vec![];
    for u in units {
        summary.push(serde_json::json!({"domain": u.domain, "agent": u.agent, "strategy": u.strategy, "model": u.model, "L": u.l,
            "summary": Summary::of(&u.outcomes, cap), "seconds": u.seconds}));
    }
    let results = serde_json::json!({"experiment": exp, "git_hash": crate::GIT_HASH, "counting": super::COUNTING, "units": summary});
    write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    std::fs::create_dir_all(out.join("plots"))?;
    let colours = |s: Strategy| match s {
        Strategy::GpUcb => RGBColor(214, 39, 40),
        Strategy::Random => RGBColor(23, 190, 207),
    };
    for &domain in &exp.domains {
        // Fig. "regret": interactions-to-success vs L for CPP, per data strategy, with baselines.
        let mut series = vec![];
        for &s in &exp.strategies {
            let points = band_vs_l(exp, units, domain, AgentKind::Cpp, s, |o| o.interactions as f64);
            if !points.is_empty() {
                series.push(super::plots::Series {
                    label: format!("CPP, trained on {} data", strategy_name(s)),
                    colour: colours(s),
                    points,
                    constant: false,
                });
            }
        }
        for &b in &exp.baselines {
            if let Some((m, a, c)) =
                pooled(units, |u| u.domain == domain && u.agent == b && u.strategy.is_none(), |o| o.interactions as f64)
            {
                let colour = if b == AgentKind::GpUcb { RGBColor(44, 160, 44) } else { RGBColor(31, 119, 180) };
                series.push(super::plots::Series {
                    label: format!("{} baseline", b.name()),
                    colour,
                    points: vec![(0.0, m, a, c)],
                    constant: true,
                });
            }
        }
        super::plots::bands(
            &out.join("plots").join(format!("regret-{domain}.png")),
            &format!("{domain}s: interactions to success (median, 25-75 %)"),
            "interactions",
            (cap + 10) as f64,
            &series,
        )?;
        // Fig. "nn-vs-cpp": regret of NN-only (T = 0) and CPP-T (T GP-UCB steps) vs L.
        let mut series = vec![];
        for (agent, label, colour) in [
            (AgentKind::NnOnly, "NN only (T = 0)".to_string(), RGBColor(148, 103, 189)),
            (AgentKind::CppT, format!("CPP, T = {}", exp.t), RGBColor(214, 39, 40)),
        ] {
            for &s in &exp.strategies {
                let points = band_vs_l(exp, units, domain, agent, s, |o| o.final_regret.max(0.0));
                if !points.is_empty() {
                    let c = if s == Strategy::Random { RGBColor(colour.0 / 2 + 60, colour.1 / 2 + 60, colour.2 / 2 + 60) } else { colour };
                    series.push(super::plots::Series {
                        label: format!("{label}, {} data", strategy_name(s)),
                        colour: c,
                        points,
                        constant: false,
                    });
                }
            }
        }
        super::plots::bands(
            &out.join("plots").join(format!("nn-vs-cpp-{domain}.png")),
            &format!("{domain}s: regret after T steps (median, 25-75 %)"),
            "regret",
            1.05,
            &series,
        )?;
        // Fig. "door-hists": motion/max of the training data, per strategy (model 0, L_max).
        let mut panels = vec![];
        for &s in &exp.strategies {
            let dir = out.join("data").join(format!("{domain}-{}-model0", strategy_name(s)));
            if let Ok(ds) = Dataset::load(&dir) {
                let v: Vec<f64> =
                    ds.samples.iter().map(|x| x.net_motion / ds.mechanisms[x.mechanism].max_net_motion(&exp.config)).collect();
                panels.push((format!("{} data ({} interactions)", strategy_name(s), v.len()), v));
            }
        }
        if !panels.is_empty() {
            super::plots::histograms(
                &out.join("plots").join(format!("hists-{domain}.png")),
                &format!("{domain}s: training data, net motion / max"),
                &panels,
            )?;
        }
    }
    Ok(())
}
