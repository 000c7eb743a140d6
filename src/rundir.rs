//! Run directories and crash-safe file writes. Every file smode writes goes through
//! [`write_atomic`]: a temp file in the same directory, fsync, rename, so a reader never sees a
//! half-written file and a crash leaves the previous version intact.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::{Error, Result};

/// Replace `path` with `bytes` so that any reader, and any crash, sees either the old file or
/// the complete new one: write a temp file beside it, fsync it, rename it over `path`, fsync the
/// directory (the rename itself is only durable once the directory entry is on disk).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    // A bare file name has the empty path as parent; the directory is then the current one.
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    // pid + counter: ablation workers write from several threads of one process, and a stale
    // temp file of a crashed process with the same pid is simply overwritten. The host keeps
    // the processes of two machines apart on a shared filesystem (a cluster's run directories).
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let seq = SEQ.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    let tmp = match host() {
        Some(h) => dir.join(format!(".{name}.tmp{pid}-{seq}@{h}")),
        None => dir.join(format!(".{name}.tmp{pid}-{seq}")),
    };
    // Before writing, so that a disk filled by them has the room back. Best effort: a temp file
    // that cannot be removed costs only its space.
    remove_stale_temps(dir, &name);
    let werr = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    let res = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)?;
        sync_dir(dir)
    })();
    if res.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    res.map_err(werr)
}

/// This machine's name as temp files carry it: the kernel's hostname, with anything but ASCII
/// letters, digits, '.' and '-' replaced by '_'. None where it cannot be read (no /proc): temp
/// files then carry no host and are never taken for stale.
fn host() -> Option<&'static str> {
    static HOST: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    HOST.get_or_init(|| {
        let raw = fs::read_to_string("/proc/sys/kernel/hostname").ok()?;
        let h: String = raw
            .trim()
            .chars()
            .map(
                |c| match c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                    true => c,
                    false => '_',
                },
            )
            .collect();
        (!h.is_empty()).then_some(h)
    })
    .as_deref()
}

/// Whether a process of this machine is alive: its /proc entry exists (a reused pid reads as
/// alive, which only keeps a stale file longer).
fn alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Whether `file` is a temp file that [`write_atomic`] left for `target` in a process of `host`
/// other than `own` that has ended (`alive` says): it died between writing and renaming, and
/// nothing will ever rename it.
fn is_stale_temp(
    file: &str,
    target: &str,
    host: &str,
    own: u32,
    alive: impl Fn(u32) -> bool,
) -> bool {
    let Some(rest) = file
        .strip_prefix('.')
        .and_then(|f| f.strip_prefix(target))
        .and_then(|f| f.strip_prefix(".tmp"))
    else {
        return false;
    };
    let Some((pid_seq, h)) = rest.split_once('@') else {
        return false;
    };
    let Some((pid, seq)) = pid_seq.split_once('-') else {
        return false;
    };
    let digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
    match pid.parse::<u32>() {
        Ok(p) => h == host && digits(seq) && p != own && !alive(p),
        Err(_) => false,
    }
}

/// Remove the temp files of `target` in `dir` whose writer, a process of this machine, has ended
/// (it was killed between writing and renaming, by a second Ctrl-C, say). Only files of this
/// user are taken: a /proc mounted with `hidepid` hides other users' processes, which would read
/// as ended. Nothing is removed where this machine has no readable name or no /proc to ask;
/// errors are ignored.
fn remove_stale_temps(dir: &Path, target: &str) {
    use std::os::unix::fs::MetadataExt;
    let Some(h) = host() else { return };
    // /proc/self belongs to this process's user.
    let Ok(me) = fs::metadata("/proc/self").map(|m| m.uid()) else {
        return;
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let own = std::process::id();
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        let mine = || e.metadata().is_ok_and(|m| m.uid() == me);
        if is_stale_temp(name, target, h, own, alive) && mine() {
            let _ = fs::remove_file(e.path());
        }
    }
}

/// fsync a directory so that entries just created or renamed in it survive a crash. Filesystems
/// that cannot sync directories (they answer EINVAL, or forbid opening one) are accepted: there
/// the rename is as durable as the filesystem makes it.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    let d = match fs::File::open(dir) {
        Ok(d) => d,
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => return Ok(()),
        Err(e) => return Err(e),
    };
    match d.sync_all() {
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::InvalidInput | std::io::ErrorKind::Unsupported
            ) =>
        {
            Ok(())
        }
        r => r,
    }
}

/// Seconds since the epoch formatted as UTC `YYYYmmdd-HHMMSS` (no date crate needed).
pub fn utc_stamp(secs: u64) -> String {
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil-from-days (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

pub fn now_secs() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Create a new, empty run directory `<out>/<base>` (with a suffix if taken).
pub fn create_run_dir(out: &Path, base: &str) -> Result<PathBuf> {
    fs::create_dir_all(out).map_err(|source| Error::Write {
        path: out.to_path_buf(),
        source,
    })?;
    for i in 0..1000 {
        let name = if i == 0 {
            base.to_string()
        } else {
            format!("{base}-{i}")
        };
        let dir = out.join(name);
        match fs::create_dir(&dir) {
            Ok(()) => {
                // The new entry in `out` must reach the disk before files inside it matter.
                sync_dir(out).map_err(|source| Error::Write {
                    path: out.to_path_buf(),
                    source,
                })?;
                return Ok(dir);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(source) => return Err(Error::Write { path: dir, source }),
        }
    }
    Err(Error::config(format!(
        "too many runs named {base} in {}",
        out.display()
    )))
}

/// Whether `dir` is a training run's directory (it holds the run's config.yaml): `--out` names
/// the directory that holds runs, and a run made inside another would be taken for part of it.
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join(CONFIG_FILE).is_file()
}

pub const CONFIG_FILE: &str = "config.yaml";
pub const PROGRESS_FILE: &str = "progress.csv";
pub const CHECKPOINT_DIR: &str = "checkpoints";

/// The most recently created run under `out` (a directory holding config.yaml and a checkpoint).
pub fn newest_run(out: &Path) -> Result<PathBuf> {
    let rd = fs::read_dir(out).map_err(|source| Error::Read {
        path: out.to_path_buf(),
        source,
    })?;
    let mut best: Option<(SystemTime, PathBuf)> = None;
    for e in rd.flatten() {
        let p = e.path();
        let cfg = p.join(CONFIG_FILE);
        if !p.join(CHECKPOINT_DIR).join("last.safetensors").is_file() {
            continue;
        }
        if let Ok(t) = fs::metadata(&cfg).and_then(|m| m.modified())
            && best.as_ref().is_none_or(|(bt, bp)| (t, &p) > (*bt, bp))
        {
            best = Some((t, p));
        }
    }
    best.map(|(_, p)| p).ok_or_else(|| {
        Error::config(format!(
            "no finished run under {}; train one first (smode train) or pass --run <dir>",
            out.display()
        ))
    })
}

/// A claim on a directory for as long as it lives: a run being trained, a grid being run. It
/// is an advisory lock (flock) on the directory itself, so it leaves no file behind and the
/// system drops it when the process ends, however it ends. Where the filesystem cannot lock
/// (some network and FUSE mounts answer ENOLCK or EOPNOTSUPP), no lock is taken and the work
/// goes on unguarded, as it did before locks existed.
#[derive(Debug)]
pub struct DirLock {
    _dir: Option<fs::File>,
}

impl DirLock {
    /// Claim `dir` (which exists) alone, for `what` ("training", "the grid"); refused while
    /// another smode process holds it, alone or shared.
    pub fn acquire(dir: &Path, what: &str) -> Result<DirLock> {
        Self::take(dir, what, false)
    }

    /// Claim `dir` beside others who share it (the cells of one grid), refused while a process
    /// holds it alone (a local run of the whole grid).
    pub fn share(dir: &Path, what: &str) -> Result<DirLock> {
        Self::take(dir, what, true)
    }

    fn take(dir: &Path, what: &str, shared: bool) -> Result<DirLock> {
        let f = fs::File::open(dir).map_err(|source| Error::Read {
            path: dir.to_path_buf(),
            source,
        })?;
        let locked = match shared {
            true => f.try_lock_shared(),
            false => f.try_lock(),
        };
        match locked {
            Ok(()) => Ok(DirLock { _dir: Some(f) }),
            Err(fs::TryLockError::WouldBlock) => Err(Error::config(format!(
                "{} is in use by another smode process ({what}); wait for it to end or stop it, then run this again",
                dir.display()
            ))),
            Err(fs::TryLockError::Error(_)) => Ok(DirLock { _dir: None }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_temp_file_is_stale_only_when_its_writer_on_this_host_has_ended() {
        let dead = |_: u32| false;
        let live = |_: u32| true;
        let stale = |f: &str| is_stale_temp(f, "progress.csv", "node1", 42, dead);
        assert!(stale(".progress.csv.tmp7-0@node1"));
        assert!(stale(".progress.csv.tmp123456-17@node1"));
        // Another file's temp, another host's, this process's own, a name without a host.
        assert!(!stale(".config.yaml.tmp7-0@node1"));
        assert!(!stale(".progress.csv.tmp7-0@node2"));
        assert!(!stale(".progress.csv.tmp42-3@node1"));
        assert!(!stale(".progress.csv.tmp7-0"));
        // Not a temp name at all.
        assert!(!stale("progress.csv"));
        assert!(!stale(".progress.csv.tmpx-0@node1"));
        assert!(!stale(".progress.csv.tmp7-@node1"));
        assert!(!stale(".progress.csv.tmp7-0x@node1"));
        // A target whose name is a prefix of another's keeps to its own.
        assert!(!is_stale_temp(
            ".best.csv.tmp7-0@node1",
            "best",
            "node1",
            42,
            dead
        ));
        // A writer still running keeps its file.
        assert!(!is_stale_temp(
            ".progress.csv.tmp7-0@node1",
            "progress.csv",
            "node1",
            42,
            live
        ));
    }

    #[test]
    fn writing_a_file_removes_the_temp_files_a_dead_writer_left_for_it() {
        let (Some(h), true) = (host(), Path::new("/proc/self").exists()) else {
            return; // no hostname or /proc: nothing is ever removed (the unit test above holds)
        };
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("progress.csv");
        // 4294967295 is above any pid_max, so no process has it.
        let dead = dir
            .path()
            .join(format!(".progress.csv.tmp4294967295-0@{h}"));
        let other_host = dir.path().join(".progress.csv.tmp4294967295-0@elsewhere");
        let other_file = dir.path().join(format!(".config.yaml.tmp4294967295-0@{h}"));
        for f in [&dead, &other_host, &other_file] {
            fs::write(f, b"half").unwrap();
        }
        write_atomic(&target, b"step\n").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"step\n");
        assert!(!dead.exists(), "the dead writer's temp file is removed");
        assert!(other_host.exists() && other_file.exists());
        let left: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|n| n.contains(".tmp") && n.starts_with(".progress.csv"))
            .collect();
        assert_eq!(
            left,
            vec![".progress.csv.tmp4294967295-0@elsewhere".to_string()]
        );
    }
}
