//! What a grid is: the ablations ([`What`]) with their arms, the grid file
//! ([`AblationConfig`]), the built-in grids, and the plan of runs it resolves to.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::envs::mujoco::Task;
use crate::envs::noise::MAX_LEVEL;
use crate::envs::vehicle::RefPath;
use crate::envs::{EnvConfig, EnvKind, LevelArg, NoiseKind};
use crate::kind::Kind;
use crate::rundir::CONFIG_FILE;
use crate::scenario::Scenario;
use crate::{Error, Result};

pub use super::arms::{Applies, Arm};
use super::arms::{PAPER_NETS, smoothing_arms, tasks_x_nets};

/// What is ablated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum What {
    /// Paper §4.4, Fig. 3: both regularisers, λ1 = 0, λ2 = 0, both removed.
    Regularisers,
    /// Paper Table 4: spectral normalisation of the output layer on and off.
    SpectralNorm,
    /// Paper §4.2, Table 1: the four policy networks, each trained with the task's algorithm.
    Nets,
    /// Paper §4.3, Table 3: the four networks on every MuJoCo task, DSAC-T, each task's two
    /// noise levels.
    Table3,
    /// Paper App. D, Table 7: the four networks with TD3 on Walker2d and Ant.
    Td3,
    /// Every way to smooth a policy on one task under one protocol: the MLP plain,
    /// with CAPS and with training-mode action and observation filters, LipsNet, LipsNet++ and
    /// SmODE.
    Smoothing,
}

impl Kind for What {
    const WHAT: &'static str = "ablation";

    fn all() -> &'static [What] {
        match What::Nets {
            What::Regularisers | What::SpectralNorm | What::Nets | What::Table3 | What::Td3 => {}
            What::Smoothing => {}
        }
        &[
            What::Regularisers,
            What::SpectralNorm,
            What::Nets,
            What::Table3,
            What::Td3,
            What::Smoothing,
        ]
    }

    /// The `--what` name (also the output directory's suffix).
    fn name(self) -> &'static str {
        match self {
            What::Regularisers => "regularisers",
            What::SpectralNorm => "spectral-norm",
            What::Nets => "nets",
            What::Table3 => "table3",
            What::Td3 => "td3",
            What::Smoothing => "smoothing",
        }
    }

    fn aliases(self) -> &'static [&'static str] {
        match self {
            What::Regularisers => &["regularizers"],
            What::SpectralNorm | What::Nets | What::Table3 | What::Td3 | What::Smoothing => &[],
        }
    }
}

crate::impl_kind!(What);

impl What {
    /// The built-in grid of `smode ablate --env <env> --what <self>`, if there is one.
    pub fn builtin_grid(self, env: EnvKind) -> Option<(&'static str, &'static str)> {
        macro_rules! file {
            ($name:literal) => {
                Some((
                    concat!("scenarios/", $name),
                    include_str!(concat!("../../scenarios/", $name)),
                ))
            };
        }
        match (env, self) {
            // Paper §4.4 / Fig. 3 and Table 4: one LQR grid serves both SmODE ablations.
            (EnvKind::Lqr, What::Regularisers | What::SpectralNorm) => file!("ablation-lqr.yaml"),
            // Paper Table 4: spectral normalisation on and off, Walker2d and Humanoid.
            (EnvKind::Mujoco(Task::Walker2d), What::SpectralNorm) => {
                file!("ablation-walker2d-sn.yaml")
            }
            (EnvKind::Mujoco(Task::Humanoid), What::SpectralNorm) => {
                file!("ablation-humanoid-sn.yaml")
            }
            // Paper §4.2 / Table 1: the four networks on the double lane change.
            (EnvKind::Vehicle(RefPath::DoubleLaneChange), What::Nets) => {
                file!("table1-vehicle.yaml")
            }
            // The smoothing methods side by side; LQR and the vehicle have their own
            // grids (levels, budgets), the MuJoCo tasks share one that takes `--env`.
            (EnvKind::Vehicle(RefPath::DoubleLaneChange), What::Smoothing) => {
                file!("smoothing-vehicle.yaml")
            }
            (EnvKind::Lqr, What::Smoothing) => file!("smoothing-lqr.yaml"),
            (EnvKind::Mujoco(_), What::Smoothing) => file!("smoothing-mujoco.yaml"),
            // Grids over several tasks: the same file whatever `--env`.
            (_, What::Table3) => file!("table3-mujoco.yaml"),
            (_, What::Td3) => file!("table7-td3.yaml"),
            _ => None,
        }
    }

    /// Whether the grid's arms are on several tasks (each arm sets `env`): its built-in grid
    /// does not depend on `--env`, and its directory is `ablation-<what>`.
    pub fn spans_tasks(self) -> bool {
        match self {
            What::Table3 | What::Td3 => true,
            What::Regularisers | What::SpectralNorm | What::Nets | What::Smoothing => false,
        }
    }

    /// Each arm's name and scenario overrides. Every run starts as SmODE (`plan`), so an arm
    /// that changes the network says so with `net`.
    pub fn variants(&self) -> Vec<Arm> {
        let arm = |name: &str, sets: &[(&'static str, &str)]| Arm::new(name, sets);
        match self {
            What::Regularisers => vec![
                arm("smode", &[]),
                arm("no-time-constant", &[("nets.smode.lambda1", "0")]),
                arm("no-state-bound", &[("nets.smode.lambda2", "0")]),
                arm(
                    "baseline",
                    &[("nets.smode.lambda1", "0"), ("nets.smode.lambda2", "0")],
                ),
            ],
            What::SpectralNorm => vec![
                arm("smode", &[]),
                arm("no-spectral-norm", &[("nets.smode.spectral_norm", "false")]),
            ],
            // Table 1's order: MLP, SmODE, LipsNet, LTC (MPC is the grid's `mpc_baseline`).
            What::Nets => PAPER_NETS
                .iter()
                .map(|n| arm(n.as_str(), &[("net", n.as_str())]))
                .collect(),
            // Paper Table 3: every MuJoCo task with the paper's settings (its built-in
            // scenario), the four networks, DSAC-T.
            What::Table3 => tasks_x_nets(
                &[
                    Task::Humanoid,
                    Task::Pusher,
                    Task::Hopper,
                    Task::Reacher,
                    Task::Walker2d,
                    Task::Ant,
                    Task::InvertedDoublePendulum,
                ],
                &[],
            ),
            // Paper Table 7: TD3 on Walker2d and Ant, the four networks.
            What::Td3 => tasks_x_nets(&[Task::Walker2d, Task::Ant], &[("algo", "td3")]),
            What::Smoothing => smoothing_arms(),
        }
    }

    /// The arms named in `names` (all of them when empty), in the grid's order.
    pub fn select(&self, names: &[String]) -> std::result::Result<Vec<Arm>, String> {
        let all = self.variants();
        if let Some(bad) = names.iter().find(|n| !all.iter().any(|a| &a.name == *n)) {
            return Err(format!(
                "variants: '{bad}' is not a variant of --what {} (valid: {})",
                self.as_str(),
                all.iter()
                    .map(|a| a.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        // The arms below would be planned once, but grid.yaml would list the name twice.
        let twice =
            (0..names.len()).find_map(|i| names[..i].contains(&names[i]).then(|| &names[i]));
        if let Some(twice) = twice {
            return Err(format!("variants: '{twice}' is given twice; give it once"));
        }
        Ok(all
            .into_iter()
            .filter(|a| names.is_empty() || names.iter().any(|n| n == &a.name))
            .collect())
    }
}

/// The grid, from `scenarios/ablation-<env>.yaml` and flags.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AblationConfig {
    /// The task. A grid file that names it is for that task only (a contradicting `--env` is
    /// an error); one that does not (ablation-lqr.yaml) takes `--env`.
    pub env: EnvKind,
    /// The ablation this grid is for, the same way: declared, a contradicting `--what` is an
    /// error; absent, `--what` chooses (ablation-lqr.yaml serves regularisers and spectral-norm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub what: Option<What>,
    /// Which of the ablation's arms to run (empty: all), e.g. `[mlp, smode]`.
    pub variants: Vec<String>,
    pub noise_kind: NoiseKind,
    /// Numbers, or `level1`/`level2`: each run's task's own two levels (grids over tasks).
    pub levels: Vec<LevelArg>,
    pub seeds: u64,
    pub steps: u64,
    pub eval_episodes: usize,
    /// Also evaluate the MPC baseline (noise-free, as paper Table 1 / Fig. 2), once per seed with
    /// that seed's evaluation episodes, and report it beside the grid. Needs a task model.
    pub mpc_baseline: bool,
    /// Scenario values applied to every run (`key.path: value`).
    pub set: std::collections::BTreeMap<String, Value>,
    /// Extra sbatch options for `--launcher slurm` (`--partition=cpu`, `--time=08:00:00`, ...),
    /// before the command line's `--slurm-opt`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub slurm: Vec<String>,
}

impl Default for AblationConfig {
    fn default() -> Self {
        AblationConfig {
            env: EnvKind::Lqr,
            what: None,
            variants: vec![],
            noise_kind: NoiseKind::Uniform,
            levels: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
                .map(LevelArg::Value)
                .to_vec(),
            seeds: 5,
            steps: 40_000,
            eval_episodes: 20,
            mpc_baseline: false,
            set: Default::default(),
            slurm: Vec::new(),
        }
    }
}

impl AblationConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        let bad = |l: &LevelArg| matches!(l, LevelArg::Value(x) if !x.is_finite() || *x < 0.0);
        if self.levels.is_empty() || self.levels.iter().any(bad) {
            return Err("levels must be a non-empty list of numbers >= 0 or level1/level2".into());
        }
        // A run directory is named by its level: a level twice would be one run trained twice
        // at once, and one beyond any sensor's scale a name too long for the file system.
        if let Some(x) = self.levels.iter().find_map(|l| match l {
            LevelArg::Value(x) if *x > MAX_LEVEL => Some(*x),
            _ => None,
        }) {
            return Err(format!(
                "levels: {x:e} is beyond any observation's scale (at most {MAX_LEVEL:e}); list levels like 0.1 or level2"
            ));
        }
        if let Some((i, l)) = self
            .levels
            .iter()
            .enumerate()
            .find(|(i, l)| self.levels[..*i].contains(l))
        {
            return Err(format!(
                "levels: {l} is given twice (entry {}); list each level once",
                i + 1
            ));
        }
        if self.seeds == 0 || self.seeds > 1000 {
            return Err(format!(
                "seeds must be between 1 and 1000 (got {})",
                self.seeds
            ));
        }
        if self.steps == 0 {
            return Err("steps must be at least 1".into());
        }
        if self.eval_episodes == 0 {
            return Err("eval_episodes must be at least 1".into());
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
pub struct Job {
    pub variant: String,
    pub level: f64,
    pub seed: u64,
    pub scenario: Scenario,
    pub dir: PathBuf,
    /// Episodes of the run's final evaluation (the grid's `eval_episodes`).
    pub eval_episodes: usize,
    /// `eval_episodes` of the grid.yaml already in the grid's directory, if any: the count of
    /// results written before `result.csv` recorded its own.
    pub earlier_episodes: Option<usize>,
}

/// Two spellings of one level (`level1` and 0.1 on LQR) would plan one run twice, and two
/// workers would train it at once.
fn planned_once(jobs: &[Job], env: EnvKind) -> Result<()> {
    for (i, j) in jobs.iter().enumerate() {
        if let Some(k) = jobs[..i].iter().find(|k| k.dir == j.dir) {
            let name = j.dir.file_name().map(|n| n.to_string_lossy());
            return Err(Error::config(format!(
                "levels: two entries are the same level {} of {env} (run {} twice); give it once",
                k.level,
                name.unwrap_or_default()
            )));
        }
    }
    Ok(())
}

/// `eval_episodes` of the grid.yaml an earlier invocation left in `out` (None: no readable one).
pub(crate) fn earlier_eval_episodes(out: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(out.join("grid.yaml")).ok()?;
    let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).ok()?;
    usize::try_from(v.get("eval_episodes")?.as_u64()?).ok()
}

/// Build every run's scenario up front, so a bad setting fails before anything trains.
/// An arm that applies only to some cells ([`Applies`]) has runs only there.
pub fn plan(cfg: &AblationConfig, what: What, out: &Path) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for arm in what.select(&cfg.variants).map_err(Error::config)? {
        let (variant, sets) = (arm.name.as_str(), &arm.sets);
        for &level_arg in &cfg.levels {
            for seed in 0..cfg.seeds {
                let mut ov: Vec<(String, String)> = vec![
                    ("env".into(), cfg.env.to_string()),
                    ("net".into(), "smode".into()),
                    ("seed".into(), seed.to_string()),
                    ("steps".into(), cfg.steps.to_string()),
                    ("noise.kind".into(), cfg.noise_kind.as_str().into()),
                    ("noise.level".into(), format!("'{level_arg}'")),
                    ("eval.interval".into(), "0".into()),
                ];
                for (k, v) in &cfg.set {
                    ov.push((
                        k.clone(),
                        serde_yaml_ng::to_string(v).map_err(|e| Error::config(e.to_string()))?,
                    ));
                }
                if arm.applies != Applies::Always && !arm.applies.to(&Scenario::load(None, &ov)?) {
                    continue;
                }
                for (k, v) in sets {
                    ov.push((k.to_string(), v.clone()));
                }
                let scenario = Scenario::load(None, &ov)?;
                // A level name means the arm's task's own level.
                let level = scenario.noise.level;
                let dir = out
                    .join("runs")
                    .join(format!("{variant}-noise{level}-s{seed}"));
                jobs.push(Job {
                    variant: variant.into(),
                    level,
                    seed,
                    scenario,
                    dir,
                    eval_episodes: cfg.eval_episodes,
                    earlier_episodes: None,
                });
            }
        }
    }
    Ok(jobs)
}

/// An arm asked for by name that has no cell in the grid would silently run nothing.
fn named_arms_have_cells(
    cfg: &AblationConfig,
    what: What,
    jobs: &[Job],
) -> std::result::Result<(), String> {
    let arms = what.select(&cfg.variants)?;
    let Some(arm) = arms
        .iter()
        .find(|a| cfg.variants.contains(&a.name) && !jobs.iter().any(|j| j.variant == a.name))
    else {
        return Ok(());
    };
    let levels: Vec<String> = cfg.levels.iter().map(|l| l.to_string()).collect();
    Err(format!(
        "variant {} needs {}, which no cell of this grid has ({} at levels {}); drop it from the variants",
        arm.name,
        arm.applies.needs(),
        cfg.env,
        levels.join(", ")
    ))
}

/// What a command line asks of a grid: the task and ablation, a grid file (else the built-in
/// one), and overrides of the file's values.
#[derive(Debug, Clone, Default)]
pub struct GridRequest {
    pub env: Option<EnvKind>,
    pub what: Option<What>,
    pub config: Option<PathBuf>,
    pub seeds: Option<u64>,
    pub levels: Option<Vec<LevelArg>>,
    pub variants: Option<Vec<String>>,
    pub steps: Option<u64>,
    pub eval_episodes: Option<usize>,
}

/// A grid resolved from a request: its settings, where they came from, and its runs.
#[derive(Debug, Clone)]
pub struct Grid {
    pub cfg: AblationConfig,
    pub what: What,
    /// The grid file's path, or the built-in grid's name, for error messages.
    pub origin: String,
    pub jobs: Vec<Job>,
    /// `<runs dir>/ablation-<env>-<what>` (`ablation-<what>` for a grid over several tasks).
    pub out: PathBuf,
    /// The grid file's step budget, before `--steps`.
    pub file_steps: u64,
}

impl Grid {
    /// Resolve `req` under `runs_dir`: read the grid file, check it against the flags, apply
    /// the overrides, validate, and plan every run (so a bad setting fails before anything
    /// trains or is written).
    pub fn resolve(req: &GridRequest, runs_dir: &Path) -> Result<Grid> {
        let (origin, text) = grid_text(req)?;
        let mut cfg: AblationConfig =
            serde_yaml_ng::from_str(&text).map_err(|e| Error::config(format!("{origin}: {e}")))?;
        // A grid that names its task or its ablation is for that one only: a flag saying
        // otherwise is a mistake, not an override (table1-vehicle.yaml trains networks).
        let declared = serde_yaml_ng::from_str::<Value>(&text)
            .ok()
            .is_some_and(|v| v.get("env").is_some());
        if what_of(req, &cfg).spans_tasks() && req.env.is_some() {
            return Err(Error::config(format!(
                "--what {} runs on several tasks (each arm names its own); drop --env",
                what_of(req, &cfg)
            )));
        }
        let env = match (req.env, declared) {
            (Some(f), true) if f != cfg.env => {
                return Err(Error::config(format!(
                    "{origin} is a grid for --env {}, not {f}",
                    cfg.env
                )));
            }
            (_, true) => cfg.env,
            (f, false) => f.unwrap_or(EnvKind::Lqr),
        };
        let what = match (req.what, cfg.what) {
            (Some(f), Some(g)) if f != g => {
                return Err(Error::config(format!(
                    "{origin} is a grid for --what {g}, not {f}"
                )));
            }
            (f, g) => f.or(g).unwrap_or(What::Regularisers),
        };
        cfg.env = env;
        cfg.what = Some(what);
        let from_file = cfg.clone();
        req.apply(&mut cfg);
        if let Err(e) = check(&cfg, what) {
            // Blame the grid file only where it alone is wrong in this way; otherwise a flag is.
            let blame = if check(&from_file, what).err().as_ref() == Some(&e) {
                origin.as_str()
            } else {
                "command line"
            };
            return Err(Error::config(format!("{blame}: {e}")));
        }
        let out = if what.spans_tasks() {
            runs_dir.join(format!("ablation-{what}"))
        } else {
            runs_dir.join(format!("ablation-{env}-{what}"))
        };
        // Every run's scenario is the task's built-in one with the grid's `set:` values
        // applied, resolved as overrides (whose origin reads "command line"): name the file.
        let mut jobs = plan(&cfg, what, &out).map_err(|e| {
            let e = e.to_string();
            let e = e.strip_prefix("command line: ").unwrap_or(&e).to_string();
            Error::config(format!("{origin}: set: {e}"))
        })?;
        planned_once(&jobs, env)?;
        let earlier = earlier_eval_episodes(&out);
        jobs.iter_mut().for_each(|j| j.earlier_episodes = earlier);
        named_arms_have_cells(&cfg, what, &jobs)
            .map_err(|e| Error::config(format!("{origin}: {e}")))?;
        if cfg.mpc_baseline && !env.has_model() {
            return Err(Error::config(format!(
                "{origin}: mpc_baseline needs a task with a model, and {env} has none"
            )));
        }
        let file_steps = from_file.steps;
        Ok(Grid {
            cfg,
            what,
            origin,
            jobs,
            out,
            file_steps,
        })
    }

    /// Runs already in the grid's directory must be of this grid: a run whose `config.yaml`
    /// differs from the planned one was made by another grid (other steps, settings or
    /// protocol), and its result must not be mixed into this one.
    pub fn check_directory(&self) -> Result<()> {
        for job in &self.jobs {
            let path = job.dir.join(CONFIG_FILE);
            let Ok(text) = std::fs::read_to_string(&path) else {
                continue;
            };
            let planned = job.scenario.to_yaml();
            if text != planned {
                let key = first_changed_line(&text, &planned);
                return Err(Error::config(format!(
                    "{} was made by a different grid ({key}); use another --out, or remove {} to redo it",
                    path.display(),
                    job.dir.display()
                )));
            }
        }
        Ok(())
    }

    /// The summary's line for a grid run at another budget than its file's (`--steps`), so a
    /// reduced grid is never read as the paper's protocol; empty otherwise.
    pub fn budget_note(&self) -> String {
        if self.cfg.steps == self.file_steps {
            return String::new();
        }
        format!(
            "\n**Reduced budget:** every run trained for {} environment steps instead of the grid's {} (`--steps`), so these are not the numbers of the grid's protocol.\n",
            self.cfg.steps, self.file_steps
        )
    }

    /// The task settings every run shares (`set:` applies to all), which MPC is evaluated on.
    pub fn env_config(&self) -> EnvConfig {
        self.jobs
            .first()
            .map(|j| j.scenario.env_config.clone())
            .unwrap_or_default()
    }
}

impl GridRequest {
    fn apply(&self, cfg: &mut AblationConfig) {
        if let Some(s) = self.seeds {
            cfg.seeds = s;
        }
        if let Some(l) = &self.levels {
            cfg.levels = l.clone();
        }
        if let Some(v) = &self.variants {
            cfg.variants = v.clone();
        }
        if let Some(s) = self.steps {
            cfg.steps = s;
        }
        if let Some(e) = self.eval_episodes {
            cfg.eval_episodes = e;
        }
    }
}

/// The ablation a request and its grid file name (the flag, else the file's, else
/// regularisers), before they are checked against each other.
fn what_of(req: &GridRequest, cfg: &AblationConfig) -> What {
    req.what.or(cfg.what).unwrap_or(What::Regularisers)
}

/// The first line where two YAML texts differ, as `was → now`.
fn first_changed_line(was: &str, now: &str) -> String {
    let mut a = was.lines();
    let mut b = now.lines();
    loop {
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => continue,
            (x, y) => {
                return format!(
                    "{} → {}",
                    x.unwrap_or("(end)").trim(),
                    y.unwrap_or("(end)").trim()
                );
            }
        }
    }
}

/// The grid file's text and name: `--config`, else the built-in grid of the flags.
fn grid_text(req: &GridRequest) -> Result<(String, String)> {
    if let Some(p) = &req.config {
        let text = std::fs::read_to_string(p).map_err(|source| Error::Read {
            path: p.clone(),
            source,
        })?;
        return Ok((p.display().to_string(), text));
    }
    let env = req.env.unwrap_or(EnvKind::Lqr);
    let what = req.what.unwrap_or(What::Regularisers);
    if let Some((name, text)) = what.builtin_grid(env) {
        return Ok((name.to_string(), text.to_string()));
    }
    // The grids that span tasks take no --env, so they are named apart.
    let names = |spans: bool| -> Vec<&str> {
        What::all()
            .iter()
            .filter(|w| w.spans_tasks() == spans && w.builtin_grid(env).is_some())
            .map(|w| w.name())
            .collect()
    };
    let (other, spanning) = (names(false), names(true));
    let without_env = match spanning.is_empty() {
        true => String::new(),
        false => format!(" (--what {} run without --env)", spanning.join(", ")),
    };
    if other.is_empty() {
        return Err(Error::config(format!(
            "no built-in ablation grid for {env}{without_env}; pass --config <grid.yaml>"
        )));
    }
    Err(Error::config(format!(
        "no built-in ablation grid for {env} --what {what}; {env} has --what {}{without_env}, or pass --config <grid.yaml>",
        other.join(", ")
    )))
}

fn check(c: &AblationConfig, what: What) -> std::result::Result<(), String> {
    c.validate()?;
    what.select(&c.variants)?;
    // Evaluation results are preallocated per episode: an absurd count would abort on OOM
    // after every run of the grid had trained.
    if c.eval_episodes > 1_000_000 {
        return Err(format!(
            "eval_episodes must be between 1 and 1000000 (got {})",
            c.eval_episodes
        ));
    }
    Ok(())
}
