//! Progress display: an indicatif bar on a terminal, a plain status line every few seconds when
//! stderr is not a terminal (CI, batch jobs), nothing with --quiet.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    total: u64,
    start: Instant,
    last_print: Instant,
    every: Duration,
    label: String,
}

impl Progress {
    pub fn new(total: u64, label: &str, quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b.set_prefix(label.to_string());
            b
        });
        let now = Instant::now();
        Progress {
            bar,
            plain: !quiet && !tty,
            total,
            start: now,
            last_print: now,
            every: Duration::from_secs(5),
            label: label.into(),
        }
    }

    pub fn set(&mut self, pos: u64, msg: &str) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
            b.set_message(msg.to_string());
        } else if self.plain && self.last_print.elapsed() >= self.every {
            self.last_print = Instant::now();
            let el = self.start.elapsed().as_secs_f64();
            let rate = pos as f64 / el.max(1e-9);
            let eta = if rate > 0.0 {
                (self.total.saturating_sub(pos)) as f64 / rate
            } else {
                f64::NAN
            };
            eprintln!(
                "{} {pos}/{} ({rate:.0}/s, eta {eta:.0}s) {msg}",
                self.label, self.total
            );
        }
    }

    pub fn finish(&self, msg: &str) {
        if let Some(b) = &self.bar {
            b.finish_with_message(msg.to_string());
        } else if self.plain {
            eprintln!(
                "{} done in {:.1}s {msg}",
                self.label,
                self.start.elapsed().as_secs_f64()
            );
        }
    }
}
