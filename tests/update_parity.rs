//! One-update parity of the off-policy updates with PyTorch: each fixture of
//! tests/fixtures/parity/ (written by tools/reference/update_parity.py, float64 PyTorch from
//! float32 inputs) holds initial weights, one replay batch, every draw of three updates, and
//! every variable, Adam moment, counter, log α and σ̄ after the first and the third update, with
//! each update's losses. The agent is built with those weights and draws, updated three times on
//! the batch, and every tensor and metric is compared. Cases: SAC, TD3 and DSAC-T with the MLP
//! actor, DSAC-T with the SmODE actor (ODE unfolds, eq. 16 penalty, stored-state start).
//!
//! The kernels run the way this process has them (fused unless SMODE_PLAIN_KERNELS=1);
//! `every_case_with_the_other_kernels` reruns the four cases in a child process switched the
//! other way, so one `cargo test` checks both.
//!
//! Tolerance: |got − want| ≤ 1e-5·|want| + 1e-5·max|want|, the maximum over that tensor (a
//! metric, a scalar, is held to 1e-5 of itself); Adam's second moments are compared as √v, the
//! step's denominator, in the gradient's units (v's relative error is twice the gradient's).
//! The floor is for elements that are small because their terms cancel (a weight that crossed
//! zero, a gradient summed over samples of both signs): they carry an absolute float32 error of
//! the tensor's scale. Measured with the reference itself run in float32 against its float64
//! result: at a floor of 1e-6·max its own float32 run fails SAC's critic moments after three
//! updates (1.34× the tolerance) and SmODE's actor moments (1.21×); at 1e-5·max it passes every
//! tensor with at least 2.7× to spare.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::process::Command;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use smode::algos::dsac::{Dsac, DsacConfig};
use smode::algos::metrics::Metrics;
use smode::algos::offpolicy::OffPolicyAgent;
use smode::algos::replay::Batch;
use smode::algos::sac::{Sac, SacConfig};
use smode::algos::td3::{Td3, Td3Config};
use smode::nets::kernels::fused_enabled;
use smode::nets::{Activation, MlpConfig, NetKind, NetsConfig, SmodeConfig};

const REL: f64 = 1e-5;
const FLOOR: f64 = 1e-5;
const OBS: usize = 4;
const ACT: usize = 2;
const HIDDEN: [usize; 2] = [8, 8];
/// Set in the child process: which kernels it must be running ("fused" or "plain").
const EXPECT_KERNELS: &str = "SMODE_PARITY_EXPECT_KERNELS";
const CASES: [&str; 4] = ["sac_mlp", "td3_mlp", "dsac_mlp", "dsac_smode"];

struct Fixture {
    name: &'static str,
    t: HashMap<String, Tensor>,
}

impl Fixture {
    fn load(name: &'static str) -> Fixture {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/parity")
            .join(format!("{name}.safetensors"));
        let t = candle_core::safetensors::load(&path, &Device::Cpu)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        Fixture { name, t }
    }

    fn get(&self, key: &str) -> &Tensor {
        self.t
            .get(key)
            .unwrap_or_else(|| panic!("{}: fixture lacks {key}", self.name))
    }

    /// The entries under `prefix`, keyed by the rest of their name.
    fn under(&self, prefix: &str) -> HashMap<String, &Tensor> {
        self.t
            .iter()
            .filter_map(|(k, v)| k.strip_prefix(prefix).map(|k| (k.to_string(), v)))
            .collect()
    }

    /// Set every variable of `vars` to the fixture's initial value; the two name sets must match.
    fn load_init(&self, vars: &VarMap) {
        let init = self.under("init.");
        let data = vars.data().lock().unwrap();
        let have: BTreeSet<&String> = data.keys().collect();
        let want: BTreeSet<&String> = init.keys().collect();
        assert_eq!(have, want, "{}: variable names", self.name);
        for (name, var) in data.iter() {
            let t = init[name];
            assert_eq!(t.dims(), var.dims(), "{}: shape of {name}", self.name);
            var.set(&t.to_dtype(DType::F32).unwrap()).unwrap();
        }
    }

    fn batch(&self) -> Batch {
        let b = |k: &str| self.get(&format!("batch.{k}")).clone();
        let n = b("obs").dim(0).unwrap();
        Batch {
            obs: b("obs"),
            state: Tensor::zeros((n, 0), DType::F32, &Device::Cpu).unwrap(),
            act: b("act"),
            rew: b("rew"),
            next_obs: b("next_obs"),
            done: b("done"),
            hid: self.t.get("batch.hid").cloned(),
            next_hid: self.t.get("batch.next_hid").cloned(),
            prev: None,
        }
    }

    /// The draws in the order the updates consume them.
    fn draws(&self) -> Vec<Tensor> {
        let n = self.under("noise.").len();
        (0..n)
            .map(|k| self.get(&format!("noise.{k}")).clone())
            .collect()
    }

    /// Every tensor the agent holds after update `u` against the fixture: the same names, each
    /// within the tolerance. Failures are collected, so one run names every tensor that differs.
    fn check_tensors(&self, u: usize, got: &HashMap<String, Tensor>, bad: &mut Vec<String>) {
        let want = self.under(&format!("after{u}."));
        let have: BTreeSet<&String> = got.keys().collect();
        let expected: BTreeSet<&String> = want.keys().collect();
        assert_eq!(have, expected, "{}: tensors after update {u}", self.name);
        for (name, w) in want {
            let (mut g, mut w) = (values(&got[&name]), values(w));
            if name.ends_with(".adam_v") {
                g.iter_mut().for_each(|x| *x = x.sqrt());
                w.iter_mut().for_each(|x| *x = x.sqrt());
            }
            if let Some(msg) = differs(&g, &w) {
                bad.push(format!("after update {u}: {name}: {msg}"));
            }
        }
    }

    /// The metrics update `u` reported: every metric smode computed (not NaN) is in the
    /// fixture and agrees, and the fixture has no metric smode left out.
    fn check_metrics(&self, u: usize, m: &Metrics, bad: &mut Vec<String>) {
        let want = self.under(&format!("metrics.{u}."));
        let computed: BTreeSet<String> = m
            .iter()
            .filter(|(_, v)| !v.is_nan())
            .map(|(k, _)| k.to_string())
            .collect();
        let expected: BTreeSet<String> = want.keys().cloned().collect();
        assert_eq!(computed, expected, "{}: metrics of update {u}", self.name);
        for (name, w) in want {
            let got = m.get(&name).unwrap();
            let w = values(w)[0];
            if (got - w).abs() > REL * w.abs() {
                bad.push(format!(
                    "update {u}: metric {name}: {got} against {w} (relative {:.2e})",
                    (got - w).abs() / w.abs()
                ));
            }
        }
    }
}

fn values(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

/// None when every element is within REL of itself or FLOOR of the tensor's largest magnitude;
/// otherwise the worst element.
fn differs(got: &[f64], want: &[f64]) -> Option<String> {
    if got.len() != want.len() {
        return Some(format!("{} elements against {}", got.len(), want.len()));
    }
    let scale = want.iter().fold(0f64, |a, w| a.max(w.abs()));
    let mut worst: Option<(f64, usize)> = None;
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let err = (g - w).abs();
        let allowed = REL * w.abs() + FLOOR * scale;
        let (excess, within) = (err / allowed, err <= allowed);
        // A NaN is never within.
        if !within && worst.is_none_or(|(e, _)| excess > e) {
            worst = Some((excess, i));
        }
    }
    worst.map(|(excess, i)| {
        format!(
            "element {i}: {} against {} ({excess:.1}× the tolerance; tensor scale {scale:.3e})",
            got[i], want[i]
        )
    })
}

fn mlp_nets() -> NetsConfig {
    NetsConfig {
        mlp: MlpConfig {
            hidden: HIDDEN.to_vec(),
            activation: Activation::Gelu,
        },
        ..NetsConfig::default()
    }
}

fn kernels() -> &'static str {
    if fused_enabled() { "fused" } else { "plain" }
}

/// The child process checks it runs the kernels the parent switched it to.
fn check_expected_kernels() {
    if let Ok(want) = std::env::var(EXPECT_KERNELS) {
        assert_eq!(kernels(), want, "the child process runs the wrong kernels");
    }
}

/// Three updates on the fixture's batch, checking after the first and the third.
fn run(
    fx: &Fixture,
    mut update: impl FnMut(&Batch) -> Metrics,
    tensors: &dyn Fn() -> HashMap<String, Tensor>,
    left: &dyn Fn() -> Option<usize>,
) {
    let batch = fx.batch();
    let mut bad = Vec::new();
    for u in 1..=3 {
        let m = update(&batch);
        fx.check_metrics(u, &m, &mut bad);
        if u == 1 || u == 3 {
            fx.check_tensors(u, &tensors(), &mut bad);
        }
    }
    assert_eq!(left(), Some(0), "{}: every given draw is consumed", fx.name);
    assert!(
        bad.is_empty(),
        "{} ({} kernels) differs from PyTorch:\n{}",
        fx.name,
        kernels(),
        bad.join("\n")
    );
}

#[test]
fn sac_mlp() {
    check_expected_kernels();
    let fx = Fixture::load("sac_mlp");
    let cfg = SacConfig {
        critic_hidden: HIDDEN.to_vec(),
        ..SacConfig::default()
    };
    let agent = Sac::new(&cfg, NetKind::Mlp, &mlp_nets(), OBS, ACT, 0, 0).unwrap();
    fx.load_init(&agent.vars);
    let agent = std::cell::RefCell::new(agent.with_given_noise(fx.draws()));
    run(
        &fx,
        |b| agent.borrow_mut().update(b).unwrap().named(),
        &|| agent.borrow().tensors().unwrap(),
        &|| agent.borrow().given_noise_left(),
    );
}

#[test]
fn td3_mlp() {
    check_expected_kernels();
    let fx = Fixture::load("td3_mlp");
    let cfg = Td3Config {
        critic_hidden: HIDDEN.to_vec(),
        ..Td3Config::default()
    };
    let agent = Td3::new(&cfg, NetKind::Mlp, &mlp_nets(), OBS, ACT, 0, 0).unwrap();
    fx.load_init(&agent.vars);
    let agent = std::cell::RefCell::new(agent.with_given_noise(fx.draws()));
    run(
        &fx,
        |b| agent.borrow_mut().update(b).unwrap().named(),
        &|| agent.borrow().tensors().unwrap(),
        &|| agent.borrow().given_noise_left(),
    );
}

fn dsac_case(name: &'static str, net: NetKind, nets: NetsConfig) {
    check_expected_kernels();
    let fx = Fixture::load(name);
    let cfg = DsacConfig {
        critic_hidden: vec![8, 8, 8],
        ..DsacConfig::default()
    };
    let agent = Dsac::new(&cfg, net, &nets, OBS, ACT, 0, 0).unwrap();
    fx.load_init(&agent.vars);
    let agent = std::cell::RefCell::new(agent.with_given_noise(fx.draws()));
    run(
        &fx,
        |b| agent.borrow_mut().update(b).unwrap().named(),
        &|| agent.borrow().tensors().unwrap(),
        &|| agent.borrow().given_noise_left(),
    );
    // σ̄ in the f64 the agent keeps, not only its f32 checkpoint copy.
    let want = values(fx.get("after3.dsac.sigma_bar"));
    let got = agent.borrow().sigma_bar().unwrap();
    assert!(
        differs(&got, &want).is_none(),
        "{name}: σ̄ {got:?} against {want:?}"
    );
}

#[test]
fn dsac_mlp() {
    dsac_case("dsac_mlp", NetKind::Mlp, mlp_nets());
}

#[test]
fn dsac_smode() {
    let nets = NetsConfig {
        smode: SmodeConfig {
            input_hidden: HIDDEN.to_vec(),
            neurons: vec![4, 2, 2],
            ..SmodeConfig::default()
        },
        ..NetsConfig::default()
    };
    dsac_case("dsac_smode", NetKind::Smode, nets);
}

/// The four cases again in a child process whose kernels are switched the other way
/// (SMODE_PLAIN_KERNELS is read once per process), so the fused and the plain path are both
/// pinned to PyTorch.
#[test]
fn every_case_with_the_other_kernels() {
    if std::env::var_os(EXPECT_KERNELS).is_some() {
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut cmd = Command::new(exe);
    cmd.args(CASES).arg("--exact").arg("--test-threads=1");
    let other = if fused_enabled() {
        cmd.env("SMODE_PLAIN_KERNELS", "1");
        "plain"
    } else {
        cmd.env_remove("SMODE_PLAIN_KERNELS");
        "fused"
    };
    cmd.env(EXPECT_KERNELS, other);
    let out = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "with the {other} kernels:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("test result: ok. {} passed", CASES.len())),
        "the child ran other tests than the four cases:\n{stdout}"
    );
}
