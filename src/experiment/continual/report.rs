//! The closed loop's results: results.json, curve.csv, stream.csv and the figures.

use super::*;

pub(super) struct DomainReport {
    pub domain: MechanismKind,
    pub baseline: Vec<EvalOutcome>,
    pub evaluations: Vec<Evaluation>,
    pub stream: Vec<StreamMechanism>,
}

/// results.json (per domain: the curve, the GP-UCB line, the stream's summary), curve.csv,
/// stream.csv and the figures.
pub(super) fn write_results(exp: &ContinualConfig, report: &[DomainReport], out: &Path) -> Result<(), ExperimentError> {
    let cap = exp.config.protocol.max_interactions;
    let mut domains = serde_json::Map::new();
    let mut curve_csv = String::from(
        "domain,mechanisms,interactions_spent,cpp_median,cpp_q25,cpp_q75,nn_only_success_rate,cpp_t_success_rate,stream_median\n",
    );
    let mut stream_csv = String::from("domain,index,seed,agent,prior_from,interactions,success,executed\n");
    for r in report {
        let curve: Vec<CurvePoint> = r.evaluations.iter().map(|e| e.point(&r.stream, exp.retrain_every, cap)).collect();
        for p in &curve {
            curve_csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                r.domain,
                p.mechanisms,
                p.interactions_spent,
                p.cpp_median,
                p.cpp_q25,
                p.cpp_q75,
                p.nn_only_success_rate,
                p.cpp_t_success_rate,
                p.stream_median
            ));
        }
        for s in &r.stream {
            stream_csv.push_str(&format!(
                "{},{},{},{},{},{},{},{}\n",
                r.domain,
                s.index,
                s.mechanism.seed,
                s.agent.name(),
                s.prior_from,
                s.outcome.interactions,
                s.outcome.success,
                s.results.len()
            ));
        }
        let stream_outcomes: Vec<EvalOutcome> = r.stream.iter().map(|s| s.outcome.clone()).collect();
        domains.insert(
            r.domain.to_string(),
            serde_json::json!({"curve": curve, "gp_ucb": Summary::of(&r.baseline, cap), "stream": Summary::of(&stream_outcomes, cap),
                "interactions_spent": r.stream.iter().map(|s| s.results.len()).sum::<usize>()}),
        );
        figures(exp, r, &curve, out)?;
    }
    let seeds = serde_json::json!({"stream": exp.seed_start, "evaluation": exp.eval_seed_start, "training": "training.seed of the config, every retrain"});
    let results = serde_json::json!({"continual": exp, "git_hash": crate::GIT_HASH, "counting": crate::experiment::COUNTING, "seeds": seeds, "domains": domains});
    write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    write_atomic(&out.join("curve.csv"), &curve_csv)?;
    write_atomic(&out.join("stream.csv"), &stream_csv)?;
    Ok(())
}

/// The learning curve against mechanisms met and against interactions spent.
fn figures(exp: &ContinualConfig, r: &DomainReport, curve: &[CurvePoint], out: &Path) -> Result<(), ExperimentError> {
    use crate::experiment::plots::Series;
    use plotters::style::RGBColor;
    let cap = exp.config.protocol.max_interactions;
    let gp = Summary::of(&r.baseline, cap);
    std::fs::create_dir_all(out.join("plots"))?;
    for (axis, x_label, x_of) in [
        ("mechanisms", "stream mechanisms met", (|p: &CurvePoint| p.mechanisms as f64) as fn(&CurvePoint) -> f64),
        ("interactions", "interactions spent on the stream", |p: &CurvePoint| p.interactions_spent as f64),
    ] {
        let series = vec![
            Series {
                label: "CPP (closed loop)".into(),
                colour: RGBColor(214, 39, 40),
                points: curve.iter().map(|p| (x_of(p), p.cpp_median, p.cpp_q25, p.cpp_q75)).collect(),
                constant: false,
            },
            Series {
                label: "GP-UCB (no prior)".into(),
                colour: RGBColor(44, 160, 44),
                points: vec![(0.0, gp.median, gp.q25, gp.q75)],
                constant: true,
            },
        ];
        let title = format!("{}s, closed loop: interactions to success on novel mechanisms", r.domain);
        crate::experiment::plots::bands_x(
            &out.join("plots").join(format!("continual-{}-{axis}.png", r.domain)),
            &title,
            x_label,
            "interactions (median, 25-75 %)",
            (cap + 10) as f64,
            &series,
        )?;
        let rates = vec![
            Series {
                label: "NN-only success".into(),
                colour: RGBColor(148, 103, 189),
                points: curve.iter().map(|p| (x_of(p), p.nn_only_success_rate, p.nn_only_success_rate, p.nn_only_success_rate)).collect(),
                constant: false,
            },
            Series {
                label: format!("CPP-T success (T = {})", exp.config.protocol.cpp_t_steps),
                colour: RGBColor(31, 119, 180),
                points: curve.iter().map(|p| (x_of(p), p.cpp_t_success_rate, p.cpp_t_success_rate, p.cpp_t_success_rate)).collect(),
                constant: false,
            },
        ];
        let title = format!("{}s, closed loop: success rate on novel mechanisms", r.domain);
        crate::experiment::plots::bands_x(
            &out.join("plots").join(format!("continual-{}-success-{axis}.png", r.domain)),
            &title,
            x_label,
            "success rate",
            1.05,
            &rates,
        )?;
    }
    Ok(())
}
