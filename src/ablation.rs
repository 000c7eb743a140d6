//! The paper's ablations as one grid of runs (variant × noise level × seed), trained in
//! parallel, each evaluated at its own noise level, aggregated into a CSV, a summary table and a
//! figure. Each finished run leaves `result.csv` in its directory, so an interrupted ablation
//! resumes without redoing finished runs.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::control::mpc::{MpcConfig, evaluate_mpc};
use crate::envs::{NoiseKind, NoisyEnv};
use crate::metrics::{evaluate, mean_std};
use crate::params::sub_seed;
use crate::plot::{Panel, Series, save_png};
use crate::rundir::{CONFIG_FILE, write_atomic};
use crate::scenario::{EnvConfig, Scenario};
use crate::{Error, Result};

/// What is ablated.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum What {
    /// Paper §4.4, Fig. 3: both regularisers, λ1 = 0, λ2 = 0, both removed.
    Regularisers,
    /// Paper Table 4: spectral normalisation of the output layer on and off.
    SpectralNorm,
    /// Paper §4.2, Table 1: the four policy networks, each trained with the task's algorithm.
    Nets,
}

impl What {
    pub const ALL: [What; 3] = [What::Regularisers, What::SpectralNorm, What::Nets];

    pub fn parse(s: &str) -> Result<What> {
        match s {
            "regularisers" | "regularizers" => Ok(What::Regularisers),
            "spectral-norm" => Ok(What::SpectralNorm),
            "nets" => Ok(What::Nets),
            _ => Err(Error::UnknownName {
                kind: "ablation",
                name: s.into(),
                valid: "regularisers, spectral-norm, nets".into(),
            }),
        }
    }

    /// The `--what` name (also the output directory's suffix).
    pub fn as_str(&self) -> &'static str {
        match self {
            What::Regularisers => "regularisers",
            What::SpectralNorm => "spectral-norm",
            What::Nets => "nets",
        }
    }

    /// (variant name, scenario overrides) for each arm. Every run starts as SmODE (`plan`), so
    /// an arm that changes the network says so with `net`.
    pub fn variants(&self) -> Vec<(&'static str, Vec<(&'static str, &'static str)>)> {
        match self {
            What::Regularisers => vec![
                ("smode", vec![]),
                ("no-time-constant", vec![("nets.smode.lambda1", "0")]),
                ("no-state-bound", vec![("nets.smode.lambda2", "0")]),
                (
                    "baseline",
                    vec![("nets.smode.lambda1", "0"), ("nets.smode.lambda2", "0")],
                ),
            ],
            What::SpectralNorm => vec![
                ("smode", vec![]),
                (
                    "no-spectral-norm",
                    vec![("nets.smode.spectral_norm", "false")],
                ),
            ],
            // Table 1's order: MLP, SmODE, LipsNet, LTC (MPC is the grid's `mpc_baseline`).
            What::Nets => vec![
                ("mlp", vec![("net", "mlp")]),
                ("smode", vec![("net", "smode")]),
                ("lipsnet", vec![("net", "lipsnet")]),
                ("ltc", vec![("net", "ltc")]),
            ],
        }
    }

    /// The arms named in `names` (all of them when empty), in the grid's order.
    pub fn select(
        &self,
        names: &[String],
    ) -> std::result::Result<Vec<(&'static str, Vec<(&'static str, &'static str)>)>, String> {
        let all = self.variants();
        if let Some(bad) = names.iter().find(|n| !all.iter().any(|(v, _)| v == n)) {
            return Err(format!(
                "variants: '{bad}' is not a variant of --what {} (valid: {})",
                self.as_str(),
                all.iter().map(|(v, _)| *v).collect::<Vec<_>>().join(", ")
            ));
        }
        Ok(all
            .into_iter()
            .filter(|(v, _)| names.is_empty() || names.iter().any(|n| n == v))
            .collect())
    }
}

/// The grid, from `scenarios/ablation-<env>.yaml` and flags.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AblationConfig {
    /// The task. A grid file that names it is for that task only (a contradicting `--env` is
    /// an error); one that does not (ablation-lqr.yaml) takes `--env`.
    pub env: String,
    /// The ablation this grid is for, the same way: declared, a contradicting `--what` is an
    /// error; absent, `--what` chooses (ablation-lqr.yaml serves regularisers and spectral-norm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub what: Option<What>,
    /// Which of the ablation's arms to run (empty: all), e.g. `[mlp, smode]`.
    pub variants: Vec<String>,
    pub noise_kind: NoiseKind,
    pub levels: Vec<f64>,
    pub seeds: u64,
    pub steps: u64,
    pub eval_episodes: usize,
    /// Also evaluate the MPC baseline (noise-free, as paper Table 1 / Fig. 2), once per seed with
    /// that seed's evaluation episodes, and report it beside the grid. Needs a task model.
    pub mpc_baseline: bool,
    /// Scenario values applied to every run (`key.path: value`).
    pub set: std::collections::BTreeMap<String, Value>,
}

impl Default for AblationConfig {
    fn default() -> Self {
        AblationConfig {
            env: "lqr".into(),
            what: None,
            variants: vec![],
            noise_kind: NoiseKind::Uniform,
            levels: vec![0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            seeds: 5,
            steps: 40_000,
            eval_episodes: 20,
            mpc_baseline: false,
            set: Default::default(),
        }
    }
}

impl AblationConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.levels.is_empty() || self.levels.iter().any(|l| !l.is_finite() || *l < 0.0) {
            return Err("levels must be a non-empty list of numbers >= 0".into());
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
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub variant: String,
    pub level: f64,
    pub seed: u64,
    pub tar: f64,
    pub fluctuation: f64,
}

/// Build every run's scenario up front, so a bad setting fails before anything trains.
pub fn plan(cfg: &AblationConfig, what: What, out: &Path) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for (variant, sets) in what.select(&cfg.variants).map_err(Error::config)? {
        for &level in &cfg.levels {
            for seed in 0..cfg.seeds {
                let mut ov: Vec<(String, String)> = vec![
                    ("env".into(), format!("'{}'", cfg.env)),
                    ("net".into(), "smode".into()),
                    ("seed".into(), seed.to_string()),
                    ("steps".into(), cfg.steps.to_string()),
                    ("noise.kind".into(), cfg.noise_kind.as_str().into()),
                    ("noise.level".into(), level.to_string()),
                    ("eval.interval".into(), "0".into()),
                ];
                for (k, v) in &cfg.set {
                    ov.push((
                        k.clone(),
                        serde_yaml_ng::to_string(v).map_err(|e| Error::config(e.to_string()))?,
                    ));
                }
                for (k, v) in &sets {
                    ov.push((k.to_string(), v.to_string()));
                }
                let scenario = Scenario::load(None, &ov)?;
                let dir = out
                    .join("runs")
                    .join(format!("{variant}-noise{level}-s{seed}"));
                jobs.push(Job {
                    variant: variant.into(),
                    level,
                    seed,
                    scenario,
                    dir,
                });
            }
        }
    }
    Ok(jobs)
}

const RESULT_FILE: &str = "result.csv";

fn read_result(job: &Job) -> Option<RunResult> {
    let text = std::fs::read_to_string(job.dir.join(RESULT_FILE)).ok()?;
    let line = text.lines().nth(1)?;
    let f: Vec<&str> = line.split(',').collect();
    Some(RunResult {
        variant: job.variant.clone(),
        level: job.level,
        seed: job.seed,
        tar: f.get(3)?.parse().ok()?,
        fluctuation: f.get(4)?.parse().ok()?,
    })
}

/// The summed `wall_s` of the finished runs that recorded one, and how many did (results
/// written before smode recorded it have none).
pub fn run_seconds(jobs: &[Job]) -> (f64, usize) {
    let mut total = 0.0;
    let mut n = 0;
    for job in jobs {
        let Ok(text) = std::fs::read_to_string(job.dir.join(RESULT_FILE)) else {
            continue;
        };
        let wall = text
            .lines()
            .nth(1)
            .and_then(|l| l.split(',').nth(5))
            .and_then(|w| w.parse::<f64>().ok());
        if let Some(w) = wall {
            total += w;
            n += 1;
        }
    }
    (total, n)
}

/// Train and evaluate one run (its directory is started afresh if an earlier attempt died).
/// With `stop` set mid-run, training stops after its current step and this returns
/// [`Error::Interrupted`]; the run has no `result.csv`, so the next invocation redoes it.
pub fn run_job(
    job: &Job,
    eval_episodes: usize,
    stop: Option<Arc<AtomicBool>>,
) -> Result<RunResult> {
    let start = std::time::Instant::now();
    if job.dir.exists() {
        std::fs::remove_dir_all(&job.dir).map_err(|source| Error::Write {
            path: job.dir.clone(),
            source,
        })?;
    }
    std::fs::create_dir_all(&job.dir).map_err(|source| Error::Write {
        path: job.dir.clone(),
        source,
    })?;
    write_atomic(
        &job.dir.join(CONFIG_FILE),
        job.scenario.to_yaml().as_bytes(),
    )?;
    let opts = crate::algos::trainer::TrainOptions {
        quiet: true,
        stop,
        ..Default::default()
    };
    crate::algos::trainer::train_with(&job.scenario, &job.dir, &opts)?;
    let run = crate::checkpoint::load_run(&job.dir, "last")?;
    let sc = &job.scenario;
    let noise = sc.noise.clone();
    let inner = crate::envs::make_env(&sc.env, &sc.env_config)?;
    let mut env = NoisyEnv::new(
        inner,
        noise,
        sub_seed(sc.seed, crate::algos::trainer::SEED_EVAL_NOISE),
    );
    let mut rng =
        ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, crate::algos::trainer::SEED_EVAL_ENV));
    let ev = evaluate(run.actor.as_ref(), &mut env, eval_episodes, &mut rng)?;
    let r = RunResult {
        variant: job.variant.clone(),
        level: job.level,
        seed: job.seed,
        tar: ev.tar,
        fluctuation: ev.fluct,
    };
    // wall_s: training and evaluation of this run, so a grid spread over several invocations
    // can still report what it cost (`run_seconds`).
    let text = format!(
        "variant,noise,seed,tar,fluctuation,wall_s\n{},{},{},{},{},{:.1}\n",
        r.variant,
        r.level,
        r.seed,
        r.tar,
        r.fluctuation,
        start.elapsed().as_secs_f64()
    );
    write_atomic(&job.dir.join(RESULT_FILE), text.as_bytes())?;
    Ok(r)
}

/// Run every job not finished yet on `jobs` worker threads; `tick(done, total)` reports progress.
/// Once `stop` is set no new run starts, the runs in progress stop after their current step, and
/// this returns [`Error::GridInterrupted`] (finished runs keep their `result.csv`).
pub fn run_all(
    jobs: &[Job],
    eval_episodes: usize,
    workers: usize,
    stop: Option<Arc<AtomicBool>>,
    out: &Path,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<RunResult>> {
    let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new(jobs.iter().map(read_result).collect());
    let todo: Vec<usize> = (0..jobs.len())
        .filter(|&i| results.lock().expect("lock")[i].is_none())
        .collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(jobs.len() - todo.len());
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    tick(done.load(Ordering::SeqCst), jobs.len());
    std::thread::scope(|s| {
        for _ in 0..workers.max(1).min(todo.len().max(1)) {
            s.spawn(|| {
                loop {
                    if failure.lock().expect("lock").is_some() || stopped() {
                        return;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&i) = todo.get(k) else { return };
                    match run_job(&jobs[i], eval_episodes, stop.clone()) {
                        Ok(r) => {
                            results.lock().expect("lock")[i] = Some(r);
                            tick(done.fetch_add(1, Ordering::SeqCst) + 1, jobs.len());
                        }
                        Err(Error::Interrupted { .. }) => return,
                        Err(e) => {
                            let mut f = failure.lock().expect("lock");
                            if f.is_none() {
                                *f = Some(Error::config(format!(
                                    "run {}: {e}",
                                    jobs[i].dir.display()
                                )));
                            }
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().expect("lock") {
        return Err(e);
    }
    let results = results.into_inner().expect("lock");
    let finished = results.iter().filter(|r| r.is_some()).count();
    if finished < jobs.len() {
        return Err(Error::GridInterrupted {
            done: finished,
            total: jobs.len(),
            out: out.to_path_buf(),
        });
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect())
}

/// The variant name of the MPC baseline in `mpc.csv` and the summary.
pub const MPC: &str = "mpc";

/// The MPC baseline beside a grid (paper Table 1's last row; Fig. 2's noise-free reference):
/// for every seed of the grid, `eval_episodes` episodes from the initial states that seed's
/// runs are evaluated on (`evaluate_mpc` draws them from `sub_seed(seed, SEED_EVAL_ENV)`, as
/// `run_job` does), with the true state observed. Each seed's result is kept in
/// `<out>/mpc/s<seed>.csv`, so a resumed grid does not plan those episodes again (about 1–2 s of
/// CPU per vehicle episode, src/control/mpc.rs).
pub fn mpc_baseline(
    cfg: &AblationConfig,
    env_cfg: &EnvConfig,
    out: &Path,
    workers: usize,
) -> Result<Vec<RunResult>> {
    let dir = out.join("mpc");
    std::fs::create_dir_all(&dir).map_err(|source| Error::Write {
        path: dir.clone(),
        source,
    })?;
    let mpc_cfg = MpcConfig::default();
    write_atomic(
        &dir.join("mpc.yaml"),
        serde_yaml_ng::to_string(&mpc_cfg)
            .map_err(|e| Error::config(e.to_string()))?
            .as_bytes(),
    )?;
    let header = "variant,noise,seed,tar,fluctuation,episodes\n";
    let cached = |seed: u64| -> Option<RunResult> {
        let text = std::fs::read_to_string(dir.join(format!("s{seed}.csv"))).ok()?;
        let f: Vec<&str> = text.lines().nth(1)?.split(',').collect();
        // A cached result for another episode count is not this grid's baseline.
        (f.get(5)?.parse::<usize>().ok()? == cfg.eval_episodes).then_some(())?;
        Some(RunResult {
            variant: MPC.into(),
            level: 0.0,
            seed,
            tar: f.get(3)?.parse().ok()?,
            fluctuation: f.get(4)?.parse().ok()?,
        })
    };
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new((0..cfg.seeds).map(cached).collect());
    let todo: Vec<u64> = (0..cfg.seeds)
        .filter(|&s| results.lock().expect("lock")[s as usize].is_none())
        .collect();
    let next = AtomicUsize::new(0);
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|sc| {
        for _ in 0..workers.max(1).min(todo.len().max(1)) {
            sc.spawn(|| {
                while failure.lock().expect("lock").is_none() {
                    let Some(&seed) = todo.get(next.fetch_add(1, Ordering::SeqCst)) else {
                        return;
                    };
                    let done = evaluate_mpc(&cfg.env, env_cfg, cfg.eval_episodes, seed, &mpc_cfg)
                        .and_then(|ev| {
                            let r = RunResult {
                                variant: MPC.into(),
                                level: 0.0,
                                seed,
                                tar: ev.tar,
                                fluctuation: ev.fluct,
                            };
                            let text = format!(
                                "{header}{},{},{},{},{},{}\n",
                                r.variant, r.level, r.seed, r.tar, r.fluctuation, cfg.eval_episodes
                            );
                            write_atomic(&dir.join(format!("s{seed}.csv")), text.as_bytes())?;
                            Ok(r)
                        });
                    match done {
                        Ok(r) => results.lock().expect("lock")[seed as usize] = Some(r),
                        Err(e) => {
                            let mut f = failure.lock().expect("lock");
                            if f.is_none() {
                                *f = Some(Error::config(format!("MPC baseline, seed {seed}: {e}")));
                            }
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().expect("lock") {
        return Err(e);
    }
    Ok(results
        .into_inner()
        .expect("lock")
        .into_iter()
        .map(|r| r.expect("every seed ran"))
        .collect())
}

/// Mean ± std per (variant, level), in grid order.
pub struct Cell {
    pub variant: String,
    pub level: f64,
    pub tar: (f64, f64),
    pub fluctuation: (f64, f64),
    pub n: usize,
}

pub fn summarise(results: &[RunResult]) -> Vec<Cell> {
    let mut keys: Vec<(String, f64)> = Vec::new();
    for r in results {
        if !keys.iter().any(|(v, l)| *v == r.variant && *l == r.level) {
            keys.push((r.variant.clone(), r.level));
        }
    }
    keys.into_iter()
        .map(|(v, l)| {
            let sel: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.variant == v && r.level == l)
                .collect();
            Cell {
                tar: mean_std(&sel.iter().map(|r| r.tar).collect::<Vec<_>>()),
                fluctuation: mean_std(&sel.iter().map(|r| r.fluctuation).collect::<Vec<_>>()),
                n: sel.len(),
                variant: v,
                level: l,
            }
        })
        .collect()
}

pub fn results_csv(results: &[RunResult]) -> String {
    let mut s = String::from("variant,noise,seed,tar,fluctuation\n");
    for r in results {
        s.push_str(&format!(
            "{},{},{},{},{}\n",
            r.variant, r.level, r.seed, r.tar, r.fluctuation
        ));
    }
    s
}

pub fn summary_md(cells: &[Cell], kind: NoiseKind) -> String {
    let mut s = format!(
        "| variant | {} noise | TAR (mean ± std) | fluctuation (mean ± std) | runs |\n|---|---|---|---|---|\n",
        kind.as_str()
    );
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {:.3} ± {:.3} | {:.5} ± {:.5} | {} |\n",
            c.variant, c.level, c.tar.0, c.tar.1, c.fluctuation.0, c.fluctuation.1, c.n
        ));
    }
    s
}

/// `summary.md`: the grid's table, then the MPC baseline as one more row (it observes the
/// true state, so one row stands for every level) and, where the grid has both `smode` and
/// `mlp` (`--what nets`), SmODE's change in fluctuation against MLP at each level: the paper's
/// headline figure is −81.7 % at Gaussian 0.2 (§4.2, Table 1).
pub fn report_md(cells: &[Cell], kind: NoiseKind, mpc: Option<&Cell>) -> String {
    let mut s = summary_md(cells, kind);
    if let Some(m) = mpc {
        s.push_str(&format!(
            "| {} | none (true state) | {:.3} ± {:.3} | {:.5} ± {:.5} | {} |\n",
            MPC, m.tar.0, m.tar.1, m.fluctuation.0, m.fluctuation.1, m.n
        ));
        s.push_str(&format!(
            "\nMPC baseline (noise-free): TAR {:.3} ± {:.3}, fluctuation {:.5} ± {:.5}; mean ± std \
             over {} seed(s), each on the initial states its runs are evaluated on.\n",
            m.tar.0, m.tar.1, m.fluctuation.0, m.fluctuation.1, m.n
        ));
    }
    if let Some(line) = fluctuation_change(cells, "smode", "mlp") {
        s.push_str(&format!(
            "\nSmODE vs MLP fluctuation: {line} (paper: −81.7% at 0.2)\n"
        ));
    }
    s
}

/// `−x% at <level>` for every level where both variants have a cell with a non-zero reference:
/// (mean fluctuation of `of` − that of `vs`) / that of `vs`.
fn fluctuation_change(cells: &[Cell], of: &str, vs: &str) -> Option<String> {
    let parts: Vec<String> = cells
        .iter()
        .filter(|c| c.variant == of)
        .filter_map(|c| {
            let r = cells
                .iter()
                .find(|r| r.variant == vs && r.level == c.level)?;
            (r.fluctuation.0 != 0.0).then(|| {
                let pct = 100.0 * (c.fluctuation.0 - r.fluctuation.0) / r.fluctuation.0;
                // The paper writes reductions with a minus sign; so does this, with U+2212.
                let sign = if pct < 0.0 { "−" } else { "+" };
                format!("{sign}{:.1}% at {}", pct.abs(), c.level)
            })
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join(", "))
}

/// Two panels: TAR and fluctuation against noise, a band (± std) per variant.
/// The MPC baseline, when given, is a flat line over the levels (it sees no noise).
pub fn figure(
    path: &Path,
    cells: &[Cell],
    mpc: Option<&Cell>,
    env: &str,
    kind: NoiseKind,
) -> Result<()> {
    let mut variants: Vec<String> = Vec::new();
    for c in cells {
        if !variants.contains(&c.variant) {
            variants.push(c.variant.clone());
        }
    }
    let panel = |title: &str, y_label: &str, pick: &dyn Fn(&Cell) -> (f64, f64)| Panel {
        title: format!("{title} ({env})"),
        x_label: format!("{} observation noise level", kind.as_str()),
        y_label: y_label.into(),
        series: variants
            .iter()
            .map(|v| {
                let cs: Vec<&Cell> = cells.iter().filter(|c| &c.variant == v).collect();
                Series {
                    label: v.clone(),
                    x: cs.iter().map(|c| c.level).collect(),
                    y: cs.iter().map(|c| pick(c).0).collect(),
                    band: Some(
                        cs.iter()
                            .map(|c| (pick(c).0 - pick(c).1, pick(c).0 + pick(c).1))
                            .collect(),
                    ),
                }
            })
            .chain(mpc.map(|m| {
                let (lo, hi) = cells
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |a, c| {
                        (a.0.min(c.level), a.1.max(c.level))
                    });
                Series {
                    label: format!("{MPC} (noise-free)"),
                    x: vec![lo, hi],
                    y: vec![pick(m).0; 2],
                    band: None,
                }
            }))
            .collect(),
    };
    save_png(
        path,
        &[
            panel("TAR", "total average return", &|c| c.tar),
            panel("Action fluctuation", "fluctuation ratio", &|c| {
                c.fluctuation
            }),
        ],
        640,
        480,
    )
}
