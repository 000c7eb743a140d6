//! The notes a continued run prints when what trained its checkpoint is not what continues it:
//! other matrix kernels (this machine's CPU) or another compute-thread count (`--threads`). The
//! run goes on correctly, only not bit for bit as it would have (docs/reliability.md, "Same seed,
//! same numbers"). `smode train --resume` and the grid runs that `smode ablate` continues print
//! the same lines.

use std::path::Path;

/// The notes for a run in `dir` continued from `step`, whose checkpoint records the kernel
/// families `kernels` and thread counts `threads` (`a;b` for a run already continued once;
/// `None`: not recorded). Empty where the last of each is this process's. An unrecorded kernel
/// family is noted (it may have been another); an unrecorded thread count is not, since smode
/// recorded families before counts and most such runs were never continued.
pub fn on_resume(
    dir: &Path,
    step: u64,
    kernels: Option<&str>,
    threads: Option<&str>,
) -> Vec<String> {
    let last = |h: Option<&str>| h.and_then(|k| k.rsplit(';').next()).map(str::to_string);
    let mut notes = Vec::new();
    let here = smode::nets::kernels::matmul_kernels();
    match last(kernels) {
        Some(k) if k == here => {}
        Some(k) => notes.push(format!(
            "smode: note: {} was trained up to step {step} on {k} matrix kernels and continues on {here}, so it will not match a run trained on one of them bit for bit (docs/reliability.md)",
            dir.display()
        )),
        None => notes.push(format!(
            "smode: note: {}'s checkpoint (step {step}) does not record its matrix kernels (an older smode); it continues on {here}, and matches an uninterrupted run bit for bit only if those trained it (docs/reliability.md)",
            dir.display()
        )),
    }
    // On the plain kernels (SMODE_PLAIN_KERNELS=1) no sum is split by thread, so the count
    // changes no number.
    let now = smode::nets::kernels::compute_threads().to_string();
    let fused = smode::nets::kernels::fused_enabled();
    if let Some(t) = last(threads).filter(|t| *t != now && fused) {
        notes.push(format!(
            "smode: note: {} was trained up to step {step} with {t} compute threads and continues with {now}, so it will not match a run trained at one count bit for bit; pass --threads {t} to keep it (docs/reliability.md)",
            dir.display()
        ));
    }
    notes
}
