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
    save_with_meta(path, header, tensors, &HashMap::new())
}

/// [`save`] with extra metadata entries (strings, so f64 values survive exactly: the training
/// loop keeps its resume state there, see `trainer`). Header keys win over `extra`.
pub fn save_with_meta(
    path: &Path,
    header: &Header,
    tensors: &HashMap<String, Tensor>,
    extra: &HashMap<String, String>,
) -> Result<()> {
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
    let mut meta = extra.clone();
    meta.extend(header.to_map());
    let sum = checksum(
        &meta,
        views
            .iter()
            .map(|(n, shape, bytes)| (n.as_str(), "F32", shape.as_slice(), bytes.as_slice())),
    );
    meta.insert(CHECKSUM_KEY.into(), sum);
    let bytes = safetensors::serialize(st, Some(meta)).map_err(|e| Error::Checkpoint {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    write_atomic(path, &bytes)
}

/// Metadata key of the matrix-kernel families a run was trained on, in the order they were used
/// ("AVX-512", or "AVX2+FMA;AVX-512" for a run resumed on another machine, its last entry the
/// family of the latest stretch; `;` so that a CSV column can hold the list unquoted): gemm picks its
/// kernels by CPU, and they sum in different orders, so a seed reproduces a run bit for bit only
/// on the families it names (docs/reliability.md, "Same seed, same numbers").
pub const KERNELS_KEY: &str = "matmul_kernels";

/// Metadata key of the compute-thread counts (`--threads`) a run was trained with, listed as
/// [`KERNELS_KEY`] lists families ("2", or "2;1" for a run resumed with one thread): the fused
/// kernels split their sums by thread, so a seed reproduces a run bit for bit only at the same
/// count (docs/reliability.md, "Same seed, same numbers").
pub const THREADS_KEY: &str = "compute_threads";

/// The [`KERNELS_KEY`] (or [`THREADS_KEY`]) entry of a run continued on `now` after `earlier` (`None`: a checkpoint
/// that did not record it, named "unrecorded").
pub fn kernel_history(earlier: Option<&str>, now: &str) -> String {
    let mut families: Vec<&str> = match earlier {
        Some(e) => e.split(';').filter(|f| !f.is_empty()).collect(),
        None => vec!["unrecorded"],
    };
    if families.last() != Some(&now) {
        families.push(now);
    }
    families.join(";")
}

/// Metadata key of the integrity checksum. Checkpoints written before it existed lack it and
/// load unchecked.
pub const CHECKSUM_KEY: &str = "checksum";
const CHECKSUM_ALGO: &str = "fnv1a64";

/// 64-bit FNV-1a. Not cryptographic: it guards against torn writes and flipped bits, not against
/// someone forging a checkpoint, and it needs no dependency.
struct Fnv1a64(u64);

impl Fnv1a64 {
    fn new() -> Self {
        Fnv1a64(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// Length-prefixed, so that moving bytes from one field to the next changes the hash.
    fn field(&mut self, b: &[u8]) {
        self.bytes(&(b.len() as u64).to_le_bytes());
        self.bytes(b);
    }
}

/// Checksum over every metadata entry but the checksum itself and every tensor (name, dtype,
/// shape, bytes), both in sorted order so it does not depend on the file's layout.
fn checksum<'a>(
    meta: &HashMap<String, String>,
    tensors: impl Iterator<Item = (&'a str, &'a str, &'a [usize], &'a [u8])>,
) -> String {
    let mut h = Fnv1a64::new();
    let mut keys: Vec<&String> = meta.keys().filter(|k| *k != CHECKSUM_KEY).collect();
    keys.sort();
    for k in keys {
        h.field(k.as_bytes());
        h.field(meta[k].as_bytes());
    }
    let mut ts: Vec<_> = tensors.collect();
    ts.sort_by(|a, b| a.0.cmp(b.0));
    for (name, dtype, shape, data) in ts {
        h.field(name.as_bytes());
        h.field(dtype.as_bytes());
        h.bytes(&(shape.len() as u64).to_le_bytes());
        for d in shape {
            h.bytes(&(*d as u64).to_le_bytes());
        }
        h.field(data);
    }
    format!("{CHECKSUM_ALGO}:{:016x}", h.0)
}

fn corrupted(path: &Path, what: String) -> Error {
    Error::Corrupted {
        path: path.to_path_buf(),
        what,
    }
}

/// Parse the file and check its checksum where it has one: truncated, torn or edited bytes give
/// [`Error::Corrupted`] before anything reads the header's values or the tensors.
fn parse_verified<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<(HashMap<String, String>, safetensors::SafeTensors<'a>)> {
    let (_, md) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| {
        corrupted(
            path,
            format!("truncated or corrupted (not a readable safetensors file: {e})"),
        )
    })?;
    let meta = md.metadata().clone().unwrap_or_default();
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| {
        corrupted(
            path,
            format!("truncated or corrupted (not a readable safetensors file: {e})"),
        )
    })?;
    if let Some(stored) = meta.get(CHECKSUM_KEY) {
        let views = st.tensors();
        let dtypes: Vec<String> = views
            .iter()
            .map(|(_, v)| format!("{:?}", v.dtype()))
            .collect();
        let got = checksum(
            &meta,
            views
                .iter()
                .zip(&dtypes)
                .map(|((n, v), d)| (n.as_str(), d.as_str(), v.shape(), v.data())),
        );
        if &got != stored {
            return Err(corrupted(path, "corrupted (checksum mismatch)".into()));
        }
    }
    Ok((meta, st))
}

/// Check that the checkpoint at `path` is readable and intact (its checksum matches, where it
/// has one) without building any tensor; returns its metadata header.
pub fn verify(path: &Path) -> Result<HashMap<String, String>> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(parse_verified(path, &bytes)?.0)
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
    let (meta, st) = parse_verified(path, &bytes)?;
    if meta.get("format").map(String::as_str) != Some(FORMAT) {
        return Err(cerr("not an smode checkpoint (no smode header)".into()));
    }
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
                msg: format!(
                    "was made for {k} = {got}, but this run has {k} = {v}: config.yaml and the checkpoint are of two different runs; put back the run's own one, or retrain"
                ),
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
                    "tensor {name} has shape {:?} in the checkpoint but {:?} in the network: the run's config.yaml describes another network than the one trained; restore the config.yaml it was made with, or retrain",
                    t.dims(),
                    var.dims()
                ),
            });
        }
        var.set(&t.to_dtype(var.dtype())?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::kernel_history;

    #[test]
    fn kernel_history_appends_each_change_of_family() {
        assert_eq!(kernel_history(Some("AVX2+FMA"), "AVX2+FMA"), "AVX2+FMA");
        assert_eq!(
            kernel_history(Some("AVX2+FMA"), "AVX-512"),
            "AVX2+FMA;AVX-512"
        );
        assert_eq!(
            kernel_history(Some("AVX2+FMA;AVX-512"), "AVX-512"),
            "AVX2+FMA;AVX-512"
        );
        // Back on the first family: the list says where each stretch ran, and its last entry
        // is the latest.
        assert_eq!(
            kernel_history(Some("AVX2+FMA;AVX-512"), "AVX2+FMA"),
            "AVX2+FMA;AVX-512;AVX2+FMA"
        );
        assert_eq!(kernel_history(None, "AVX-512"), "unrecorded;AVX-512");
        assert_eq!(kernel_history(Some(""), "generic"), "generic");
    }
}
