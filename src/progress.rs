//! Progress display: an indicatif bar on a terminal, a plain status line every few seconds when
//! stderr is not a terminal (CI, batch jobs), nothing with --quiet.
//!
//! Rates (environment steps/s, updates/s) and the ETA come from the last 30 seconds, not the
//! run's average: warm-up steps without updates run many times faster than the steps after, so
//! an average-based ETA would keep growing once updates start.

use std::collections::VecDeque;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

const WINDOW: Duration = Duration::from_secs(30);

pub struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    total: u64,
    start: Instant,
    last_print: Instant,
    every: Duration,
    label: String,
    /// (time, position, updates) samples within the last [`WINDOW`].
    samples: VecDeque<(Instant, u64, u64)>,
}

impl Progress {
    pub fn new(total: u64, label: &str, quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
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
            samples: VecDeque::from([(now, 0, 0)]),
        }
    }

    /// A resumed run starts at `pos` with `updates` done: rates count from here.
    pub fn start_at(&mut self, pos: u64, updates: u64) {
        let now = Instant::now();
        self.samples = VecDeque::from([(now, pos, updates)]);
        if let Some(b) = &self.bar {
            b.set_position(pos);
        }
    }

    /// (steps/s, updates/s, eta seconds) over the window.
    fn rates(&mut self, pos: u64, updates: u64) -> (f64, f64, f64) {
        let now = Instant::now();
        self.samples.push_back((now, pos, updates));
        while self.samples.len() > 2 && now.duration_since(self.samples[1].0) > WINDOW {
            self.samples.pop_front();
        }
        let (t0, p0, u0) = self.samples[0];
        let dt = now.duration_since(t0).as_secs_f64().max(1e-9);
        let sps = pos.saturating_sub(p0) as f64 / dt;
        let ups = updates.saturating_sub(u0) as f64 / dt;
        let eta = if sps > 0.0 {
            self.total.saturating_sub(pos) as f64 / sps
        } else {
            f64::NAN
        };
        (sps, ups, eta)
    }

    /// Position `pos` (environment steps of a training run, with its `updates` so far; or any
    /// count, e.g. finished runs, with `None`).
    pub fn set(&mut self, pos: u64, updates: Option<u64>, msg: &str) {
        if self.bar.is_none() && !(self.plain && self.last_print.elapsed() >= self.every) {
            return;
        }
        let (sps, ups, eta) = self.rates(pos, updates.unwrap_or(0));
        let status = match updates {
            Some(_) => format!("{sps:.0} steps/s {ups:.1} upd/s eta {} {msg}", fmt_eta(eta)),
            None => format!("{sps:.3}/s eta {} {msg}", fmt_eta(eta)),
        };
        if let Some(b) = &self.bar {
            b.set_position(pos);
            b.set_message(status);
        } else {
            self.last_print = Instant::now();
            eprintln!("{} {pos}/{} {status}", self.label, self.total);
        }
    }

    pub fn finish(&self, msg: &str) {
        if let Some(b) = &self.bar {
            b.finish_with_message(msg.to_string());
        } else if self.plain {
            let sep = if msg.is_empty() { "" } else { " " };
            eprintln!(
                "{} done in {:.1}s{sep}{msg}",
                self.label,
                self.start.elapsed().as_secs_f64()
            );
        }
    }
}

fn fmt_eta(s: f64) -> String {
    if !s.is_finite() {
        return "-".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}
