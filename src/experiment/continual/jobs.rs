//! The closed loop's work units, each ready to run on any thread (a retrain, an evaluation),
//! and the rules a stream mechanism is treated by.

use super::*;

/// One retrain, ready to run on any thread.
pub struct RetrainJob {
    pub(super) ds: Dataset,
    pub(super) config: Config,
    /// The previous retrain's checkpoint (None: the first retrain starts from scratch).
    pub(super) init: Option<PathBuf>,
    pub(super) path: PathBuf,
    pub(super) tag: String,
    pub(super) started: std::time::Instant,
}

impl RetrainJob {
    /// Trains and writes the checkpoint; returns the seconds since the job was prepared.
    pub fn run(self, on_epoch: &mut dyn FnMut(&EpochLog)) -> Result<f64, ExperimentError> {
        let device = crate::prior::train::tch_device(self.config.training.device)?;
        let init = self.init.as_ref().map(|p| load_checkpoint(p, Some(self.ds.domain), &self.config, device)).transpose()?;
        // The file's name, not its path: a run folder moved elsewhere keeps its checkpoints' bytes.
        let from = self.init.as_ref().map(|p| p.file_name().unwrap_or(p.as_os_str()).to_string_lossy().into_owned());
        crate::experiment::train_to_checkpoint_from(
            &self.ds,
            &self.config,
            init.as_ref().map(|(n, _)| n),
            from,
            &self.path,
            &self.tag,
            on_epoch,
        )?;
        Ok(self.started.elapsed().as_secs_f64())
    }
}

/// One evaluation, ready to run on any thread: the evaluation mechanisms' priors, encoded.
pub struct EvaluationJob {
    pub(super) priors: Vec<Arc<dyn PriorMean>>,
    pub(super) config: Config,
    pub(super) domain: MechanismKind,
    pub(super) seed_start: u64,
    pub(super) n: usize,
    pub(super) mechanisms: usize,
    pub(super) interactions_spent: usize,
    pub(super) train_seconds: f64,
    pub(super) best_validation_mse: Option<f64>,
    pub(super) path: PathBuf,
    pub(super) started: std::time::Instant,
}

impl EvaluationJob {
    /// Runs the evaluation and writes its unit.
    pub fn run(self) -> Result<Evaluation, ExperimentError> {
        let c = &self.config;
        let outcomes =
            crate::experiment::evaluate_cpp_family(self.domain, self.seed_start, self.n, c.protocol.cpp_t_steps, c, &self.priors)?;
        let e = Evaluation {
            domain: self.domain,
            mechanisms: self.mechanisms,
            interactions_spent: self.interactions_spent,
            outcomes,
            train_seconds: self.train_seconds,
            evaluate_seconds: self.started.elapsed().as_secs_f64(),
            best_validation_mse: self.best_validation_mse,
        };
        crate::experiment::run_folder::write_unit(&self.path, &e)?;
        Ok(e)
    }
}

/// How the robot treats a stream mechanism: which agent, which plan, which extras.
#[derive(Clone, Copy)]
pub struct Rules<'a> {
    pub exp: &'a ContinualConfig,
    pub domain: MechanismKind,
    pub config: &'a Config,
}

impl Rules<'_> {
    /// Stream mechanism `index`'s episode: `first_agent` before the first retrain (no prior),
    /// `agent` with `prior` after it, on the agent's own plan capped at M.
    pub fn episode(&self, index: usize, prior: Option<Arc<dyn PriorMean>>) -> Result<crate::episode::Episode, ExperimentError> {
        let m = self.exp.mechanism(self.domain, index, self.config);
        let kind = if prior.is_some() { self.exp.agent } else { self.exp.first_agent };
        let session = Session::new(kind, m, self.config, prior, self.config.search.candidates_evaluate)?;
        let plan = Plan::for_agent(kind, self.exp.m, self.config.protocol.cpp_t_steps);
        Ok(crate::episode::Episode::new(session, plan))
    }

    /// A finished episode of stream mechanism `index` with its extras run: k more exploration
    /// actions after a success, r random actions; every executed interaction in order.
    pub fn finish(&self, index: usize, episode: crate::episode::Episode) -> Result<StreamMechanism, ExperimentError> {
        let why = "a stream episode was finished before it stopped";
        let outcome = episode.outcome().cloned().ok_or(ExperimentError::Invalid { path: self.exp.name.clone(), why })?;
        let mut session = episode.into_session();
        let mut results = executed_in_order(&session);
        if outcome.success {
            for _ in 0..self.exp.extra_after_success {
                results.push(session.explore_step()?.result.clone());
            }
        }
        let mut rng = rng_for(session.mechanism.seed, streams::CONTINUAL_RANDOM);
        let policy = PolicyType::matched(self.domain);
        for _ in 0..self.exp.random_per_mechanism {
            let action = Action::random(policy, &mut rng, &self.config.actions);
            results.push(crate::sim::execute(&session.mechanism, &action, self.config).map_err(crate::agent::AgentError::from)?);
        }
        let prior_from = self.exp.prior_from(index);
        Ok(StreamMechanism { index, mechanism: session.mechanism, agent: session.kind, prior_from, outcome, results })
    }
}

/// Tests and exploration actions of a session in the order they were executed.
fn executed_in_order(s: &Session) -> Vec<InteractionResult> {
    let mut out = vec![];
    for i in 0..=s.steps.len() {
        out.extend(s.tests.iter().filter(|t| t.after == i).map(|t| t.result.clone()));
        if let Some(step) = s.steps.get(i) {
            out.push(step.result.clone());
        }
    }
    out
}
