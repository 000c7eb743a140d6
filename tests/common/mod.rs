//! Helpers shared by the network tests: finite-difference gradient checks in f64.
#![allow(dead_code)]

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::Rng;
use rand_chacha::ChaCha12Rng;
use smode::params::vars_with_prefix;

pub type R<T> = candle_core::Result<T>;

pub fn vals(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

pub fn randn(rng: &mut ChaCha12Rng, shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

pub fn set_elem(var: &Var, i: usize, x: f64) {
    let mut v = vals(var.as_tensor());
    v[i] = x;
    var.set(&Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap())
        .unwrap();
}

/// Compare the backward gradient of `loss` w.r.t. every variable of `map` and every extra
/// variable (inputs) with central finite differences. Returns the number of entries checked.
pub fn grad_check(
    what: &str,
    map: &VarMap,
    extra: &[(&str, &Var)],
    loss: &dyn Fn() -> R<Tensor>,
) -> usize {
    // Spectral-norm vectors are buffers, detached by design.
    let mut vars: Vec<(String, Var)> = vars_with_prefix(map, "")
        .into_iter()
        .filter(|(n, _)| !smode::nets::layers::is_buffer(n))
        .collect();
    for (n, v) in extra {
        vars.push((n.to_string(), (*v).clone()));
    }
    let l = loss().unwrap();
    let grads = l.backward().unwrap();
    let h = 1e-5;
    let mut bad = Vec::new();
    let mut checked = 0;
    let mut nonzero = 0;
    for (name, var) in &vars {
        let g = match grads.get(var.as_tensor()) {
            Some(g) => vals(g),
            None => vec![0.0; var.elem_count()],
        };
        let base = vals(var.as_tensor());
        for i in 0..base.len() {
            set_elem(var, i, base[i] + h);
            let lp = loss().unwrap().to_scalar::<f64>().unwrap();
            set_elem(var, i, base[i] - h);
            let lm = loss().unwrap().to_scalar::<f64>().unwrap();
            set_elem(var, i, base[i]);
            let fd = (lp - lm) / (2.0 * h);
            checked += 1;
            if fd.abs() > 1e-6 {
                nonzero += 1;
            }
            if (g[i] - fd).abs() > 1e-5 * (g[i].abs() + fd.abs()) + 1e-8 {
                bad.push(format!("{name}[{i}]: backward {} vs FD {fd}", g[i]));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{what}: {} of {checked} gradient entries disagree with finite differences:\n{}",
        bad.len(),
        bad.join("\n")
    );
    assert!(nonzero > 0, "{what}: all gradients are zero");
    checked
}

/// Every file and directory under `root`, by path relative to it: a directory maps to `None`, a
/// file to its contents. Two snapshots compare equal exactly when nothing was created, removed
/// or rewritten with other bytes (modification times are deliberately ignored).
pub fn tree_snapshot(
    root: &std::path::Path,
) -> std::collections::BTreeMap<std::path::PathBuf, Option<Vec<u8>>> {
    fn walk(
        root: &std::path::Path,
        d: &std::path::Path,
        m: &mut std::collections::BTreeMap<std::path::PathBuf, Option<Vec<u8>>>,
    ) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap_or(&p).to_path_buf();
            if p.is_dir() {
                m.insert(rel, None);
                walk(root, &p, m);
            } else {
                m.insert(rel, Some(std::fs::read(&p).unwrap_or_default()));
            }
        }
    }
    let mut m = std::collections::BTreeMap::new();
    walk(root, root, &mut m);
    m
}

/// What differs between two [`tree_snapshot`]s, one line per path, for failure messages.
pub fn tree_diff(
    before: &std::collections::BTreeMap<std::path::PathBuf, Option<Vec<u8>>>,
    after: &std::collections::BTreeMap<std::path::PathBuf, Option<Vec<u8>>>,
) -> Vec<String> {
    let mut out = Vec::new();
    for (p, v) in after {
        match before.get(p) {
            None => out.push(format!("created {}", p.display())),
            Some(b) if b != v => out.push(format!("changed {}", p.display())),
            _ => {}
        }
    }
    for p in before.keys() {
        if !after.contains_key(p) {
            out.push(format!("removed {}", p.display()));
        }
    }
    out
}

/// Copy the tree under `from` to `to` (created), files and directories only.
pub fn copy_tree(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if src.is_dir() {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// Run the smode binary with `args` in `cwd`.
pub fn smode(args: &[&str], cwd: &std::path::Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_smode"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run smode")
}

/// Rewrite one metadata entry of the checkpoint at `path`, tensors and the rest as they were
/// (the checksum written anew): a run "trained elsewhere" for the tests of what a resume notes.
pub fn set_checkpoint_entry(path: &std::path::Path, key: &str, value: &str) {
    use smode::checkpoint::{self, Header};
    let loaded = checkpoint::load(path).unwrap();
    let m = &loaded.meta;
    let header = Header {
        env: m["env"].clone(),
        net: m["net"].clone(),
        algo: m["algo"].clone(),
        obs_dim: m["obs_dim"].parse().unwrap(),
        act_dim: m["act_dim"].parse().unwrap(),
        step: m["step"].parse().unwrap(),
    };
    let mut extra = m.clone();
    extra.insert(key.into(), value.into());
    checkpoint::save_with_meta(path, &header, &loaded.tensors, &extra).unwrap();
}
