//! What every run of the protocol and of the closed loop shares: its output folder
//! ([`RunFolder`]: the file keys, the record written once per run (`resolved.json`), which jobs
//! a shard runs, the unit cache a resumed or merged run reads, the timings), and the evaluation
//! set (a domain and a seed range → its mechanisms and their context images). `evaluate` and
//! `priors --evaluate` draw their mechanisms through the same [`EvaluationSet`].

use super::ExperimentError;
use crate::config::Config;
use crate::fsutil::write_atomic;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::render::{ContextRenderer, RgbImage};
use std::path::{Path, PathBuf};

/// Which jobs this process runs: job k belongs to shard k mod count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Whether job `k` (in the run's fixed job order) is this shard's.
    pub fn runs(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// "i/n", 0 ≤ i < n.
    fn from_str(text: &str) -> Result<Self, String> {
        let (i, n) = text.split_once('/').ok_or_else(|| format!("`{text}`: a shard is INDEX/COUNT, e.g. 0/3"))?;
        let parse = |v: &str| v.trim().parse::<usize>().map_err(|e| format!("`{text}`: {e}"));
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!("`{text}`: need 0 ≤ INDEX < COUNT"));
        }
        Ok(Shard { index, count })
    }
}

/// What a run does with its jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Every job, then the results (one process; resumes from the output folder).
    All,
    /// This shard's jobs only, no results (run the shards, then `Merge`).
    Shard(Shard),
    /// No computing: read every job's units from the output folder and write the results.
    Merge,
}

impl Mode {
    /// The mode the command line's `--shard` / `--merge` ask for (a shard wins).
    pub fn of(shard: Option<Shard>, merge: bool) -> Self {
        match (shard, merge) {
            (Some(s), _) => Mode::Shard(s),
            (None, true) => Mode::Merge,
            (None, false) => Mode::All,
        }
    }

    /// Whether job `k` (in the run's fixed job order) is this process's.
    pub fn runs(self, k: usize) -> bool {
        match self {
            Mode::Shard(s) => s.runs(k),
            Mode::All | Mode::Merge => true,
        }
    }

    /// Whether the run writes its results (every mode but a shard).
    pub fn writes_results(self) -> bool {
        !matches!(self, Mode::Shard(_))
    }
}

/// One run's output folder, the protocol's and the closed loop's alike: the subfolders every
/// run has, its record, its unit cache (a resumed run reads what is on disk; a merge computes
/// nothing) and its timings (`timings.jsonl`, summed into the results).
#[derive(Debug, Clone)]
pub struct RunFolder {
    out: PathBuf,
    mode: Mode,
}

impl RunFolder {
    /// Opens `out` for `mode`: creates `units/` and, unless merging, writes `resolved.json` with
    /// the run's own `record`. A folder an earlier run left is resumed only if its record
    /// agrees with this one outside `may_grow` (the keys of the record's run section that add
    /// units — more L, agents, models — or only say where the run goes): its units are keyed
    /// by name, and a run with another config must not take them for its own.
    pub fn open(out: PathBuf, mode: Mode, record: serde_json::Value, may_grow: &[&str]) -> Result<Self, ExperimentError> {
        let folder = Self::attach(out, mode)?;
        let resolved = folder.out.join("resolved.json");
        if let Some(was) = folder.read::<serde_json::Value>(&resolved)
            && let Some((key, was, now)) = changed(&was, &record, may_grow)
        {
            return Err(ExperimentError::StaleFolder { path: folder.out.display().to_string(), key, was, now });
        }
        if mode != Mode::Merge {
            write_resolved(&folder.out, record)?;
        }
        Ok(folder)
    }

    /// Joins a run another process opened (the explorer's closed loop: it computes and resumes
    /// like the batch run, and leaves the record to it).
    pub fn attach(out: PathBuf, mode: Mode) -> Result<Self, ExperimentError> {
        let folder = RunFolder { out, mode };
        std::fs::create_dir_all(folder.units())?;
        Ok(folder)
    }

    /// The folder as a finished run left it (reading its files, computing nothing).
    pub fn finished(out: PathBuf) -> Self {
        RunFolder { out, mode: Mode::Merge }
    }

    pub fn out(&self) -> &Path {
        &self.out
    }

    /// `out/units/NAME.json`: one cached piece of evaluation.
    pub fn unit(&self, name: &str) -> PathBuf {
        self.units().join(format!("{name}.json"))
    }

    pub fn units(&self) -> PathBuf {
        self.out.join("units")
    }

    /// `out/models/NAME.safetensors`.
    pub fn model(&self, name: &str) -> PathBuf {
        self.out.join("models").join(format!("{name}.safetensors"))
    }

    /// `out/plots/NAME.png`.
    pub fn plot(&self, name: &str) -> PathBuf {
        self.out.join("plots").join(format!("{name}.png"))
    }

    /// A cached unit, or None when there is none (see `read_json`).
    pub fn read<T: serde::de::DeserializeOwned>(&self, path: &Path) -> Option<T> {
        super::read_json(path)
    }

    /// Whether the unit at `path` is still to be computed (never in a merge): absent, or not a `T`.
    pub fn needs<T: serde::de::DeserializeOwned>(&self, path: &Path) -> bool {
        self.mode != Mode::Merge && self.read::<T>(path).is_none()
    }

    /// Loads a unit, or computes and writes it; in a merge a missing unit is an error.
    pub fn cached<T>(&self, path: &Path, compute: impl FnOnce() -> Result<T, ExperimentError>) -> Result<T, ExperimentError>
    where
        T: serde::Serialize + serde::de::DeserializeOwned,
    {
        if let Some(u) = self.read(path) {
            return Ok(u);
        }
        if self.mode == Mode::Merge {
            return Err(ExperimentError::MissingUnit(path.display().to_string()));
        }
        let u = compute()?;
        write_unit(path, &u)?;
        Ok(u)
    }

    /// Appends one timed piece of work to `timings.jsonl` (work loaded from disk is not timed
    /// again), with the number of images the encoder ran on when known.
    pub fn note_time(&self, phase: &str, tag: &str, l: Option<usize>, seconds: f64, encodes: Option<usize>) -> Result<(), ExperimentError> {
        use std::io::Write;
        static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let mut line = serde_json::json!({"phase": phase, "tag": tag, "L": l, "seconds": seconds});
        if let Some(n) = encodes {
            line["encodes"] = serde_json::json!(n);
        }
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(self.out.join("timings.jsonl"))?;
        writeln!(f, "{line}")?;
        Ok(())
    }
}

/// Writes a unit (atomically: a killed run leaves it whole or absent).
pub fn write_unit<T: serde::Serialize>(path: &Path, unit: &T) -> Result<(), ExperimentError> {
    write_atomic(path, &serde_json::to_string(unit)?)?;
    Ok(())
}

/// Seconds per phase summed over `timings.jsonl` (all sessions of a resumed run). Lines that
/// do not parse (a run killed mid-write) are counted (the second value) and warned about.
pub fn timing_totals(out: &Path) -> (serde_json::Map<String, serde_json::Value>, usize) {
    let path = out.join("timings.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => {
            tracing::warn!("cannot read {}: {e}; the summary's timing totals are left out", path.display());
            String::new()
        }
    };
    let mut totals = serde_json::Map::new();
    let mut unreadable = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v = serde_json::from_str::<serde_json::Value>(line).unwrap_or_default();
        match (v["phase"].as_str(), v["seconds"].as_f64()) {
            (Some(phase), Some(s)) => {
                add_to(&mut totals, phase, s);
                if let Some(n) = v["encodes"].as_f64() {
                    add_to(&mut totals, &format!("{phase}:encodes"), n);
                }
            }
            _ => unreadable += 1,
        }
    }
    if unreadable > 0 {
        tracing::warn!("{}: {unreadable} unreadable lines left out of the timing totals", path.display());
    }
    (totals, unreadable)
}

fn add_to(totals: &mut serde_json::Map<String, serde_json::Value>, key: &str, x: f64) {
    let t = totals.entry(key.to_string()).or_insert(serde_json::json!(0.0));
    *t = serde_json::json!(t.as_f64().unwrap_or(0.0) + x);
}

/// Splits the totals into the phases (which sum to the run's work), the training's parts
/// (`train.*`: where its seconds went) and the images the encoder ran on per phase.
pub fn phase_summary(totals: serde_json::Map<String, serde_json::Value>) -> serde_json::Map<String, serde_json::Value> {
    let (mut phases, mut parts, mut encodes) = (serde_json::Map::new(), serde_json::Map::new(), serde_json::Map::new());
    for (k, v) in totals {
        if let Some(phase) = k.strip_suffix(":encodes") {
            encodes.insert(phase.to_string(), v);
        } else if let Some(part) = k.strip_prefix("train.") {
            parts.insert(part.to_string(), v);
        } else {
            phases.insert(k, v);
        }
    }
    [("seconds_per_phase", phases), ("training_seconds_by_part", parts), ("encodes_per_phase", encodes)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), serde_json::Value::Object(v)))
        .collect()
}

/// The first value of `now` (a run's record: its run section under one key, its seeds) that
/// differs from the folder's record `was`, as (dotted key, was, now). The run section's
/// `may_grow` keys are skipped, and so is a key `was` lacks (an option newer than the folder,
/// at the default that reproduces it).
fn changed(was: &serde_json::Value, now: &serde_json::Value, may_grow: &[&str]) -> Option<(String, String, String)> {
    let (serde_json::Value::Object(was), serde_json::Value::Object(now)) = (was, now) else { return None };
    now.iter().find_map(|(section, value)| {
        let old = was.get(section)?;
        let trim = |v: &serde_json::Value| match v {
            serde_json::Value::Object(m) => serde_json::Value::Object(
                m.iter().filter(|(k, _)| !may_grow.contains(&k.as_str())).map(|(k, v)| (k.clone(), v.clone())).collect(),
            ),
            other => other.clone(),
        };
        first_difference(&trim(old), &trim(value), section.clone())
    })
}

/// The first leaf where `now` differs from `was`, keys `was` lacks skipped.
fn first_difference(was: &serde_json::Value, now: &serde_json::Value, at: String) -> Option<(String, String, String)> {
    match (was, now) {
        (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
            b.iter().find_map(|(k, v)| a.get(k).and_then(|old| first_difference(old, v, format!("{at}.{k}"))))
        }
        _ if was == now => None,
        _ => Some((at, was.to_string(), now.to_string())),
    }
}

/// Writes `out/resolved.json`: the run's own record (`fields`: its config under its name, its
/// seeds) with what every run records — the git hash, the counting convention and the host.
fn write_resolved(out: &Path, fields: serde_json::Value) -> Result<(), ExperimentError> {
    let mut resolved = serde_json::json!({"git_hash": crate::GIT_HASH, "counting": super::COUNTING, "host": crate::host::describe()});
    if let (Some(all), serde_json::Value::Object(own)) = (resolved.as_object_mut(), fields) {
        all.extend(own);
    }
    write_atomic(&out.join("resolved.json"), &serde_json::to_string_pretty(&resolved)?)?;
    Ok(())
}

/// The mechanisms of one domain a run evaluates on: `count` from `seed_start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EvaluationSet {
    pub domain: MechanismKind,
    pub seed_start: u64,
    pub count: usize,
}

impl EvaluationSet {
    pub fn mechanisms(&self, config: &Config) -> Vec<Mechanism> {
        (0..self.count as u64).map(|i| Mechanism::from_seed(self.domain, self.seed_start + i, config)).collect()
    }

    /// Their context images, rendered in one pipelined batch.
    pub fn images(&self, renderer: &mut ContextRenderer, config: &Config) -> Result<Vec<RgbImage>, ExperimentError> {
        Ok(renderer.render_context_batch(&self.mechanisms(config))?)
    }
}

/// A run's context renders: the renderer, started on first use (a bevy app: worth starting once
/// per run), and each evaluation set's images, rendered once per process.
#[derive(Default)]
pub struct Renders {
    renderer: Option<ContextRenderer>,
    evaluation: std::collections::HashMap<EvaluationSet, Vec<RgbImage>>,
}

impl Renders {
    pub fn renderer(&mut self, config: &Config) -> Result<&mut ContextRenderer, ExperimentError> {
        if self.renderer.is_none() {
            self.renderer = Some(ContextRenderer::new(config)?);
        }
        Ok(self.renderer.as_mut().expect("just set"))
    }

    /// The context images of `set`, drawn with `config` the first time they are asked for.
    pub fn evaluation_images(&mut self, set: EvaluationSet, config: &Config) -> Result<Vec<RgbImage>, ExperimentError> {
        if let Some(images) = self.evaluation.get(&set) {
            return Ok(images.clone());
        }
        let images = set.images(self.renderer(config)?, config)?;
        self.evaluation.insert(set, images.clone());
        Ok(images)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Timing totals sum each phase over sessions and count, not drop, lines that do not parse.
    #[test]
    fn timing_totals_sum_phases_and_count_unreadable_lines() {
        let dir = std::env::temp_dir().join(format!("articulate-timings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(timing_totals(&dir), (serde_json::Map::new(), 0), "no file yet: nothing, nothing unreadable");
        let lines = "{\"phase\":\"train\",\"seconds\":1.5}\n{\"phase\":\"train\",\"seconds\":2}\n{\"phase\":\"collect\",\"seco\n\n";
        std::fs::write(dir.join("timings.jsonl"), lines).unwrap();
        let (totals, unreadable) = timing_totals(&dir);
        assert_eq!(totals["train"].as_f64(), Some(3.5));
        assert!(!totals.contains_key("collect"));
        assert_eq!(unreadable, 1);
        let parts =
            "{\"phase\":\"train.encoder-forward\",\"seconds\":0.5,\"encodes\":40}\n{\"phase\":\"train\",\"seconds\":1,\"encodes\":48}\n";
        std::fs::write(dir.join("timings.jsonl"), parts).unwrap();
        let summary = phase_summary(timing_totals(&dir).0);
        assert_eq!(summary["seconds_per_phase"], serde_json::json!({"train": 1.0}), "parts are not phases: the phases sum to the run");
        assert_eq!(summary["training_seconds_by_part"], serde_json::json!({"encoder-forward": 0.5}));
        assert_eq!(summary["encodes_per_phase"], serde_json::json!({"train": 48.0, "train.encoder-forward": 40.0}));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A folder resumes under a record that only grows (more L) or names an option the folder
    /// predates; a changed setting is refused with its key, and the folder is left as it was.
    #[test]
    fn a_folder_refuses_a_run_with_another_config() {
        let dir = std::env::temp_dir().join(format!("articulate-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let record = |ls: &[u32], sd: f64, extra: bool| {
            let mut fit = serde_json::json!({"prior_weight_sd": sd});
            if extra {
                fit["floor_follows_weight"] = serde_json::json!(false);
            }
            serde_json::json!({"experiment": {"ls": ls, "n": 50, "config": {"gp": {"fit": fit}}}, "seeds": {"evaluation": 1_000_000}})
        };
        let grows: &[&str] = &["ls"];
        RunFolder::open(dir.clone(), Mode::All, record(&[10], 0.5, false), grows).unwrap();
        RunFolder::open(dir.clone(), Mode::All, record(&[10, 20], 0.5, true), grows).expect("more L and a newer option resume");
        let refused = RunFolder::open(dir.clone(), Mode::All, record(&[10, 20], 1.0, true), grows).unwrap_err();
        match refused {
            ExperimentError::StaleFolder { key, was, now, .. } => {
                assert_eq!((key.as_str(), was.as_str(), now.as_str()), ("experiment.config.gp.fit.prior_weight_sd", "0.5", "1.0"));
            }
            other => panic!("not StaleFolder: {other}"),
        }
        let kept: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("resolved.json")).unwrap()).unwrap();
        assert_eq!(kept["experiment"]["config"]["gp"]["fit"]["prior_weight_sd"], 0.5, "the refused run wrote nothing");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn shards_split_the_jobs_and_bad_ones_are_refused() {
        let shards: Vec<Shard> = ["0/3", "1/3", "2/3"].iter().map(|s| s.parse().unwrap()).collect();
        for k in 0..10 {
            assert_eq!(shards.iter().filter(|s| s.runs(k)).count(), 1, "job {k} runs exactly once");
        }
        for bad in ["3/3", "1", "0/0", "a/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let set = EvaluationSet { domain: MechanismKind::Door, seed_start: 1_000_000, count: 3 };
        let c = Config::default();
        assert_eq!(set.mechanisms(&c)[2], Mechanism::from_seed(MechanismKind::Door, 1_000_002, &c));
    }
}
