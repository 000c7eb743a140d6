//! The note a continued run prints when the matrix kernels that trained its checkpoint are not
//! this machine's: the run goes on correctly, only not bit for bit as it would have there
//! (docs/reliability.md, "Same seed, same numbers"). `smode train --resume` and the grid runs
//! that `smode ablate` continues print the same line.

use std::path::Path;

/// The note for a run in `dir` continued from `step`, whose checkpoint records the kernel
/// families `history` (`a;b` for a run already continued elsewhere; `None`: not recorded),
/// or `None` where the last of them is this machine's.
pub fn on_resume(dir: &Path, step: u64, history: Option<&str>) -> Option<String> {
    let here = smode::nets::kernels::matmul_kernels();
    match history.and_then(|k| k.rsplit(';').next()) {
        Some(last) if last == here => None,
        Some(last) => Some(format!(
            "smode: note: {} was trained up to step {step} on {last} matrix kernels and continues on {here}, so it will not match a run trained on one of them bit for bit (docs/reliability.md)",
            dir.display()
        )),
        None => Some(format!(
            "smode: note: {}'s checkpoint (step {step}) does not record its matrix kernels (an older smode); it continues on {here}, and matches an uninterrupted run bit for bit only if those trained it (docs/reliability.md)",
            dir.display()
        )),
    }
}
