//! Experiment files (`experiments/*.yaml`): one per figure or table of the paper. An experiment
//! names a config template, the axes of its grid (each value a set of overrides), the seeds and
//! the budgets of each *scale*, and how its figure is laid out. `trainer sweep FILE [--scale S]`
//! runs it like any sweep (validated up front, finished runs skipped, interrupted ones
//! resumed); with `--results DIR` every finished run is copied to
//! `DIR/<experiment>/<scale>/<run>/` with a `run.json` of its axis values, beside a
//! `figure.json` that `cargo xtask figures` draws from.
//!
//! ```yaml
//! experiment: fig3
//! title: "Fig. 3: SparseDice vs ValueDICE"
//! claim: One sentence, the paper's.
//! config: configs/{env}-{method}.yaml     # {axis} = that axis's value name
//! expert_return: {Hopper: 3722.0}          # by env (the config's `env`), for the figures
//! set: {num_trajectories: 10}              # every run
//! axes:                                    # the grid: the product, in this order, × seeds
//!   env: [hopper, halfcheetah]             # a list: values without overrides
//!   method:
//!     valuedice: {}
//!     recommended: {config: "configs/{env}.yaml"}  # its own template; the rest overrides
//!   sampler:
//!     p20: {sampler.t: 20}
//!     p100: {sampler.t: 100}
//! labels: {p20: "Periodic(20)"}
//! figure: {x: env_step, cols: env, rows: sampler, series: method}
//! scales:
//!   reduced:                               # the default scale
//!     seeds: [0, 1, 2]
//!     set: {learner.hidden: 64}
//!     axes: {env: [hopper]}                # a subset of an axis, or per-value overrides
//!     exclude: [{env: hopper, method: recommended}]  # combinations left out (all must match)
//!   paper: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}
//! ```
//! Overrides apply in the order experiment `set`, scale `set`, axis values (in axis order),
//! then the scale's per-value overrides. `exclude` may also stand at the top level (every
//! scale); a left-out combination is an empty cell of the figure. `reuse: [fig3]` (fig3.yaml
//! beside this file) lets the stored runs of that experiment at the same scale stand in for
//! this one's runs of the same resolved config: with `--results`, such a run is not trained
//! but copied into this experiment's store under its own name, its `run.json` naming the
//! source (`reused_from: fig3/reduced/<run>`).

use crate::config::Config;
use crate::error::{Result, TrainError};
use crate::rundir::RunDir;
use serde::Deserialize;
use serde_json::{Value, json};
use serde_norway::{Mapping, Value as Yaml};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The scale a sweep of an experiment runs when `--scale` is not given.
pub const DEFAULT_SCALE: &str = "reduced";

/// The files of a finished run that the results store keeps (no checkpoints, buffers or
/// policies: kilobytes per run).
pub const RESULT_FILES: [&str; 5] = [
    "metrics.csv",
    "losses.csv",
    "config.yaml",
    "meta.json",
    "status.json",
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    experiment: String,
    title: String,
    claim: String,
    config: String,
    #[serde(default)]
    expert_return: BTreeMap<String, f64>,
    #[serde(default)]
    set: Mapping,
    axes: Mapping,
    #[serde(default)]
    labels: BTreeMap<String, String>,
    figure: FigureFile,
    scales: Mapping,
    #[serde(default)]
    exclude: Vec<Mapping>,
    #[serde(default)]
    reuse: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FigureFile {
    #[serde(default = "default_x")]
    x: String,
    #[serde(default)]
    rows: Option<String>,
    #[serde(default)]
    cols: Option<String>,
    series: String,
}

fn default_x() -> String {
    "env_step".into()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaleFile {
    seeds: Vec<u64>,
    #[serde(default)]
    set: Mapping,
    #[serde(default)]
    axes: Mapping,
    #[serde(default)]
    exclude: Vec<Mapping>,
}

/// One axis of the grid: its name and its values in order, each with its overrides.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub name: String,
    pub values: Vec<(String, Vec<String>)>,
}

/// An experiment at one scale, validated: what `trainer sweep` runs.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The experiment file.
    pub path: PathBuf,
    pub name: String,
    pub scale: String,
    pub title: String,
    pub claim: String,
    /// The config path template (`{axis}` placeholders).
    pub config: String,
    pub expert_return: BTreeMap<String, f64>,
    /// `KEY=VALUE` overrides of every run (experiment's, then the scale's).
    pub sets: Vec<String>,
    /// The axes restricted to the scale, with the scale's per-value overrides appended.
    pub axes: Vec<Axis>,
    /// `(axis, value, template)`: the values whose runs take another config template.
    pub value_configs: Vec<(String, String, String)>,
    /// Combinations left out (the file's `exclude`, then the scale's): each a set of
    /// `(axis, value)` that a combination must all match to be left out.
    pub exclude: Vec<Vec<(String, String)>>,
    pub labels: BTreeMap<String, String>,
    pub seeds: Vec<u64>,
    pub x: String,
    pub rows: Option<String>,
    pub cols: Option<String>,
    pub series: String,
    /// Every scale the file defines, in file order.
    pub scales: Vec<String>,
    /// Experiments whose stored runs (same scale) stand in for this one's runs of the same
    /// config (`reuse:`), so a run two figures share is trained once.
    pub reuse: Vec<String>,
}

/// One run's place in its experiment (`run.json` in the results store).
#[derive(Clone, Debug, PartialEq)]
pub struct RunLabels {
    pub experiment: String,
    pub scale: String,
    /// `(axis, value)` in axis order.
    pub axes: Vec<(String, String)>,
    pub seed: u64,
    pub expert_return: Option<f64>,
    /// `<experiment>/<scale>/<run>` of the stored run this one is a copy of (`reuse:`).
    pub reused_from: Option<String>,
}

impl RunLabels {
    pub fn to_json(&self) -> Value {
        let axes: serde_json::Map<String, Value> = self
            .axes
            .iter()
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect();
        let mut v = json!({
            "experiment": self.experiment,
            "scale": self.scale,
            "axes": axes,
            "seed": self.seed,
            "expert_return": self.expert_return,
        });
        if let Some(from) = &self.reused_from {
            v["reused_from"] = json!(from);
        }
        v
    }
}

/// Whether the YAML file at `path` is an experiment file (its top level has `experiment:`),
/// not a training config.
pub fn is_experiment_file(path: &Path) -> Result<bool> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    let root: Yaml = serde_norway::from_str(&text).map_err(|e| TrainError::Config {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(root
        .as_mapping()
        .is_some_and(|m| m.contains_key(Yaml::String("experiment".into()))))
}

fn safe_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        && !s.starts_with('.')
}

/// `KEY=VALUE` strings of a mapping of overrides (values as one-line JSON, which is YAML).
fn overrides(map: &Mapping, bad: &dyn Fn(String) -> TrainError, at: &str) -> Result<Vec<String>> {
    let mut out = Vec::with_capacity(map.len());
    for (k, v) in map {
        let Some(key) = k.as_str() else {
            return Err(bad(format!(
                "{at}: override keys must be strings, got {k:?}"
            )));
        };
        let value = serde_json::to_string(v).map_err(|e| bad(format!("{at}: `{key}`: {e}")))?;
        out.push(format!("{key}={value}"));
    }
    Ok(out)
}

/// An axis's values: a list of names, or a mapping of names to override mappings. A value's
/// `config:` (another config template for its runs) goes to `configs` as `(value, template)`
/// where that is given, and is refused where it is not (a scale's per-value overrides).
fn axis_values(
    v: &Yaml,
    bad: &dyn Fn(String) -> TrainError,
    at: &str,
    mut configs: Option<&mut Vec<(String, String)>>,
) -> Result<Vec<(String, Vec<String>)>> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    let mut push = |name: &Yaml, sets: Vec<String>| -> Result<()> {
        let name = match name {
            Yaml::String(s) => s.clone(),
            Yaml::Number(n) => n.to_string(),
            other => {
                return Err(bad(format!(
                    "{at}: a value name must be a string, got {other:?}"
                )));
            }
        };
        if !safe_name(&name) {
            return Err(bad(format!(
                "{at}: value name `{name}` must be letters, digits, `-`, `_` or `.` (it names run directories)"
            )));
        }
        if out.iter().any(|(n, _)| *n == name) {
            return Err(bad(format!("{at}: value `{name}` appears twice")));
        }
        out.push((name, sets));
        Ok(())
    };
    match v {
        Yaml::Sequence(names) => {
            for n in names {
                push(n, Vec::new())?;
            }
        }
        Yaml::Mapping(m) => {
            for (n, sets) in m {
                let sets = match sets {
                    Yaml::Null => Vec::new(),
                    Yaml::Mapping(s) => {
                        let here = format!("{at}.{}", yaml_key(n));
                        let mut s = s.clone();
                        if let Some(t) = s.remove("config") {
                            let (Some(configs), Yaml::String(t)) = (configs.as_deref_mut(), t)
                            else {
                                return Err(bad(format!(
                                    "{here}.config: a value's config template is a string, \
                                     given in the file's `axes` (not a scale's)"
                                )));
                            };
                            configs.push((yaml_key(n), t));
                        }
                        overrides(&s, bad, &here)?
                    }
                    other => {
                        return Err(bad(format!(
                            "{at}.{}: expected a mapping of overrides, got {other:?}",
                            yaml_key(n)
                        )));
                    }
                };
                push(n, sets)?;
            }
        }
        other => {
            return Err(bad(format!(
                "{at}: expected a list of value names or a mapping of value → overrides, got {other:?}"
            )));
        }
    }
    if out.is_empty() {
        return Err(bad(format!("{at}: no values (an empty grid runs nothing)")));
    }
    Ok(out)
}

fn yaml_key(k: &Yaml) -> String {
    match k {
        Yaml::String(s) => s.clone(),
        other => format!("{other:?}"),
    }
}

impl Experiment {
    /// Reads and validates the experiment file at `path` at `scale` (default: `reduced`).
    /// Does not resolve the runs' configs; [`Experiment::runs`] does.
    pub fn load(path: &Path, scale: Option<&str>) -> Result<Experiment> {
        let origin = path.display().to_string();
        let bad = |message: String| TrainError::Config {
            path: origin.clone(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        let f: File = serde_norway::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if !safe_name(&f.experiment) {
            return Err(bad(format!(
                "`experiment: {}`: must be letters, digits, `-`, `_` or `.` (it names results/<experiment>)",
                f.experiment
            )));
        }
        let mut axes = Vec::new();
        let mut value_configs = Vec::new();
        for (k, v) in &f.axes {
            let name = yaml_key(k);
            if !safe_name(&name) {
                return Err(bad(format!("axis `{name}`: not a valid name")));
            }
            let mut configs = Vec::new();
            axes.push(Axis {
                values: axis_values(v, &bad, &format!("axes.{name}"), Some(&mut configs))?,
                name: name.clone(),
            });
            value_configs.extend(configs.into_iter().map(|(v, t)| (name.clone(), v, t)));
        }
        if axes.is_empty() {
            return Err(bad("`axes` is empty: an empty grid runs nothing".into()));
        }
        let axis_names: Vec<String> = axes.iter().map(|a| a.name.clone()).collect();
        // The config templates name only axes.
        let templates = std::iter::once(("config".to_string(), &f.config)).chain(
            value_configs
                .iter()
                .map(|(a, v, t)| (format!("axes.{a}.{v}.config"), t)),
        );
        for (at, template) in templates {
            let mut rest = template.as_str();
            while let Some(i) = rest.find('{') {
                let Some(j) = rest[i..].find('}') else {
                    return Err(bad(format!("`{at}: {template}`: unclosed `{{`")));
                };
                let name = &rest[i + 1..i + j];
                if !axis_names.iter().any(|a| a == name) {
                    return Err(bad(format!(
                        "`{at}: {template}`: `{{{name}}}` is not an axis (axes: {})",
                        axis_names.join(", ")
                    )));
                }
                rest = &rest[i + j + 1..];
            }
        }
        // The figure's layout names distinct axes.
        let fig = &f.figure;
        let mut used = BTreeSet::new();
        for (what, a) in [
            ("series", Some(&fig.series)),
            ("rows", fig.rows.as_ref()),
            ("cols", fig.cols.as_ref()),
        ] {
            let Some(a) = a else { continue };
            if !axis_names.contains(a) {
                return Err(bad(format!(
                    "`figure.{what}: {a}` is not an axis (axes: {})",
                    axis_names.join(", ")
                )));
            }
            if !used.insert(a.clone()) {
                return Err(bad(format!("`figure`: axis `{a}` is used twice")));
            }
        }
        if !["env_step", "update"].contains(&fig.x.as_str()) {
            return Err(bad(format!(
                "`figure.x: {}`: expected env_step or update",
                fig.x
            )));
        }
        for k in f.labels.keys() {
            let known = axes
                .iter()
                .any(|a| a.name == *k || a.values.iter().any(|(v, _)| v == k));
            if !known {
                return Err(bad(format!("`labels.{k}`: not an axis or a value of one")));
            }
        }
        for (env, r) in &f.expert_return {
            if !r.is_finite() {
                return Err(bad(format!("`expert_return.{env}`: must be finite")));
            }
        }
        let scales: Vec<String> = f.scales.keys().map(yaml_key).collect();
        let scale = scale.unwrap_or(DEFAULT_SCALE);
        let Some(sv) = f.scales.get(Yaml::String(scale.to_string())) else {
            return Err(bad(format!(
                "no scale `{scale}` (scales: {})",
                scales.join(", ")
            )));
        };
        if !safe_name(scale) {
            return Err(bad(format!("scale `{scale}`: not a valid name")));
        }
        let s: ScaleFile = serde_norway::from_value(sv.clone())
            .map_err(|e| bad(format!("scales.{scale}: {e}")))?;
        if s.seeds.is_empty() {
            return Err(bad(format!("scales.{scale}.seeds: empty")));
        }
        let mut seen = BTreeSet::new();
        if let Some(d) = s.seeds.iter().find(|x| !seen.insert(**x)) {
            return Err(bad(format!("scales.{scale}.seeds: seed {d} appears twice")));
        }
        // The scale's subset of each axis (its order), with its per-value overrides.
        for (k, v) in &s.axes {
            let name = yaml_key(k);
            let at = format!("scales.{scale}.axes.{name}");
            let Some(axis) = axes.iter_mut().find(|a| a.name == name) else {
                return Err(bad(format!(
                    "{at}: not an axis (axes: {})",
                    axis_names.join(", ")
                )));
            };
            let pick = axis_values(v, &bad, &at, None)?;
            let mut values = Vec::with_capacity(pick.len());
            for (value, extra) in pick {
                let Some((_, sets)) = axis.values.iter().find(|(n, _)| *n == value) else {
                    let known: Vec<&str> = axis.values.iter().map(|(n, _)| n.as_str()).collect();
                    return Err(bad(format!(
                        "{at}: `{value}` is not a value of axis `{name}` ({})",
                        known.join(", ")
                    )));
                };
                values.push((value, sets.iter().cloned().chain(extra).collect()));
            }
            axis.values = values;
        }
        // Left-out combinations: each names values of the scale's axes.
        let mut exclude = Vec::new();
        for (at, list) in [
            ("exclude".to_string(), &f.exclude),
            (format!("scales.{scale}.exclude"), &s.exclude),
        ] {
            for (i, m) in list.iter().enumerate() {
                let at = format!("{at}[{i}]");
                if m.is_empty() {
                    return Err(bad(format!("{at}: empty (it would leave out every run)")));
                }
                let mut pairs = Vec::with_capacity(m.len());
                for (k, v) in m {
                    let (name, value) = (yaml_key(k), yaml_key(v));
                    let Some(axis) = axes.iter().find(|a| a.name == name) else {
                        return Err(bad(format!(
                            "{at}: `{name}` is not an axis (axes: {})",
                            axis_names.join(", ")
                        )));
                    };
                    if !axis.values.iter().any(|(n, _)| *n == value) {
                        let known: Vec<&str> =
                            axis.values.iter().map(|(n, _)| n.as_str()).collect();
                        return Err(bad(format!(
                            "{at}: `{value}` is not a value of axis `{name}` at scale `{scale}` ({})",
                            known.join(", ")
                        )));
                    }
                    pairs.push((name, value));
                }
                exclude.push(pairs);
            }
        }
        // Axes the figure does not lay out must hold one value, or the figure cannot show them.
        for a in &axes {
            if !used.contains(&a.name) && a.values.len() != 1 {
                return Err(bad(format!(
                    "axis `{}` has {} values at scale `{scale}` but is not the figure's series, rows or cols",
                    a.name,
                    a.values.len()
                )));
            }
        }
        let mut seen = BTreeSet::new();
        for r in &f.reuse {
            if !safe_name(r) || *r == f.experiment || !seen.insert(r.as_str()) {
                return Err(bad(format!(
                    "`reuse: {r}`: must name another experiment, once (results/<experiment>)"
                )));
            }
            // A typo would silently train every run again: the file must be beside this one.
            let sibling = path.with_file_name(format!("{r}.yaml"));
            if !sibling.is_file() {
                return Err(bad(format!(
                    "`reuse: {r}`: no experiment file {} beside this one",
                    sibling.display()
                )));
            }
        }
        let mut sets = overrides(&f.set, &bad, "set")?;
        sets.extend(overrides(&s.set, &bad, &format!("scales.{scale}.set"))?);
        let exp = Experiment {
            path: path.to_path_buf(),
            name: f.experiment,
            scale: scale.to_string(),
            title: f.title,
            claim: f.claim,
            config: f.config,
            expert_return: f.expert_return,
            sets,
            axes,
            value_configs,
            exclude,
            labels: f.labels,
            seeds: s.seeds,
            x: fig.x.clone(),
            rows: fig.rows.clone(),
            cols: fig.cols.clone(),
            series: fig.series.clone(),
            scales,
            reuse: f.reuse,
        };
        if exp.is_empty() {
            return Err(bad(format!(
                "`exclude` leaves out every combination at scale `{scale}`: an empty grid runs nothing"
            )));
        }
        Ok(exp)
    }

    /// The grid's combinations in order: per combination, `(axis, value, overrides)`.
    fn combinations(&self) -> Vec<Vec<(&str, &str, &[String])>> {
        let mut combos: Vec<Vec<(&str, &str, &[String])>> = vec![vec![]];
        for a in &self.axes {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    a.values.iter().map(move |(v, sets)| {
                        let mut c = c.clone();
                        c.push((a.name.as_str(), v.as_str(), sets.as_slice()));
                        c
                    })
                })
                .collect();
        }
        combos.retain(|c| {
            !self.exclude.iter().any(|ex| {
                ex.iter()
                    .all(|(a, v)| c.iter().any(|(ca, cv, _)| ca == a && cv == v))
            })
        });
        combos
    }

    /// Number of runs (combinations left after `exclude`, × seeds).
    pub fn len(&self) -> usize {
        self.combinations().len() * self.seeds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every run: `(config file, overrides, seed, run name, labels)`, each config resolved and
    /// validated (a bad key or value fails here, naming the run).
    pub fn runs(&self) -> Result<Vec<PlannedRun>> {
        let mut out = Vec::with_capacity(self.len());
        for combo in self.combinations() {
            let mut templates = self
                .value_configs
                .iter()
                .filter(|(a, v, _)| combo.iter().any(|(ca, cv, _)| ca == a && cv == v));
            let mut config = match (templates.next(), templates.next()) {
                (Some((_, _, t)), None) => t.clone(),
                (None, _) => self.config.clone(),
                (Some((a1, v1, _)), Some((a2, v2, _))) => {
                    return Err(TrainError::Config {
                        path: self.path.display().to_string(),
                        message: format!(
                            "`{a1}: {v1}` and `{a2}: {v2}` both give a config template; \
                             exclude their combination or keep one"
                        ),
                    });
                }
            };
            for (axis, value, _) in &combo {
                config = config.replace(&format!("{{{axis}}}"), value);
            }
            let config = PathBuf::from(config);
            let sets: Vec<String> = self
                .sets
                .iter()
                .cloned()
                .chain(combo.iter().flat_map(|(_, _, s)| s.iter().cloned()))
                .collect();
            let stem: Vec<&str> = combo.iter().map(|(_, v, _)| *v).collect();
            let name = stem.join("-");
            let base =
                Config::load_with_overrides(&config, &sets).map_err(|e| TrainError::Config {
                    path: self.path.display().to_string(),
                    message: format!("run `{name}` ({}): {e}", config.display()),
                })?;
            for &seed in &self.seeds {
                let mut cfg = base.clone();
                cfg.seed = seed;
                cfg.validate()?;
                out.push(PlannedRun {
                    config: config.clone(),
                    sets: sets.clone(),
                    name: format!("{name}-s{seed}"),
                    labels: RunLabels {
                        experiment: self.name.clone(),
                        scale: self.scale.clone(),
                        axes: combo
                            .iter()
                            .map(|(a, v, _)| (a.to_string(), v.to_string()))
                            .collect(),
                        seed,
                        expert_return: self.expert_return.get(demos::base_name(&cfg.env)).copied(),
                        reused_from: None,
                    },
                    cfg,
                });
            }
        }
        Ok(out)
    }

    /// Where its runs live under `out_dir`: `<out_dir>/<experiment>/<scale>`.
    pub fn dir(&self, out_dir: &Path) -> PathBuf {
        out_dir.join(&self.name).join(&self.scale)
    }

    /// `figure.json`: the layout `cargo xtask figures` draws.
    pub fn figure_json(&self) -> Value {
        let axes: serde_json::Map<String, Value> = self
            .axes
            .iter()
            .map(|a| {
                let names: Vec<&str> = a.values.iter().map(|(n, _)| n.as_str()).collect();
                (a.name.clone(), json!(names))
            })
            .collect();
        json!({
            "experiment": self.name,
            "scale": self.scale,
            "title": self.title,
            "claim": self.claim,
            "x": self.x,
            "rows": self.rows,
            "cols": self.cols,
            "series": self.series,
            "axes": axes,
            "labels": self.labels,
        })
    }
}

/// One run of an experiment before it becomes a sweep job.
#[derive(Clone, Debug)]
pub struct PlannedRun {
    pub config: PathBuf,
    pub sets: Vec<String>,
    pub name: String,
    pub labels: RunLabels,
    pub cfg: Config,
}

/// How a stored or run config stands against the experiment's `cfg`: `None` when it is the
/// same run (the keys that do not change training aside), else what differs.
fn difference(yaml_path: &Path, cfg: &Config) -> Result<Option<String>> {
    run_difference(&read_config(yaml_path)?, cfg)
}

fn read_config(yaml_path: &Path) -> Result<Config> {
    let text = std::fs::read_to_string(yaml_path).map_err(|e| TrainError::io(yaml_path, e))?;
    Config::from_yaml(&text, &yaml_path.display().to_string())
}

/// [`difference`] of a parsed config: what training reads, then the budget.
fn run_difference(saved: &Config, cfg: &Config) -> Result<Option<String>> {
    if let Some(diff) = crate::rundir::configs_differ(saved, cfg)? {
        return Ok(Some(diff));
    }
    Ok((saved.max_env_steps != cfg.max_env_steps).then(|| {
        format!(
            "`max_env_steps`: {} against the experiment's {}",
            saved.max_env_steps, cfg.max_env_steps
        )
    }))
}

/// The env step of the run in `dir` when its `status.json` says it is complete.
fn complete_step(dir: &Path) -> Result<Option<u64>> {
    let status = RunDir {
        path: dir.to_path_buf(),
    }
    .read_json("status.json")?;
    Ok(status.and_then(|s| {
        (s["state"].as_str() == Some("complete"))
            .then(|| s["env_step"].as_u64())
            .flatten()
    }))
}

/// Checks the run stored under `dest` against `cfg`: `Ok(true)` when it is the same config,
/// `Ok(false)` when nothing is stored or the stored run is a shorter one that this run extends,
/// an error when it is another config under the same name.
fn check_stored(dest: &Path, cfg: &Config) -> Result<bool> {
    let stored = dest.join("config.yaml");
    if !stored.is_file() {
        return Ok(false);
    }
    let Some(diff) = difference(&stored, cfg)? else {
        return Ok(true);
    };
    let saved = read_config(&stored)?;
    let shorter = saved.max_env_steps < cfg.max_env_steps
        && crate::rundir::configs_differ(&saved, cfg)?.is_none();
    if shorter {
        return Ok(false);
    }
    Err(TrainError::RunDir {
        path: dest.to_path_buf(),
        message: format!(
            "holds a run of a different config under the same name ({diff}); \
             rename the experiment or its values, or remove the stored run"
        ),
    })
}

/// The env step of run `name` in the results store, when the store holds it finished with
/// the experiment's config `cfg` (a fresh checkout then has nothing to rerun); `None` when it
/// is not stored, not finished, or a shorter run that `cfg` extends. A stored run of another
/// config under the same name is an error, before anything runs.
pub fn stored_run(
    exp: &Experiment,
    results: &Path,
    name: &str,
    cfg: &Config,
) -> Result<Option<u64>> {
    let dest = exp.dir(results).join(name);
    if !check_stored(&dest, cfg)? {
        return Ok(None);
    }
    Ok(complete_step(&dest)?.filter(|&t| t >= cfg.max_env_steps))
}

/// A finished run in the store of an experiment that another one `reuse`s.
#[derive(Clone, Debug)]
pub struct StoredRun {
    pub dir: PathBuf,
    /// `<experiment>/<scale>/<run>`: what `run.json`'s `reused_from` records.
    pub id: String,
    cfg: Config,
    env_step: u64,
}

/// The finished runs of the experiments `exp` reuses, at its scale, in `results` (sorted by
/// experiment, then run name). A run whose files cannot be read is an error naming it.
pub fn reusable_runs(exp: &Experiment, results: &Path) -> Result<Vec<StoredRun>> {
    let mut out = Vec::new();
    for other in &exp.reuse {
        let Ok(entries) = std::fs::read_dir(results.join(other).join(&exp.scale)) else {
            continue;
        };
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("config.yaml").is_file())
            .collect();
        dirs.sort();
        for dir in dirs {
            let Some(env_step) = complete_step(&dir)? else {
                continue;
            };
            let name = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            out.push(StoredRun {
                id: format!("{other}/{}/{name}", exp.scale),
                cfg: read_config(&dir.join("config.yaml"))?,
                env_step,
                dir,
            });
        }
    }
    Ok(out)
}

/// The first of `runs` that is the run `cfg` trains (the same rule as the store's own check),
/// finished.
pub fn find_reusable<'a>(runs: &'a [StoredRun], cfg: &Config) -> Result<Option<&'a StoredRun>> {
    for r in runs {
        if r.env_step >= cfg.max_env_steps && run_difference(&r.cfg, cfg)?.is_none() {
            return Ok(Some(r));
        }
    }
    Ok(None)
}

/// Copies a finished run (`run_dir`, config `cfg`) into the results store at
/// `<results>/<experiment>/<scale>/<run name>/` with its `run.json`, and writes the
/// experiment's `figure.json` beside it. Refuses to overwrite a stored run of a different
/// config under the same name. Returns whether anything changed.
pub fn publish(
    exp: &Experiment,
    results: &Path,
    run_dir: &Path,
    cfg: &Config,
    labels: &RunLabels,
) -> Result<bool> {
    let name = run_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    publish_as(exp, results, run_dir, &name, cfg, labels)
}

/// [`publish`] under the run name `name` (a reused run keeps its own directory's name).
pub fn publish_as(
    exp: &Experiment,
    results: &Path,
    run_dir: &Path,
    name: &str,
    cfg: &Config,
    labels: &RunLabels,
) -> Result<bool> {
    let dest = exp.dir(results).join(name);
    // The run directory must hold this experiment's run, and the store a run of the same
    // config (or a shorter one that this run extends).
    if let Some(diff) = difference(&run_dir.join("config.yaml"), cfg)? {
        return Err(TrainError::RunDir {
            path: run_dir.to_path_buf(),
            message: format!("is not the experiment's run ({diff})"),
        });
    }
    check_stored(&dest, cfg)?;
    let mut changed = false;
    let mut put = |file: &str, bytes: &[u8]| -> Result<()> {
        let path = dest.join(file);
        if std::fs::read(&path).ok().as_deref() != Some(bytes) {
            std::fs::create_dir_all(&dest).map_err(|e| TrainError::io(&dest, e))?;
            crate::atomic::write(&path, bytes)?;
            changed = true;
        }
        Ok(())
    };
    for file in RESULT_FILES {
        let src = run_dir.join(file);
        let bytes = std::fs::read(&src).map_err(|e| TrainError::io(&src, e))?;
        put(file, &bytes)?;
    }
    let run_json = serde_json::to_vec_pretty(&labels.to_json()).unwrap_or_default();
    put("run.json", &run_json)?;
    let dir = RunDir {
        path: exp.dir(results),
    };
    dir.write_json("figure.json", &exp.figure_json())?;
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const BASE: &str = "env: Hopper\nalgo: bc\nout_dir: out\nmax_env_steps: 500\nsampler: {kind: periodic, t: 20}\n";

    /// An experiment over `<root>/cfgs/base-bc.yaml`.
    fn experiment(root: &Path, extra: &str) -> String {
        std::fs::create_dir_all(root.join("cfgs")).unwrap();
        write(&root.join("cfgs"), "base-bc.yaml", BASE);
        format!(
            "experiment: t1\ntitle: T\nclaim: C\nconfig: '{}/{{dir}}/base-{{method}}.yaml'\n\
             expert_return: {{Hopper: 3722.0}}\n\
             axes:\n  dir: [cfgs]\n  method: [bc]\n  sampler:\n    p5: {{sampler: {{kind: periodic, t: 5}}}}\n    p7: {{sampler.t: 7}}\n\
             figure: {{series: sampler, cols: method}}\n{extra}",
            root.display()
        )
    }

    #[test]
    fn runs_are_the_product_with_seeds_innermost_and_scale_overrides_last() {
        let tmp = tempfile::tempdir().unwrap();
        let text = experiment(
            tmp.path(),
            "scales:\n  reduced:\n    seeds: [3, 1]\n    set: {batch_size: 32}\n    axes: {sampler: {p7: {sampler.offset: 2}, p5: {}}}\n  paper: {seeds: [0]}\n",
        );
        let path = write(tmp.path(), "t1.yaml", &text);
        assert!(is_experiment_file(&path).unwrap());
        assert!(!is_experiment_file(&tmp.path().join("cfgs/base-bc.yaml")).unwrap());
        let exp = Experiment::load(&path, None).unwrap();
        let runs = exp.runs().unwrap();
        assert_eq!(exp.scale, "reduced");
        assert_eq!(exp.scales, ["reduced", "paper"]);
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "cfgs-bc-p7-s3",
                "cfgs-bc-p7-s1",
                "cfgs-bc-p5-s3",
                "cfgs-bc-p5-s1"
            ]
        );
        let r = &runs[0];
        assert_eq!(r.config, tmp.path().join("cfgs/base-bc.yaml"));
        assert_eq!(r.cfg.batch_size, 32);
        assert_eq!(r.cfg.seed, 3);
        assert_eq!(r.sets, ["batch_size=32", "sampler.t=7", "sampler.offset=2"]);
        assert_eq!(r.labels.expert_return, Some(3722.0));
        assert_eq!(
            r.labels.axes,
            [
                ("dir".to_string(), "cfgs".to_string()),
                ("method".into(), "bc".into()),
                ("sampler".into(), "p7".into())
            ]
        );
        let fig = exp.figure_json();
        assert_eq!(fig["axes"]["sampler"], json!(["p7", "p5"]));
        assert_eq!(fig["rows"], Value::Null);
        assert_eq!(fig["x"], "env_step");
    }

    #[test]
    fn bad_experiment_files_name_what_is_wrong() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let experiment = |extra: &str| experiment(root, extra);
        let seeds = "scales:\n  reduced: {seeds: [0]}\n";
        let cases: Vec<(String, &str)> = vec![
            (experiment(&format!("{seeds}colour: red\n")), "colour"),
            (
                experiment("scales:\n  paper: {seeds: [0]}\n"),
                "no scale `reduced`",
            ),
            (
                experiment("scales:\n  reduced: {seeds: []}\n"),
                "seeds: empty",
            ),
            (
                experiment("scales:\n  reduced: {seeds: [1, 1]}\n"),
                "appears twice",
            ),
            (
                experiment("scales:\n  reduced: {seeds: [0], axes: {sampler: [p9]}}\n"),
                "`p9` is not a value of axis `sampler`",
            ),
            (
                experiment("scales:\n  reduced: {seeds: [0], axes: {sampler: []}}\n"),
                "empty grid",
            ),
            (
                experiment("scales:\n  reduced: {seeds: [0], axes: {env: [a]}}\n"),
                "scales.reduced.axes.env: not an axis",
            ),
            (
                experiment(seeds).replace("dir: [cfgs]", "dir: [cfgs, other]"),
                "axis `dir` has 2 values",
            ),
            (
                experiment(seeds).replace("method: [bc]", "method: []"),
                "axes.method: no values",
            ),
            (
                experiment(seeds).replace("cols: method", "cols: seed"),
                "`figure.cols: seed` is not an axis",
            ),
            (
                experiment(seeds).replace("{method}.yaml", "{algo}.yaml"),
                "`{algo}` is not an axis",
            ),
            (
                experiment(&format!("{seeds}labels: {{p6: x}}\n")),
                "`labels.p6`",
            ),
            (
                experiment(seeds).replace("p5: {", "'a/b': {"),
                "value name `a/b`",
            ),
            (
                experiment(&format!("{seeds}exclude: [{{sampler: p9}}]\n")),
                "exclude[0]: `p9` is not a value of axis `sampler`",
            ),
            (
                experiment(&format!("{seeds}exclude: [{{colour: p5}}]\n")),
                "exclude[0]: `colour` is not an axis",
            ),
            (
                experiment(&format!("{seeds}exclude: [{{}}]\n")),
                "exclude[0]: empty",
            ),
            (
                experiment("scales:\n  reduced: {seeds: [0], exclude: [{method: bc}]}\n"),
                "leaves out every combination",
            ),
            (
                experiment(seeds).replace("p7: {sampler.t: 7}", "p7: {config: '{colour}.yaml'}"),
                "`axes.sampler.p7.config: {colour}.yaml`: `{colour}` is not an axis",
            ),
            (
                experiment(
                    "scales:\n  reduced: {seeds: [0], axes: {sampler: {p7: {config: x.yaml}}}}\n",
                ),
                "scales.reduced.axes.sampler.p7.config",
            ),
        ];
        for (text, want) in cases {
            let path = write(tmp.path(), "bad.yaml", &text);
            let e = Experiment::load(&path, None).unwrap_err().to_string();
            assert!(e.contains(want), "want `{want}` in: {e}\n{text}");
            assert!(e.contains("bad.yaml"), "{e}");
        }
    }

    #[test]
    fn exclude_leaves_out_combinations_and_a_value_can_take_its_own_config() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        std::fs::create_dir_all(root.join("other")).unwrap();
        write(
            &root.join("other"),
            "base-bc.yaml",
            &BASE.replace("t: 20", "t: 3"),
        );
        let text = experiment(
            root,
            "scales:\n  reduced: {seeds: [0, 1], exclude: [{sampler: p7}]}\n",
        )
        .replace(
            "sampler:\n    p5:",
            &format!(
                "sampler:\n    p3: {{config: '{}/other/base-{{method}}.yaml'}}\n    p5:",
                root.display()
            ),
        );
        let path = write(root, "t1.yaml", &text);
        let exp = Experiment::load(&path, None).unwrap();
        let runs = exp.runs().unwrap();
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "cfgs-bc-p3-s0",
                "cfgs-bc-p3-s1",
                "cfgs-bc-p5-s0",
                "cfgs-bc-p5-s1"
            ]
        );
        assert_eq!(exp.len(), 4);
        // p3's runs train the other config (its sampler.t is 3), p5's the template's.
        assert_eq!(runs[0].config, root.join("other/base-bc.yaml"));
        assert!(matches!(
            runs[0].cfg.sampler,
            demos::Sampler::Periodic { t: 3, .. }
        ));
        assert!(matches!(
            runs[2].cfg.sampler,
            demos::Sampler::Periodic { t: 5, .. }
        ));
        assert!(runs[2].config.ends_with("cfgs/base-bc.yaml"));
        // The figure still lays out every value of the axis (a left-out cell is empty).
        assert_eq!(
            exp.figure_json()["axes"]["sampler"],
            json!(["p3", "p5", "p7"])
        );
        // An exclusion must match every pair it names.
        let text = text.replace(
            "exclude: [{sampler: p7}]",
            "exclude: [{sampler: p7, method: bc}, {sampler: p5, dir: cfgs}]",
        );
        let exp = Experiment::load(&write(root, "t1.yaml", &text), None).unwrap();
        assert_eq!(exp.len(), 2);
    }

    #[test]
    fn a_run_with_a_bad_override_is_refused_before_anything_runs() {
        let tmp = tempfile::tempdir().unwrap();
        let text = experiment(
            tmp.path(),
            "scales:\n  reduced: {seeds: [0], set: {batch_size: 0}}\n",
        );
        let path = write(tmp.path(), "t1.yaml", &text);
        let r = Experiment::load(&path, None).and_then(|e| e.runs());
        let e = r.unwrap_err().to_string();
        assert!(e.contains("batch_size"), "{e}");
    }
}
