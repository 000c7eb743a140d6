//! Checkpoints: a safetensors file of every tensor (parameters, spectral-norm buffers,
//! optimiser moments) whose metadata header names the env, net, algorithm and dimensions, so a
//! mismatched load fails with a message instead of garbage.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;

use crate::rundir::write_atomic;
use crate::{Error, Result};

pub const FORMAT: &str = "smode-checkpoint-1";

#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub env: String,
    pub net: String,
    pub algo: String,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub step: u64,
}

impl Header {
    fn to_map(&self) -> HashMap<String, String> {
        HashMap::from([
            ("format".into(), FORMAT.into()),
            ("smode_version".into(), env!("CARGO_PKG_VERSION").into()),
            ("mujoco_version".into(), "3.17.0".into()),
            ("env".into(), self.env.clone()),
            ("net".into(), self.net.clone()),
            ("algo".into(), self.algo.clone()),
            ("obs_dim".into(), self.obs_dim.to_string()),
            ("act_dim".into(), self.act_dim.to_string()),
            ("step".into(), self.step.to_string()),
        ])
    }
}

pub fn save(path: &Path, header: &Header, tensors: &HashMap<String, Tensor>) -> Result<()> {
    let mut names: Vec<&String> = tensors.keys().collect();
    names.sort();
    let mut views = Vec::with_capacity(names.len());
    for n in names {
        let t = tensors[n].to_dtype(DType::F32)?.flatten_all()?;
        let bytes: Vec<u8> = t
            .to_vec1::<f32>()?
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        views.push((n.clone(), tensors[n].dims().to_vec(), bytes));
    }
    let st: Vec<(String, safetensors::tensor::TensorView)> = views
        .iter()
        .map(|(n, shape, bytes)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                    .expect("consistent view"),
            )
        })
        .collect();
    let bytes =
        safetensors::serialize(st, Some(header.to_map())).map_err(|e| Error::Checkpoint {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    write_atomic(path, &bytes)
}

pub struct Loaded {
    pub meta: HashMap<String, String>,
    pub tensors: HashMap<String, Tensor>,
}

pub fn load(path: &Path) -> Result<Loaded> {
    let cerr = |msg: String| Error::Checkpoint {
        path: path.to_path_buf(),
        msg,
    };
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let (_, md) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| {
        cerr(format!(
            "not a readable safetensors file ({e}); it may be truncated or corrupted"
        ))
    })?;
    let meta = md.metadata().clone().unwrap_or_default();
    if meta.get("format").map(String::as_str) != Some(FORMAT) {
        return Err(cerr("not an smode checkpoint (no smode header)".into()));
    }
    let st = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| cerr(format!("corrupted tensor data ({e})")))?;
    let mut tensors = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(cerr(format!(
                "tensor {name} is {:?}, expected F32",
                view.dtype()
            )));
        }
        let data: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let t = Tensor::from_vec(data, view.shape(), &Device::Cpu)?;
        if t.flatten_all()?
            .to_vec1::<f32>()?
            .iter()
            .any(|v| !v.is_finite())
        {
            return Err(cerr(format!(
                "tensor {name} holds NaN or inf; the run had diverged"
            )));
        }
        tensors.insert(name, t);
    }
    Ok(Loaded { meta, tensors })
}

/// Check the header against what the caller is about to build.
pub fn check_header(
    path: &Path,
    meta: &HashMap<String, String>,
    want: &[(&str, String)],
) -> Result<()> {
    for (k, v) in want {
        let got = meta.get(*k).cloned().unwrap_or_default();
        if &got != v {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                msg: format!("was made for {k} = {got}, but this run has {k} = {v}"),
            });
        }
    }
    Ok(())
}

/// Copy the tensors whose names start with `prefix` into the matching variables of `vars`.
/// Every variable must be present with the same shape.
pub fn load_into(
    path: &Path,
    vars: &VarMap,
    tensors: &HashMap<String, Tensor>,
    prefix: &str,
) -> Result<()> {
    let data = vars.data().lock().expect("varmap lock");
    let mut names: Vec<&String> = data.keys().filter(|k| k.starts_with(prefix)).collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let Some(t) = tensors.get(name) else {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                msg: format!("lacks tensor {name}; it was made by another network"),
            });
        };
        if t.dims() != var.dims() {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                msg: format!(
                    "tensor {name} has shape {:?} in the checkpoint but {:?} in the network",
                    t.dims(),
                    var.dims()
                ),
            });
        }
        var.set(&t.to_dtype(var.dtype())?)?;
    }
    Ok(())
}

/// A trained policy read back from a run directory.
pub struct TrainedRun {
    pub dir: std::path::PathBuf,
    pub scenario: crate::scenario::Scenario,
    pub actor: Box<dyn crate::nets::Actor>,
    pub header: HashMap<String, String>,
    _vars: VarMap,
}

/// The head each algorithm trains its actor with.
pub fn head_for(algo: &str) -> crate::nets::Head {
    match algo {
        "dsac" | "sac" => crate::nets::Head::Gaussian,
        _ => crate::nets::Head::Deterministic,
    }
}

/// Load `<dir>/config.yaml` and `<dir>/checkpoints/<which>.safetensors` into a fresh actor.
pub fn load_run(dir: &Path, which: &str) -> Result<TrainedRun> {
    if which != "last" && which != "best" {
        return Err(Error::config(format!(
            "--checkpoint {which}: use last or best"
        )));
    }
    if !dir.is_dir() {
        return Err(Error::config(format!(
            "run directory {} does not exist; pass --run <dir> of a trained run",
            dir.display()
        )));
    }
    let cfg_path = dir.join(crate::rundir::CONFIG_FILE);
    if !cfg_path.is_file() {
        return Err(Error::config(format!(
            "{} has no {}; it is not an smode run directory",
            dir.display(),
            crate::rundir::CONFIG_FILE
        )));
    }
    let scenario = crate::scenario::Scenario::load(Some(&cfg_path), &[])?;
    let path = dir
        .join(crate::rundir::CHECKPOINT_DIR)
        .join(format!("{which}.safetensors"));
    if !path.is_file() {
        return Err(Error::config(format!(
            "{} is missing; the run has not reached its first evaluation yet",
            path.display()
        )));
    }
    let loaded = load(&path)?;
    let env = crate::envs::make_env(&scenario.env, &scenario.env_config)?;
    let algo = crate::algos::canonical_algo(scenario.algo_name())?;
    check_header(
        &path,
        &loaded.meta,
        &[
            ("env", scenario.env.clone()),
            ("net", scenario.net.clone()),
            ("algo", algo.to_string()),
            ("obs_dim", env.obs_dim().to_string()),
            ("act_dim", env.act_dim().to_string()),
        ],
    )?;
    let vars = VarMap::new();
    let vb = crate::params::seeded_var_builder(&vars, 0, DType::F32);
    let actor = crate::nets::build_actor(
        &scenario.net,
        &scenario.nets,
        env.obs_dim(),
        env.act_dim(),
        head_for(algo),
        vb.pp("actor"),
    )?;
    load_into(&path, &vars, &loaded.tensors, "actor.")?;
    Ok(TrainedRun {
        dir: dir.to_path_buf(),
        scenario,
        actor,
        header: loaded.meta,
        _vars: vars,
    })
}
