//! Command-line interface (clap derive). Only subcommands that work are listed.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use smode::ablation::{Launcher, What};
use smode::algos::AlgoKind;
use smode::envs::mujoco::Task;
use smode::envs::{EnvKind, LevelArg, NoiseKind};
use smode::kind::KindParser;
use smode::nets::NetKind;

#[derive(Parser, Debug)]
#[command(
    name = "smode",
    version,
    about = "Train and evaluate smooth RL policies (SmODE, LTC, LipsNet, MLP) under observation noise"
)]
pub struct Cli {
    /// Random seed. train: the run's (weights, environment, noise, replay), overriding the
    /// scenario's; eval and fluctuation: the evaluated episodes' (a `-seed<N>` folder), not the
    /// run's own.
    #[arg(long, global = true)]
    pub seed: Option<u64>,
    /// Directory that holds run directories (default: runs); for `rollout`, the trace CSV to write.
    #[arg(long, global = true)]
    pub out: Option<PathBuf>,
    /// No progress output.
    #[arg(long, global = true)]
    pub quiet: bool,
    /// Compute threads of the fused kernels (candle itself stays on one; small networks run
    /// fastest on one).
    #[arg(long, global = true, default_value_t = 1)]
    pub threads: usize,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train a policy; writes runs/<name>/ with config.yaml, progress.csv and checkpoints.
    Train(TrainArgs),
    /// Evaluate a trained run; writes eval.csv and episodes.csv.
    Eval(EvalArgs),
    /// Run the paper's ablations: a grid of variants x noise levels x seeds; writes ablation.csv,
    /// summary.md and ablation.png.
    Ablate(AblateArgs),
    /// Roll trained policies under observation noise: per-step traces, fluctuation ratio and
    /// high-frequency share per episode, and a figure of actions over time (runs overlaid).
    Fluctuation(FluctuationArgs),
    /// Replay an action sequence on a MuJoCo task from a given state; writes a per-step trace.
    Rollout(RolloutArgs),
    /// Draw training curves (eval TAR and fluctuation against steps) of one or more runs.
    Plot(PlotArgs),
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run directory (repeat to overlay several runs).
    #[arg(long, required = true)]
    pub run: Vec<PathBuf>,
    /// Figure path (default: <run>/progress.png for one run; required for several).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Leave out the state-zeroed evaluation curves of SmODE/LTC runs (drawn by default, as
    /// training draws them in progress.png).
    #[arg(long)]
    pub carried_only: bool,
}

#[derive(Args, Debug)]
pub struct AblateArgs {
    /// Task of the grid: lqr (regularisers, spectral-norm, smoothing), vehicle-dlc (nets, paper
    /// Table 1; smoothing), walker2d or humanoid (spectral-norm), any MuJoCo task (smoothing);
    /// default: the grid file's env, else lqr.
    #[arg(long, value_parser = KindParser::<EnvKind>::new())]
    pub env: Option<EnvKind>,
    /// regularisers (paper Fig. 3), spectral-norm (paper Table 4), nets (paper Table 1: MLP,
    /// SmODE, LipsNet, LTC), table3, td3, or smoothing (the MLP plain, with CAPS or Grad-CAPS,
    /// with action or observation filters, with INFADP's loop charges; LipsNet, LipsNet++,
    /// SmODE, SmODE with both loop charges; with the return–smoothness front); default: the grid
    /// file's what, else regularisers.
    #[arg(long, value_parser = KindParser::<What>::new())]
    pub what: Option<What>,
    /// Grid file (default: the built-in grid of --env and --what, e.g.
    /// scenarios/ablation-lqr.yaml, scenarios/table1-vehicle.yaml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Parallel runs (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Seeds per cell (overrides the grid file).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Noise levels, comma-separated: numbers, or level1/level2 (each run's task's own levels;
    /// overrides the grid file).
    #[arg(long, value_delimiter = ',', value_parser = grid_level, allow_negative_numbers = true)]
    pub levels: Option<Vec<LevelArg>>,
    /// Only these variants, comma-separated, e.g. mlp,smode (overrides the grid file).
    #[arg(long, value_delimiter = ',')]
    pub variants: Option<Vec<String>>,
    /// Environment steps per run (overrides the grid file).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Evaluation episodes per run (overrides the grid file).
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Where the cells run: here (`local`, `--jobs` at a time) or as a Slurm array job
    /// (`slurm`: writes plan.json and an sbatch script into the grid's directory and submits
    /// the unfinished cells). Default: local, or, for a grid directory submitted to Slurm,
    /// collect the finished cells without running any (docs/cluster.md).
    #[arg(long, value_parser = KindParser::<Launcher>::new())]
    pub launcher: Option<Launcher>,
    /// Slurm: at most this many cells at once (the array's `%MAX`) [default: 16].
    #[arg(long)]
    pub max_parallel: Option<usize>,
    /// Slurm: an extra sbatch option, e.g. --slurm-opt=--partition=cpu (repeatable; the grid
    /// file's `slurm:` list comes first).
    #[arg(long = "slurm-opt", value_name = "OPT", allow_hyphen_values = true)]
    pub slurm_opt: Vec<String>,
    /// Slurm: seconds of SIGTERM warning before a time limit or preemption kills a cell; the
    /// cell checkpoints and a requeued or resubmitted cell continues from there [default: 120].
    #[arg(long)]
    pub slurm_warning: Option<u64>,
    /// Run only cell I of the grid's plan (what each Slurm array task runs).
    #[arg(long, value_name = "I")]
    pub cell: Option<usize>,
}

#[derive(Args, Debug)]
pub struct FluctuationArgs {
    /// Run directory (repeat to overlay several runs in the figure).
    #[arg(long, required = true)]
    pub run: Vec<PathBuf>,
    /// Observation noise level: a number, or level1/level2 (the run's task's defaults; default:
    /// each run's own).
    #[arg(long, value_name = "L|level1|level2", allow_negative_numbers = true)]
    pub noise: Option<String>,
    /// Observation noise kind (default: each run's own).
    #[arg(long, value_parser = KindParser::<NoiseKind>::new())]
    pub noise_kind: Option<NoiseKind>,
    /// Episodes per run.
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// High-frequency cutoff in cycles per step (Nyquist 0.5).
    #[arg(long, default_value_t = 0.1)]
    pub cutoff: f64,
    /// Which true-state component to plot beside the actions (default: the task's own, e.g.
    /// the lateral velocity for the vehicle tasks as in the paper's Fig. 2, else 0).
    #[arg(long)]
    pub state_index: Option<usize>,
    /// Overlay the noise-free MPC baseline from the same initial states (tasks with a
    /// differentiable model: vehicle-dlc, vehicle-sine, lqr), as the paper's Fig. 2.
    #[arg(long)]
    pub mpc: bool,
    /// Figure path (default: <first run>/fluctuation/<kind>-<level>/fluctuation.png).
    #[arg(long)]
    pub figure: Option<PathBuf>,
    /// Which checkpoint: last or best.
    #[arg(long, default_value = "last")]
    pub checkpoint: String,
    /// Also trace every run through an action low-pass filter with this β in [0, 1), as
    /// `smode eval --action-filter` (each run then appears twice: as trained and filtered).
    #[arg(long, value_name = "BETA", allow_negative_numbers = true)]
    pub action_filter: Option<f64>,
    /// Also trace every run through an observation low-pass filter with this β in [0, 1).
    #[arg(long, value_name = "BETA", allow_negative_numbers = true)]
    pub obs_filter: Option<f64>,
    /// Also measure each run's noise response over K lags: how the action k = 0..K steps later
    /// moves with one perturbed observation, and the jitter factor (1 for a memoryless policy,
    /// below 1 when its memory filters; docs/metrics.md). Writes noise-response.csv and
    /// noise-response-summary.csv beside the trace.
    #[arg(long, value_name = "K")]
    pub response_lags: Option<usize>,
    /// With --response-lags: also the closed-loop response, each perturbed copy of the policy
    /// driving its own copy of the task, so the plant's feedback is in it (docs/metrics.md).
    /// Writes closed-loop-response.csv and closed-loop-response-summary.csv beside the trace.
    #[arg(long, requires = "response_lags")]
    pub closed_loop: bool,
}

#[derive(Args, Debug)]
pub struct RolloutArgs {
    /// MuJoCo task (or its Gymnasium id, such as Walker2d-v5).
    #[arg(long, value_parser = KindParser::<Task>::new())]
    pub env: Task,
    /// JSON file {"qpos": [...], "qvel": [...]}: the full MuJoCo state to start from.
    #[arg(long)]
    pub init_state: PathBuf,
    /// CSV of actions, one row per step, act_dim columns in the task's own units, no header.
    #[arg(long)]
    pub actions: PathBuf,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Scenario YAML holding every setting; flags below override it.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Task (default: the scenario's, else lqr). MuJoCo tasks also take their Gymnasium id.
    #[arg(long, value_parser = KindParser::<EnvKind>::new())]
    pub env: Option<EnvKind>,
    /// Actor network.
    #[arg(long, value_parser = KindParser::<NetKind>::new())]
    pub net: Option<NetKind>,
    /// Algorithm (default: the task's own: infadp for lqr and the vehicle tasks, dsac for MuJoCo).
    #[arg(long, value_parser = KindParser::<AlgoKind>::new())]
    pub algo: Option<AlgoKind>,
    /// Environment steps to train for.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Observation noise level (std for gaussian, half-width for uniform): a number, or
    /// level1/level2, the task's two default levels (docs/envs.md).
    #[arg(long, value_name = "L|level1|level2", allow_negative_numbers = true)]
    pub noise: Option<String>,
    /// Observation noise kind.
    #[arg(long, value_parser = KindParser::<NoiseKind>::new())]
    pub noise_kind: Option<NoiseKind>,
    /// Override any scenario value: --set infadp.actor_lr=3e-4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory name (default: <env>-<net>-s<seed>-<UTC time>).
    #[arg(long)]
    pub name: Option<String>,
    /// Environments stepped in parallel on worker threads (each iteration steps all of them).
    #[arg(long, value_name = "N")]
    pub num_envs: Option<usize>,
    /// Continue the run in this directory from its last checkpoint (only --steps may change).
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// Save the replay buffer with every checkpoint, so a resumed run is bit-identical to an
    /// uninterrupted one (costs disk: about 4 bytes per stored number). A resumed run keeps
    /// saving it when the checkpoint it continues from has one, with or without this flag.
    #[arg(long)]
    pub save_buffer: bool,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Run directory (default: the newest run under --out).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Observation noise level: a number, or level1/level2 (the run's task's defaults; default:
    /// the run's own).
    #[arg(long, value_name = "L|level1|level2", allow_negative_numbers = true)]
    pub noise: Option<String>,
    /// Observation noise kind (default: the run's own).
    #[arg(long, value_parser = KindParser::<NoiseKind>::new())]
    pub noise_kind: Option<NoiseKind>,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Which checkpoint: last or best.
    #[arg(long, default_value = "last")]
    pub checkpoint: String,
    /// Zero the ODE state at every step (SmODE, LTC) instead of carrying it between steps: the
    /// memoryless policy that zero-state updates train (`actor_state: zero`, `rollout_state:
    /// zero`). Results go to eval/<noise>-stateless/.
    #[arg(long)]
    pub stateless: bool,
    /// Low-pass filter on the policy's actions at deployment, a_t = β·a_{t−1} + (1−β)·π(o_t),
    /// β in [0, 1) (the "just filter it" baseline; docs/metrics.md). Results go to
    /// eval/<noise>-afilter<β>/.
    #[arg(long, value_name = "BETA", allow_negative_numbers = true)]
    pub action_filter: Option<f64>,
    /// Low-pass filter on the (noisy) observations before the policy reads them,
    /// ō_t = β·ō_{t−1} + (1−β)·o_t, β in [0, 1). Results go to eval/<noise>-ofilter<β>/.
    #[arg(long, value_name = "BETA", allow_negative_numbers = true)]
    pub obs_filter: Option<f64>,
    /// Evaluate a controller instead of a trained run: `mpc` (receding-horizon control on the
    /// task's model with noise-free observations, as the paper's baseline; needs --env).
    #[arg(long)]
    pub controller: Option<String>,
    /// Task for --controller (one with a model: lqr, vehicle-dlc, vehicle-sine).
    #[arg(long, value_parser = KindParser::<EnvKind>::new())]
    pub env: Option<EnvKind>,
}

/// A grid level as typed: a name, or any number (the grid's validation rejects a negative or
/// non-finite one, blaming the command line, as it does the grid file's).
fn grid_level(s: &str) -> Result<LevelArg, String> {
    match s.trim().parse::<f64>() {
        Ok(x) => Ok(LevelArg::Value(x)),
        Err(_) => LevelArg::parse(s),
    }
}

impl Cli {
    /// The directory that holds run directories.
    pub fn runs_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from("runs"))
    }
}
