//! What the loop writes at each evaluation: the `progress.csv` row (and `progress.png`), and
//! the `best` and `last` checkpoints. [`Recorder`] evaluates with the run's evaluation seeds,
//! keeps the best TAR and the run's clock; [`ProgressLog`] owns the CSV, also across a resume.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use candle_core::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

use crate::algos::metrics::Metrics;
use crate::checkpoint::{self, Header};
use crate::envs::{Env, NoisyEnv};
use crate::metrics::{Evaluation, evaluate_probed, evaluate_with};
use crate::nets::Actor;
use crate::nets::kernels::{compute_threads, matmul_kernels};
use crate::nets::sensitivity::{
    SHUTDOWN_EVALS, SHUTDOWN_SENSITIVITY, SensitivityProbe, shutdown_advice,
};
use crate::params::{SEED_EVAL_ENV, SEED_EVAL_NOISE, SEED_EVAL_PROBE, sub_seed};
use crate::rundir::{CHECKPOINT_DIR, PROGRESS_FILE, write_atomic};
use crate::scenario::Scenario;
use crate::{Error, Result};

/// progress.csv's columns before the update metrics.
const COUNTER_COLUMNS: [&str; 6] = [
    "step",
    "wall_s",
    "updates",
    "episodes",
    "physics_faults",
    "train_return",
];

/// progress.csv's evaluation columns, after the update metrics.
const EVAL_COLUMNS: [&str; 4] = [
    "eval_tar",
    "eval_tar_std",
    "eval_fluctuation",
    "eval_fluctuation_std",
];

/// progress.csv's observation sensitivity of the carried evaluation (docs/metrics.md), after the
/// evaluation columns; files written before it existed keep their layout on resume.
pub const SENSITIVITY_COLUMN: &str = "eval_obs_sensitivity";

/// progress.csv's extra columns for nets with an ODE state ([`crate::scenario::EvalConfig`]).
pub const STATELESS_COLUMNS: [&str; 4] = [
    "eval_tar_stateless",
    "eval_tar_stateless_std",
    "eval_fluctuation_stateless",
    "eval_fluctuation_stateless_std",
];

/// When a run evaluates: at the first step that reaches each multiple of `interval` (0: only at
/// the budget's end), a step advancing by at most `stride` (the number of environments), so the
/// evaluation for the multiple M is at a step in [M, M + stride).
#[derive(Debug, Clone, Copy)]
pub struct EvalsDue {
    pub interval: u64,
    pub stride: u64,
}

impl EvalsDue {
    /// The first periodic evaluation at or before `step`, if any.
    fn first_before(&self, step: u64) -> Option<u64> {
        (self.interval > 0 && step >= self.interval).then_some(self.interval)
    }

    /// The first multiple of `interval` up to `step` that no step in `rows` (ascending) answers.
    fn missing(&self, step: u64, rows: &[u64]) -> Option<u64> {
        let first = self.first_before(step)?;
        let mut i = 0;
        (first..=step).step_by(self.interval as usize).find(|&m| {
            while i < rows.len() && rows[i] < m {
                i += 1;
            }
            i == rows.len() || rows[i] >= m + self.stride.max(1)
        })
    }
}

pub struct ProgressLog {
    path: PathBuf,
    rows: Vec<String>,
    /// The update metrics' columns, by name.
    metric_names: Vec<&'static str>,
    /// The rows carry the four `*_stateless` evaluation columns.
    stateless: bool,
    /// The rows carry [`SENSITIVITY_COLUMN`].
    sensitivity: bool,
}

impl ProgressLog {
    fn header(metric_names: &[&str], stateless: bool, sensitivity: bool) -> String {
        let mut header: Vec<&str> = COUNTER_COLUMNS.to_vec();
        header.extend_from_slice(metric_names);
        header.extend_from_slice(&EVAL_COLUMNS);
        if sensitivity {
            header.push(SENSITIVITY_COLUMN);
        }
        if stateless {
            header.extend_from_slice(&STATELESS_COLUMNS);
        }
        header.join(",")
    }

    /// An empty log (nothing is written before the first row).
    pub fn new(dir: &Path, metric_names: Vec<&'static str>, stateless: bool) -> Self {
        ProgressLog {
            path: dir.join(PROGRESS_FILE),
            rows: vec![Self::header(&metric_names, stateless, true)],
            metric_names,
            stateless,
            sensitivity: true,
        }
    }

    /// The rows of an interrupted run up to `step`; later rows (evaluated after the checkpoint
    /// the run resumes from) are dropped, so no step appears twice. A file written with or
    /// without the stateless columns or the sensitivity column keeps its own layout (runs from
    /// before they existed resume).
    /// `due`: the evaluations the run made before `step`, so the rows the file must hold.
    pub fn resume(&mut self, step: u64, due: EvalsDue) -> Result<()> {
        let expect_rows = due.first_before(step).is_some();
        let path = &self.path;
        // Absent is a run stopped before its first row (with `eval.interval: 0` that is the
        // end), and damage once a row was due; smode never leaves the file empty or a row cut
        // short (rows are written whole, atomically), so either is damage, and resuming would
        // build on it.
        let damaged = |what: String| {
            Error::config(format!(
                "{} {what}; restore it from a copy, or start the run again without --resume",
                path.display()
            ))
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) if t.trim().is_empty() => return Err(damaged("is empty".into())),
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && expect_rows => {
                return Err(damaged(format!(
                    "is missing, though the run evaluated before step {step}"
                )));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(source) => {
                let path = path.clone();
                return Err(Error::Read { path, source });
            }
        };
        let mut lines = text.lines();
        if let Some(first) = lines.next()
            && first != self.rows[0]
        {
            let layouts = [
                (self.stateless, false),
                (!self.stateless, true),
                (!self.stateless, false),
            ];
            let Some(&(stateless, sensitivity)) = layouts
                .iter()
                .find(|&&(st, se)| first == Self::header(&self.metric_names, st, se))
            else {
                return Err(damaged(
                    "has another header than this run writes (another algorithm's, or damaged)"
                        .into(),
                ));
            };
            self.stateless = stateless;
            self.sensitivity = sensitivity;
            self.rows[0] = first.to_string();
        }
        let columns = self.rows[0].split(',').count();
        for line in lines {
            let s: Option<u64> = line.split(',').next().and_then(|v| v.parse().ok());
            let fields = line.split(',').count();
            match s {
                Some(_) if fields != columns => {
                    return Err(damaged(format!(
                        "has a row of {fields} fields under a header of {columns} ('{line}')"
                    )));
                }
                Some(s) if s <= step => self.rows.push(line.to_string()),
                Some(_) => {}
                None => return Err(damaged(format!("has a malformed row '{line}'"))),
            }
        }
        // Rows lost from the file (cut short, or edited) would leave a gap in the curves that
        // the resumed run never fills.
        let kept: Vec<u64> = self.rows[1..]
            .iter()
            .filter_map(|r| r.split(',').next()?.parse().ok())
            .collect();
        match due.missing(step, &kept) {
            Some(m) => Err(damaged(format!(
                "has no row for the evaluation at step {m}, though the run resumes from step {step}"
            ))),
            None => Ok(()),
        }
    }

    fn push(&mut self, fields: &[String]) -> Result<()> {
        self.rows.push(fields.join(","));
        let mut text = self.rows.join("\n");
        text.push('\n');
        write_atomic(&self.path, text.as_bytes())?;
        self.plot()
    }

    /// `progress.png` beside the CSV, redrawn at every evaluation ([`crate::curves`]).
    fn plot(&self) -> Result<()> {
        let text = self.rows.join("\n");
        let origin = self.path.display().to_string();
        let curves = crate::curves::run_curves("eval", &text, &origin, false)?;
        crate::curves::draw(&curves, &self.path.with_file_name("progress.png"))
    }
}

fn fmt(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

/// A value for the progress line: two decimals, `-` for none.
pub fn fmt_short(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}

/// The four evaluation columns of `ev`.
fn eval_fields(ev: &Evaluation) -> [String; 4] {
    [
        fmt(ev.tar),
        fmt(ev.tar_std),
        fmt(ev.fluct),
        fmt(ev.fluct_std),
    ]
}

/// Counters a loop reports with each evaluation row.
pub struct Counters {
    pub step: u64,
    pub updates: u64,
    pub episodes: u64,
    /// Training steps that ended in a physics fault so far.
    pub faults: u64,
    /// Return of the last finished training episode (NaN before the first).
    pub last_return: f64,
}

/// What every training loop does at an evaluation: evaluate with the run's evaluation seeds,
/// append the `progress.csv` row, keep the last and best checkpoints.
pub struct Recorder {
    log: ProgressLog,
    ckpt_dir: PathBuf,
    pub header: Header,
    /// The checkpoints' [`checkpoint::KERNELS_KEY`] entry: this process's family, after those
    /// of the run's earlier processes when it was resumed.
    kernels: String,
    /// The checkpoints' [`checkpoint::THREADS_KEY`] entry, likewise.
    threads: String,
    start: Instant,
    best_tar: f64,
    last_tar: f64,
    last_fluct: f64,
    /// The shutdown warning was printed (once per process).
    warned_shutdown: bool,
    /// Consecutive evaluations, since updates began, whose sensitivity was below the bound.
    insensitive_evals: u32,
}

impl Recorder {
    /// `metric_names`: the update metrics' columns; `stateless`: also evaluate with the
    /// recurrent state zeroed every step (nets with a state). Writes nothing yet.
    pub fn new(
        dir: &Path,
        metric_names: Vec<&'static str>,
        header: Header,
        stateless: bool,
    ) -> Self {
        Recorder {
            log: ProgressLog::new(dir, metric_names, stateless),
            ckpt_dir: dir.join(CHECKPOINT_DIR),
            header,
            kernels: matmul_kernels().to_string(),
            threads: compute_threads().to_string(),
            start: Instant::now(),
            best_tar: f64::NEG_INFINITY,
            last_tar: f64::NAN,
            last_fluct: f64::NAN,
            warned_shutdown: false,
            insensitive_evals: 0,
        }
    }

    /// Create the checkpoint directory (a fresh run).
    pub fn create_dir(&self) -> Result<()> {
        std::fs::create_dir_all(&self.ckpt_dir).map_err(|source| Error::Write {
            path: self.ckpt_dir.clone(),
            source,
        })
    }

    /// Continue an interrupted run: its rows up to `step`, its best TAR, its clock, and the
    /// kernel families and thread counts that trained it (`trained_on`: its checkpoint's
    /// entries). `due` as [`ProgressLog::resume`].
    pub fn resume(
        &mut self,
        step: u64,
        due: EvalsDue,
        best_tar: f64,
        wall_s: f64,
        trained_on: (Option<&str>, Option<&str>),
    ) -> Result<()> {
        self.log.resume(step, due)?;
        let (kernels, threads) = trained_on;
        self.kernels = checkpoint::kernel_history(kernels, matmul_kernels());
        self.threads = checkpoint::kernel_history(threads, &compute_threads().to_string());
        self.best_tar = best_tar;
        self.start = Instant::now()
            .checked_sub(Duration::from_secs_f64(wall_s.max(0.0)))
            .unwrap_or_else(Instant::now);
        Ok(())
    }

    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    pub fn best_tar(&self) -> f64 {
        self.best_tar
    }

    /// TAR and fluctuation of the latest evaluation (NaN before the first).
    pub fn last_tar(&self) -> f64 {
        self.last_tar
    }

    pub fn last_fluct(&self) -> f64 {
        self.last_fluct
    }

    /// The metadata every checkpoint of the run carries beside its header.
    fn meta(&self) -> HashMap<String, String> {
        HashMap::from([
            (checkpoint::KERNELS_KEY.to_string(), self.kernels.clone()),
            (checkpoint::THREADS_KEY.to_string(), self.threads.clone()),
        ])
    }

    pub fn checkpoint_dir(&self) -> &Path {
        &self.ckpt_dir
    }

    /// Write `last.safetensors` at `step` with the loop's resume state (JSON) in its metadata.
    pub fn save_last(
        &mut self,
        step: u64,
        tensors: &HashMap<String, Tensor>,
        resume: &str,
    ) -> Result<PathBuf> {
        self.header.step = step;
        let path = self.ckpt_dir.join("last.safetensors");
        let mut meta = self.meta();
        meta.insert("resume".to_string(), resume.to_string());
        checkpoint::save_with_meta(&path, &self.header, tensors, &meta)?;
        Ok(path)
    }

    /// Evaluate `actor`, write the row and, on a new best TAR, `best.safetensors` (`tensors` is
    /// every tensor of the run). `last.safetensors` is the loop's, see [`Recorder::save_last`].
    pub fn evaluate(
        &mut self,
        sc: &Scenario,
        c: &Counters,
        metrics: &Metrics,
        actor: &dyn Actor,
        tensors: &HashMap<String, Tensor>,
        eval_env: &mut NoisyEnv,
    ) -> Result<()> {
        let mut probe = SensitivityProbe::new(eval_env.obs_dim(), actor.state_dim());
        let ev = probed_evaluation(sc, actor, eval_env, &mut probe)?;
        if !ev.tar.is_finite() {
            return Err(Error::Diverged(format!(
                "the evaluation return became {} at step {}; the last good checkpoint is in {}",
                ev.tar,
                c.step,
                self.ckpt_dir.display()
            )));
        }
        let mut row = self.counter_fields(c);
        // By name, in the header's order.
        let names = &self.log.metric_names;
        row.extend(
            names
                .iter()
                .map(|n| fmt(metrics.get(n).unwrap_or(f64::NAN))),
        );
        row.extend(eval_fields(&ev));
        let sensitivity = probe.sensitivity(actor, sub_seed(sc.seed, SEED_EVAL_PROBE))?;
        if self.log.sensitivity {
            row.push(fmt(sensitivity));
        }
        self.warn_on_shutdown(sc, c, sensitivity);
        if self.log.stateless {
            // The same episodes (seeds), so the two columns differ only by the state protocol.
            row.extend(eval_fields(&seeded_evaluation(sc, actor, eval_env, false)?));
        }
        // The row first: a crash before the checkpoints are written resumes from the previous
        // checkpoint, which drops this row and evaluates again; never the other way round.
        self.log.push(&row)?;
        self.header.step = c.step;
        if ev.tar > self.best_tar {
            self.best_tar = ev.tar;
            let path = self.ckpt_dir.join("best.safetensors");
            checkpoint::save_with_meta(&path, &self.header, tensors, &self.meta())?;
        }
        self.last_tar = ev.tar;
        self.last_fluct = ev.fluct;
        Ok(())
    }

    /// Say once, on stderr, that the actor has stopped reading its observation, and what to
    /// change: when two evaluations in a row measure it, once updates have begun. A freshly
    /// initialised SmODE actor reads its input only weakly, and what the warning is about is
    /// what training did to it; on Walker2d one seed at Table 11's λ passes below the bound
    /// for a single evaluation and recovers (docs/metrics.md). Printed under `--quiet` too: it
    /// says the run is failing, not how far it is.
    fn warn_on_shutdown(&mut self, sc: &Scenario, c: &Counters, sensitivity: f64) {
        // NaN (no step measured) is no evidence either way.
        let below = c.updates > 0 && sensitivity < SHUTDOWN_SENSITIVITY;
        self.insensitive_evals = if below { self.insensitive_evals + 1 } else { 0 };
        if self.warned_shutdown || self.insensitive_evals < SHUTDOWN_EVALS {
            return;
        }
        let step = c.step;
        self.warned_shutdown = true;
        eprintln!(
            "smode: warning: at step {step} the {} actor stopped reading its observation (observation sensitivity {sensitivity:.2e} < {SHUTDOWN_SENSITIVITY:.0e} at {SHUTDOWN_EVALS} evaluations in a row: its action is the same whatever it observes; column {SENSITIVITY_COLUMN} of progress.csv); {}",
            sc.net,
            shutdown_advice(sc.net)
        );
    }

    fn counter_fields(&self, c: &Counters) -> Vec<String> {
        vec![
            c.step.to_string(),
            format!("{:.3}", self.start.elapsed().as_secs_f64()),
            c.updates.to_string(),
            c.episodes.to_string(),
            c.faults.to_string(),
            fmt(c.last_return),
        ]
    }
}

/// [`seeded_evaluation`] with the state carried, recording what the actor read in `probe`.
fn probed_evaluation(
    sc: &Scenario,
    actor: &dyn Actor,
    eval_env: &mut NoisyEnv,
    probe: &mut SensitivityProbe,
) -> Result<Evaluation> {
    let mut rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
    eval_env.reseed_noise(sub_seed(sc.seed, SEED_EVAL_NOISE));
    evaluate_probed(actor, eval_env, sc.eval.episodes, &mut rng, probe)
}

/// The run's evaluation episodes (the same seeds every time), with the recurrent state carried
/// or, `carry = false`, zeroed every step.
fn seeded_evaluation(
    sc: &Scenario,
    actor: &dyn Actor,
    eval_env: &mut NoisyEnv,
    carry: bool,
) -> Result<Evaluation> {
    let mut rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
    eval_env.reseed_noise(sub_seed(sc.seed, SEED_EVAL_NOISE));
    evaluate_with(actor, eval_env, sc.eval.episodes, &mut rng, carry)
}

#[cfg(test)]
mod tests {
    use super::EvalsDue;

    #[test]
    fn every_multiple_of_the_interval_needs_a_row() {
        let one = EvalsDue {
            interval: 100,
            stride: 1,
        };
        assert_eq!(one.missing(250, &[100, 200]), None);
        assert_eq!(one.missing(250, &[200]), Some(100));
        assert_eq!(one.missing(250, &[100]), Some(200));
        assert_eq!(one.missing(250, &[]), Some(100));
        // A row off the multiples (a budget's end) answers none of them.
        assert_eq!(one.missing(250, &[100, 150]), Some(200));
        assert_eq!(one.missing(99, &[]), None);
        // With several environments the evaluation lands up to a stride past the multiple,
        // and one evaluation can answer two multiples.
        let three = EvalsDue {
            interval: 100,
            stride: 3,
        };
        assert_eq!(three.missing(201, &[102, 201]), None);
        assert_eq!(three.missing(201, &[103, 201]), Some(100));
        let wide = EvalsDue {
            interval: 2,
            stride: 4,
        };
        assert_eq!(wide.missing(8, &[4, 8]), None);
        let never = EvalsDue {
            interval: 0,
            stride: 1,
        };
        assert_eq!(never.missing(1000, &[]), None);
    }
}
