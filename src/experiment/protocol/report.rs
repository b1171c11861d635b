//! The protocol's results: results.json / results.csv / pooled.csv and the figures.

use super::*;

fn pooled(units: &[Unit], f: impl Fn(&Unit) -> bool, value: impl Fn(&EvalOutcome) -> f64) -> Option<(f64, f64, f64)> {
    let mut v: Vec<f64> = units.iter().filter(|u| f(u)).flat_map(|u| u.outcomes.iter().map(&value)).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some((crate::stats::quantile(&v, 0.5), crate::stats::quantile(&v, 0.25), crate::stats::quantile(&v, 0.75)))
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

/// Per (domain, agent, strategy, L): interactions and final regret pooled over models and
/// mechanisms (median, 25 %, 75 %) and the success count: the numbers behind the figures.
fn pooled_table(units: &[Unit]) -> String {
    let mut csv = String::from("domain,agent,strategy,L,count,successes,median,q25,q75,regret_median,regret_q25,regret_q75\n");
    let mut keys: Vec<(MechanismKind, AgentKind, Option<Strategy>, Option<usize>)> = vec![];
    for u in units {
        let k = (u.domain, u.agent, u.strategy, u.l);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (domain, agent, strategy, l) in keys {
        let sel = |u: &Unit| u.domain == domain && u.agent == agent && u.strategy == strategy && u.l == l;
        let count: usize = units.iter().filter(|u| sel(u)).map(|u| u.outcomes.len()).sum();
        let successes: usize = units.iter().filter(|u| sel(u)).flat_map(|u| &u.outcomes).filter(|o| o.success).count();
        let (Some(i), Some(r)) = (pooled(units, sel, |o| o.interactions as f64), pooled(units, sel, |o| o.final_regret.max(0.0))) else {
            continue;
        };
        csv.push_str(&format!(
            "{domain},{},{},{},{count},{successes},{},{},{},{:.4},{:.4},{:.4}\n",
            agent.name(),
            strategy.map(strategy_name).unwrap_or("-"),
            l.map(|l| l.to_string()).unwrap_or_else(|| "-".into()),
            i.0,
            i.1,
            i.2,
            r.0,
            r.1,
            r.2
        ));
    }
    csv
}

/// results.json / results.csv / pooled.csv and the PNG figures.
pub fn write_results(exp: &ExperimentConfig, units: &[Unit], out: &Path) -> Result<(), ExperimentError> {
    let layout = ProtocolFolder { run: RunFolder::finished(out.to_path_buf()) };
    let cap = exp.config.protocol.max_interactions;
    write_atomic(&out.join("results.csv"), results_csv(units))?;
    let summary: Vec<_> = units
        .iter()
        .map(|u| {
            serde_json::json!({"domain": u.domain, "agent": u.agent, "strategy": u.strategy, "model": u.model, "L": u.l,
                "summary": Summary::of(&u.outcomes, cap), "seconds": u.seconds})
        })
        .collect();
    let (totals, unreadable) = timing_totals(out);
    let mut results =
        serde_json::json!({"experiment": exp, "git_hash": crate::GIT_HASH, "counting": crate::experiment::COUNTING, "units": summary});
    if let Some(fields) = results.as_object_mut() {
        fields.extend(phase_summary(totals));
    }
    if unreadable > 0 {
        results["unreadable_timing_lines"] = serde_json::json!(unreadable);
    }
    write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    write_atomic(&out.join("pooled.csv"), pooled_table(units))?;
    std::fs::create_dir_all(out.join("plots"))?;
    for &domain in &exp.domains {
        regret_figure(exp, units, domain, &layout)?;
        nn_vs_cpp_figure(exp, units, domain, &layout)?;
        training_data_figure(exp, domain, &layout)?;
    }
    Ok(())
}

/// One row per evaluated mechanism of every unit.
fn results_csv(units: &[Unit]) -> String {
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
    csv
}

fn strategy_colour(s: Strategy) -> plotters::style::RGBColor {
    match s {
        Strategy::GpUcb => plotters::style::RGBColor(214, 39, 40),
        Strategy::Random => plotters::style::RGBColor(23, 190, 207),
        Strategy::GpUcbRandom => plotters::style::RGBColor(148, 103, 189),
    }
}

fn regret_figure(exp: &ExperimentConfig, units: &[Unit], domain: MechanismKind, layout: &ProtocolFolder) -> Result<(), ExperimentError> {
    use plotters::style::RGBColor;
    let cap = exp.config.protocol.max_interactions;
    // Fig. "regret": interactions-to-success vs L for CPP, per data strategy, with baselines.
    let mut series = vec![];
    for &s in exp.strategies_for(domain) {
        let points = band_vs_l(exp, units, domain, AgentKind::Cpp, s, |o| o.interactions as f64);
        if !points.is_empty() {
            series.push(crate::experiment::plots::Series {
                label: format!("CPP, trained on {} data", strategy_name(s)),
                colour: strategy_colour(s),
                points,
                constant: false,
            });
        }
        // The other placements of the same prior and the no-image control (issue #33), when
        // the experiment runs them.
        let others = [
            (AgentKind::CppFitted, RGBColor(230, 159, 0)),
            // Okabe-Ito reddish purple: apart from the GP-UCB baseline's green.
            (AgentKind::Pibo, RGBColor(204, 121, 167)),
            (AgentKind::PretrainedGp, RGBColor(0, 0, 0)),
        ];
        for (agent, colour) in others {
            let points = band_vs_l(exp, units, domain, agent, s, |o| o.interactions as f64);
            if exp.agents.contains(&agent) && !points.is_empty() {
                let label = format!("{}, trained on {} data", agent.name(), strategy_name(s));
                series.push(crate::experiment::plots::Series { label, colour, points, constant: false });
            }
        }
    }
    for &b in &exp.baselines {
        if let Some((m, a, c)) = pooled(units, |u| u.domain == domain && u.agent == b && u.strategy.is_none(), |o| o.interactions as f64) {
            let colour = match b {
                AgentKind::GpUcb => RGBColor(44, 160, 44),
                AgentKind::GpUcbFitted => RGBColor(213, 94, 0),
                _ => RGBColor(31, 119, 180),
            };
            series.push(crate::experiment::plots::Series {
                label: format!("{} baseline", b.name()),
                colour,
                points: vec![(0.0, m, a, c)],
                constant: true,
            });
        }
    }
    crate::experiment::plots::bands(
        &layout.plot("regret", domain),
        &format!("{domain}s: interactions to success (median, 25-75 %)"),
        "interactions",
        (cap + 10) as f64,
        &series,
    )?;
    Ok(())
}

fn nn_vs_cpp_figure(exp: &ExperimentConfig, units: &[Unit], domain: MechanismKind, layout: &ProtocolFolder) -> Result<(), ExperimentError> {
    use plotters::style::RGBColor;
    // Fig. "nn-vs-cpp": regret of NN-only (T = 0) and CPP-T (T GP-UCB steps) vs L.
    let mut series = vec![];
    for (agent, label, colour) in [
        (AgentKind::NnOnly, "NN only (T = 0)".to_string(), RGBColor(148, 103, 189)),
        (AgentKind::CppT, format!("CPP, T = {}", exp.config.protocol.cpp_t_steps), RGBColor(214, 39, 40)),
    ] {
        for &s in exp.strategies_for(domain) {
            let points = band_vs_l(exp, units, domain, agent, s, |o| o.final_regret.max(0.0));
            if !points.is_empty() {
                let c = if s == Strategy::Random { RGBColor(colour.0 / 2 + 60, colour.1 / 2 + 60, colour.2 / 2 + 60) } else { colour };
                series.push(crate::experiment::plots::Series {
                    label: format!("{label}, {} data", strategy_name(s)),
                    colour: c,
                    points,
                    constant: false,
                });
            }
        }
    }
    // A run without NN-only and CPP-T (e.g. the pre-trained GP alone) has nothing to draw here.
    if series.is_empty() {
        return Ok(());
    }
    crate::experiment::plots::bands(
        &layout.plot("nn-vs-cpp", domain),
        &format!("{domain}s: regret after T steps (median, 25-75 %)"),
        "regret",
        1.05,
        &series,
    )?;
    Ok(())
}

fn training_data_figure(exp: &ExperimentConfig, domain: MechanismKind, layout: &ProtocolFolder) -> Result<(), ExperimentError> {
    // Fig. "door-hists": motion/max of the training data per strategy — the first model's
    // data at L_max, as the paper's figure shows one collection.
    let mut panels = vec![];
    for &s in exp.strategies_for(domain) {
        let dir = layout.data(&ProtocolFolder::tag(domain, s, 0));
        // A shard or a merge may not hold model 0's data: that panel is left out, and said so.
        match Dataset::load(&dir) {
            Ok(ds) => {
                let v: Vec<f64> =
                    ds.samples.iter().map(|x| x.net_motion / ds.mechanisms[x.mechanism].max_net_motion(&exp.config)).collect();
                panels.push((format!("{} data ({} interactions)", strategy_name(s), v.len()), v));
            }
            Err(e) => tracing::warn!("training-data figure: {} data left out ({e})", strategy_name(s)),
        }
    }
    if !panels.is_empty() {
        crate::experiment::plots::histograms(
            &layout.plot("hists", domain),
            &format!("{domain}s: training data, net motion / max"),
            &panels,
        )?;
    }
    Ok(())
}
