//! `articulate` for Python: the library's own mechanisms, simulator, renderer, agents and prior
//! behind a thin PyO3 layer — no second implementation. The Gymnasium environment and the
//! friendly names are pure Python on top (`python/articulate/`). Every error of the library
//! reaches Python as an `articulate.Error` (a `ValueError`; `ConfigError`, `PriorError` and
//! `InputError` say which kind) carrying articulate's message, never a crash.

use articulate::action::{Action, PolicyType};
use articulate::agent::{AgentKind, Session};
use articulate::config::Config;
use articulate::gp::PriorMean;
use articulate::mechanism::{Mechanism, MechanismKind};
use articulate::prior::PriorModel;
use articulate::render::ContextRenderer;
use articulate::sim::{EndReason, InteractionResult};
use numpy::{PyArray1, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

pyo3::create_exception!(
    _articulate,
    Error,
    PyValueError,
    "An error of the articulate library, with its message (a ValueError, as every error was before)."
);
pyo3::create_exception!(_articulate, ConfigError, Error, "A bad config (TOML text or path), domain or agent name.");
pyo3::create_exception!(_articulate, PriorError, Error, "A prior file that is missing, corrupt or does not fit the mechanism or agent.");
pyo3::create_exception!(_articulate, InputError, Error, "An action, reward, image or count of the wrong shape or value.");

fn error(e: impl std::fmt::Display) -> PyErr {
    Error::new_err(e.to_string())
}
fn config_error(e: impl std::fmt::Display) -> PyErr {
    ConfigError::new_err(e.to_string())
}
fn prior_error(e: impl std::fmt::Display) -> PyErr {
    PriorError::new_err(e.to_string())
}
fn input_error(e: impl std::fmt::Display) -> PyErr {
    InputError::new_err(e.to_string())
}

/// The library's defaults, or a `--config`-style TOML text over them.
fn config_from(toml: Option<&str>) -> PyResult<Config> {
    match toml {
        Some(text) => Config::from_toml_str(text, "config").map_err(config_error),
        None => Ok(Config::default()),
    }
}

fn domain_from(name: &str) -> PyResult<MechanismKind> {
    name.parse::<MechanismKind>().map_err(config_error)
}

fn agent_from(name: &str) -> PyResult<AgentKind> {
    name.parse::<AgentKind>().map_err(config_error)
}

/// One busybox with one mechanism, drawn from its seed exactly as the CLI draws it.
#[pyclass(module = "articulate._articulate", frozen)]
struct Busybox {
    mechanism: Mechanism,
    config: Config,
}

#[pymethods]
impl Busybox {
    #[new]
    #[pyo3(signature = (domain, seed, config=None))]
    fn new(domain: &str, seed: u64, config: Option<&str>) -> PyResult<Self> {
        let config = config_from(config)?;
        Ok(Busybox { mechanism: Mechanism::from_seed(domain_from(domain)?, seed, &config), config })
    }

    #[getter]
    fn domain(&self) -> &'static str {
        self.mechanism.kind().name()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.mechanism.seed
    }

    /// 0 prismatic (pitch, q), 1 revolute (pitch, radius, q).
    #[getter]
    fn policy(&self) -> u8 {
        match PolicyType::matched(self.mechanism.kind()) {
            PolicyType::Prismatic => 0,
            PolicyType::Revolute => 1,
        }
    }

    /// r*: the largest net motion any action can reach (m).
    #[getter]
    fn max_net_motion(&self) -> f64 {
        self.mechanism.max_net_motion(&self.config)
    }

    /// The mechanism's parameters as JSON (the `act --json` schema).
    #[getter]
    fn params_json(&self) -> String {
        self.mechanism.params_json().to_string()
    }

    /// (low, high) of the domain's action parameters.
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = PolicyType::matched(self.mechanism.kind()).bounds(&self.config.actions);
        (b.iter().map(|r| r[0]).collect(), b.iter().map(|r| r[1]).collect())
    }

    /// The ground-truth action's parameters.
    fn ground_truth(&self) -> Vec<f64> {
        Action::ground_truth(&self.mechanism, &self.config).params
    }

    /// Executes one interaction (the simulator of `articulate act`); out-of-bounds, NaN or a
    /// wrong number of parameters raise ValueError.
    fn execute<'py>(&self, py: Python<'py>, action: Vec<f64>) -> PyResult<Bound<'py, PyDict>> {
        let policy = PolicyType::matched(self.mechanism.kind());
        let action = Action::new(policy, action, &self.config.actions).map_err(input_error)?;
        let r = py.detach(|| articulate::sim::execute(&self.mechanism, &action, &self.config)).map_err(error)?;
        let d = PyDict::new(py);
        d.set_item("net_motion", r.net_motion)?;
        d.set_item("regret", r.regret)?;
        d.set_item("steps", r.steps)?;
        d.set_item("end", serde_json::to_value(r.end).map_err(error)?.as_str().unwrap_or("unknown"))?;
        d.set_item("final_joint_position", r.final_joint_position)?;
        d.set_item("displacement", r.displacement.to_vec())?;
        Ok(d)
    }

    /// The busybox as URDF (primitive geometry, a link named `handle`).
    fn urdf(&self) -> String {
        articulate::urdf::Robot::busybox(&self.mechanism, &self.config).to_xml()
    }
}

/// The offscreen renderer (bevy / wgpu): one per process is enough.
#[pyclass(module = "articulate._articulate", unsendable)]
struct Renderer {
    inner: ContextRenderer,
}

#[pymethods]
impl Renderer {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&str>) -> PyResult<Self> {
        let config = config_from(config)?;
        Ok(Renderer { inner: ContextRenderer::new(&config).map_err(error)? })
    }

    /// The network's context image, uint8 H × W × 3 (the bytes handed over, not copied).
    fn context_image<'py>(&mut self, py: Python<'py>, busybox: &Busybox) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let img = self.inner.render_context(&busybox.mechanism).map_err(error)?;
        to_numpy(py, img)
    }

    /// Several context images in one pipelined pass (a few ms each instead of tens).
    fn context_images<'py>(&mut self, py: Python<'py>, busyboxes: Vec<PyRef<'py, Busybox>>) -> PyResult<Vec<Bound<'py, PyArray3<u8>>>> {
        let mechs: Vec<Mechanism> = busyboxes.iter().map(|b| b.mechanism).collect();
        let images = self.inner.render_context_batch(&mechs).map_err(error)?;
        images.into_iter().map(|img| to_numpy(py, img)).collect()
    }
}

/// An image as a numpy array that owns the renderer's bytes (no copy).
fn to_numpy(py: Python<'_>, img: articulate::raster::RgbImage) -> PyResult<Bound<'_, PyArray3<u8>>> {
    let (h, w) = (img.height as usize, img.width as usize);
    PyArray1::from_vec(py, img.data).reshape([h, w, 3])
}

/// An encoded image: its bytes, (height, width), and the prior it gives.
type Encoded = (Vec<u8>, [usize; 2], Arc<dyn PriorMean>);

/// A prior file (one network or an ensemble), as `--prior` reads it.
#[pyclass(module = "articulate._articulate", unsendable)]
struct Prior {
    model: PriorModel,
    config: Config,
    /// The last image encoded and its prior: a batch of queries on one mechanism encodes once.
    last: std::cell::RefCell<Option<Encoded>>,
}

impl Prior {
    fn encode(&self, image: &PyReadonlyArray3<'_, u8>) -> PyResult<Arc<dyn PriorMean>> {
        let shape = image.shape();
        if shape[2] != 3 {
            return Err(input_error(format!("the image must be H × W × 3 uint8, not {shape:?}")));
        }
        let bytes = image.as_slice().map_err(input_error)?;
        let size = [shape[0], shape[1]];
        if let Some((b, s, mean)) = self.last.borrow().as_ref()
            && *s == size
            && b.as_slice() == bytes
        {
            return Ok(mean.clone());
        }
        let img = articulate::raster::RgbImage { width: shape[1] as u32, height: shape[0] as u32, data: bytes.to_vec() };
        let policy = PolicyType::matched(self.domain_kind());
        let mean = self.model.encode(policy, &img, &self.config).map_err(prior_error)?.mean;
        *self.last.borrow_mut() = Some((img.data, size, mean.clone()));
        Ok(mean)
    }

    fn domain_kind(&self) -> MechanismKind {
        self.model.members()[0].1.domain
    }
}

#[pymethods]
impl Prior {
    #[new]
    #[pyo3(signature = (path, config=None))]
    fn new(path: &str, config: Option<&str>) -> PyResult<Self> {
        let config = config_from(config)?;
        let model = PriorModel::load(std::path::Path::new(path), None, &config, tch::Device::Cpu).map_err(prior_error)?;
        Ok(Prior { model, config, last: std::cell::RefCell::new(None) })
    }

    #[getter]
    fn domain(&self) -> &'static str {
        self.domain_kind().name()
    }

    /// How the file was made (L, recipe, epochs, validation MSE), from its metadata.
    #[getter]
    fn summary(&self) -> String {
        self.model.summary()
    }

    /// The prior's predicted net motion (m) for each row of `actions` (N × d) on the mechanism
    /// whose context image is `image`.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        image: PyReadonlyArray3<'py, u8>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mean = self.encode(&image)?;
        let (n, d) = (actions.shape()[0], actions.shape()[1]);
        let want = PolicyType::matched(self.domain_kind()).dim();
        if d != want {
            return Err(input_error(format!("a {} action has {want} parameters, not {d}", self.domain())));
        }
        let xs = actions.as_slice().map_err(input_error)?.to_vec();
        let mut out = vec![0.0; n];
        py.detach(|| mean.mean_batch(&xs, d, &mut out));
        Ok(PyArray1::from_vec(py, out))
    }
}

/// An agent's session on one busybox: propose, observe, best estimate (the library's `Session`).
#[pyclass(module = "articulate._articulate", unsendable)]
struct Agent {
    session: Session,
    busybox: Mechanism,
    last: Option<(Action, Option<articulate::gp::Decision>)>,
}

#[pymethods]
impl Agent {
    #[new]
    /// `image`: the busybox's context image (`Renderer.context_image`), which the prior encodes.
    #[pyo3(signature = (kind, busybox, image=None, prior=None, beta=2.0))]
    fn new(kind: &str, busybox: &Busybox, image: Option<PyReadonlyArray3<'_, u8>>, prior: Option<&Prior>, beta: f64) -> PyResult<Self> {
        let kind = agent_from(kind)?;
        let mut config = busybox.config.clone();
        config.gp.beta = beta;
        let mean = match (kind.uses_prior(), prior, image) {
            (true, Some(p), Some(image)) => {
                if p.domain_kind() != busybox.mechanism.kind() {
                    return Err(prior_error(format!("a {} prior cannot guide a {} agent", p.domain(), busybox.domain())));
                }
                Some(p.encode(&image)?)
            }
            (true, _, _) => return Err(prior_error(format!("the {} agent needs a prior and the context image", kind.name()))),
            (false, _, _) => None,
        };
        let session = Session::new(kind, busybox.mechanism, &config, mean, config.search.candidates_evaluate).map_err(error)?;
        Ok(Agent { session, busybox: busybox.mechanism, last: None })
    }

    /// The next exploration action (GP-UCB on prior + GP, or random).
    fn propose(&mut self) -> Vec<f64> {
        let (action, decision) = self.session.propose();
        let params = action.params.clone();
        self.last = Some((action, decision));
        params
    }

    /// Records an executed action and its reward (net motion, m); the GP learns it.
    fn observe(&mut self, action: Vec<f64>, reward: f64) -> PyResult<()> {
        let config = self.session.config().clone();
        let action = Action::new(self.session.policy(), action, &config.actions).map_err(input_error)?;
        if !reward.is_finite() {
            return Err(input_error("the reward must be a finite number (net motion in m)"));
        }
        let decision = self.last.take().filter(|(a, _)| *a == action).and_then(|(_, d)| d);
        let r_star = self.busybox.max_net_motion(&config);
        let result = InteractionResult {
            action,
            net_motion: reward,
            regret: (r_star - reward) / r_star,
            steps: 0,
            end: EndReason::Stalled,
            final_joint_position: f64::NAN,
            displacement: [0.0; 3],
        };
        self.session.observe(result, decision.as_ref()).map_err(error)
    }

    /// The best estimate (β = 0 on prior + GP mean; Random: the best action tried).
    fn best_estimate(&mut self) -> Vec<f64> {
        self.session.best_estimate().0.params
    }

    /// Exploration actions observed so far.
    fn __len__(&self) -> usize {
        self.session.steps.len()
    }
}

/// `articulate evaluate --json` as a string: the same object, byte for byte in its numbers.
// Python's keyword signature, one argument per CLI flag.
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (domain, agent, seed_start, count, prior=None, t=None, config=None))]
fn evaluate_json(
    py: Python<'_>,
    domain: &str,
    agent: &str,
    seed_start: u64,
    count: usize,
    prior: Option<&str>,
    t: Option<usize>,
    config: Option<&str>,
) -> PyResult<String> {
    let (domain, agent, config) = (domain_from(domain)?, agent_from(agent)?, config_from(config)?);
    if count == 0 {
        return Err(input_error("count = 0 evaluates no mechanism: give at least 1"));
    }
    let path = prior.map(str::to_string).unwrap_or_else(|| articulate::prior::manifest::default_prior_path(domain).display().to_string());
    let priors = match agent.uses_prior() {
        true => {
            let model = PriorModel::load(std::path::Path::new(&path), Some(domain), &config, tch::Device::Cpu).map_err(prior_error)?;
            Some(articulate::experiment::mechanism_priors(&model, domain, seed_start, count, &config).map_err(prior_error)?)
        }
        false => None,
    };
    let spec = articulate::experiment::EvaluateSpec { domain, agent, seed_start, count, t, prior: agent.uses_prior().then_some(path) };
    let outcomes = py.detach(|| articulate::experiment::evaluate(&spec, &config, priors.as_deref(), &|_| {})).map_err(error)?;
    serde_json::to_string_pretty(&articulate::experiment::evaluation_json(&spec, &config, &outcomes)).map_err(error)
}

/// (height, width) of the context image the network reads (the camera's crop).
#[pyfunction]
#[pyo3(signature = (config=None))]
fn context_shape(config: Option<&str>) -> PyResult<(u32, u32)> {
    let cam = config_from(config)?.camera;
    Ok((cam.crop_rows[1] - cam.crop_rows[0], cam.crop_cols[1] - cam.crop_cols[0]))
}

/// The regret below which an interaction opens the mechanism (`protocol.success_regret`).
#[pyfunction]
#[pyo3(signature = (config=None))]
fn success_regret(config: Option<&str>) -> PyResult<f64> {
    Ok(config_from(config)?.protocol.success_regret)
}

#[pymodule]
fn _articulate(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("GIT_HASH", articulate::GIT_HASH)?;
    // The library's constants, so that Python never copies them.
    m.add("SUCCESS_REGRET", Config::default().protocol.success_regret)?;
    m.add("TEST_SEED_START", articulate::mechanism::EVAL_SEED_START)?;
    m.add_function(wrap_pyfunction!(success_regret, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add("PriorError", m.py().get_type::<PriorError>())?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add_class::<Busybox>()?;
    m.add_class::<Renderer>()?;
    m.add_class::<Prior>()?;
    m.add_class::<Agent>()?;
    m.add_function(wrap_pyfunction!(evaluate_json, m)?)?;
    m.add_function(wrap_pyfunction!(context_shape, m)?)?;
    Ok(())
}
