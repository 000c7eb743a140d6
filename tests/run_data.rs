//! The run data under docs/results, kept as tidy tables (tools/tidy_runs.py): every run's
//! config.yaml is its row of `runs.csv` over the settings in `base.yaml`, in the key order
//! `layout.json` records. These tests rebuild the configs the way `tidy_runs.py unpack` does and
//! check that every one still loads as a saved run's, and that a committed grid file still
//! plans exactly the committed runs, setting for setting.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde_json::Value as Json;
use smode::ablation::{Grid, GridRequest};
use smode::scenario::Scenario;

fn results() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results")
}

/// A config's (dotted key, value text) pairs as YAML in serde's block style: the inverse of
/// `flatten_yaml` in tools/tidy_runs.py (a value `[a, b]` is a block list).
fn render_yaml(pairs: &[(String, String)]) -> String {
    let mut out = String::new();
    let mut open: Vec<&str> = Vec::new();
    for (path, value) in pairs {
        let keys: Vec<&str> = path.split('.').collect();
        let (last, parents) = keys.split_last().expect("a key has a name");
        let common = open.iter().zip(parents).take_while(|(a, b)| a == b).count();
        open.truncate(common);
        for (d, k) in parents.iter().enumerate().skip(common) {
            out += &format!("{}{k}:\n", "  ".repeat(d));
            open.push(k);
        }
        let pad = "  ".repeat(parents.len());
        match value.strip_prefix('[').and_then(|v| v.strip_suffix(']')) {
            Some(items) if !items.is_empty() => {
                out += &format!("{pad}{last}:\n");
                for item in items.split(", ") {
                    out += &format!("{pad}- {item}\n");
                }
            }
            _ => out += &format!("{pad}{last}: {value}\n"),
        }
    }
    out
}

/// The pairs of a `base.yaml` (which tidy_runs.py writes in the same style, scalars only at
/// the leaves, lists as `- item` lines at the key's indent).
fn flatten_yaml(text: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    let mut stack: Vec<(usize, String)> = Vec::new();
    // The last `key:` line, until the next line says whether it opened a list or a mapping.
    let mut open: Option<(usize, String, Vec<String>)> = None;
    for line in text.lines() {
        let body = line.trim_start_matches(' ');
        let indent = line.len() - body.len();
        if let Some(item) = body.strip_prefix("- ") {
            open.as_mut()
                .expect("a list item follows its key")
                .2
                .push(item.into());
            continue;
        }
        if let Some((at, path, items)) = open.take() {
            if items.is_empty() {
                stack.push((at, path.rsplit('.').next().unwrap().to_string()));
            } else {
                out.push((path, format!("[{}]", items.join(", "))));
            }
        }
        while stack.last().is_some_and(|(i, _)| *i >= indent) {
            stack.pop();
        }
        let (key, rest) = body.split_once(':').expect("a `key:` line");
        let path = stack
            .iter()
            .map(|(_, k)| k.as_str())
            .chain([key])
            .collect::<Vec<_>>()
            .join(".");
        match rest.strip_prefix(' ') {
            Some(v) => out.push((path, v.to_string())),
            None => open = Some((indent, path, Vec::new())),
        }
    }
    if let Some((_, path, items)) = open.filter(|(_, _, items)| !items.is_empty()) {
        out.push((path, format!("[{}]", items.join(", "))));
    }
    out
}

/// One runs table: its folder, and each run's name and rebuilt config.yaml text.
struct RunsTable {
    root: PathBuf,
    configs: Vec<(String, String)>,
}

fn runs_tables() -> Vec<RunsTable> {
    let mut tables = Vec::new();
    let mut folders: Vec<PathBuf> = std::fs::read_dir(results())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("layout.json").is_file())
        .collect();
    folders.sort();
    for folder in folders {
        let layout: Json =
            serde_json::from_str(&std::fs::read_to_string(folder.join("layout.json")).unwrap())
                .unwrap_or_else(|e| panic!("{}/layout.json: {e}", folder.display()));
        for (root, entries) in layout.as_object().expect("layout.json maps roots") {
            let root = folder.join(root);
            for e in entries.as_array().unwrap() {
                if e["kind"] != "runs" {
                    continue;
                }
                tables.push(RunsTable {
                    configs: rebuild_configs(&root, e),
                    root: root.clone(),
                });
            }
        }
    }
    tables
}

fn rebuild_configs(root: &Path, e: &Json) -> Vec<(String, String)> {
    let base_path = root.join(e["base"].as_str().unwrap());
    let base: HashMap<String, String> = flatten_yaml(&std::fs::read_to_string(&base_path).unwrap())
        .into_iter()
        .collect();
    let keys: Vec<String> = e["keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap().to_string())
        .collect();
    let n_results = e["result_columns"].as_array().unwrap().len();
    let table = root.join(e["tidy"].as_str().unwrap());
    let mut rd = csv::Reader::from_path(&table).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let settings = &header[1..header.len() - n_results];
    let mut out = Vec::new();
    for row in rd.records() {
        let row = row.unwrap();
        let run = row[0].to_string();
        let mut vals = base.clone();
        for (k, v) in settings.iter().zip(row.iter().skip(1)) {
            if !v.is_empty() {
                vals.insert(k.clone(), v.to_string());
            }
        }
        let order: Vec<String> = match e["own_order"].get(&run) {
            Some(o) => o
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap().to_string())
                .collect(),
            None => keys.clone(),
        };
        let pairs: Vec<(String, String)> = order
            .iter()
            .filter_map(|k| vals.get(k).map(|v| (k.clone(), v.clone())))
            .collect();
        out.push((run, render_yaml(&pairs)));
    }
    out
}

/// Every run configuration committed under docs/results, from the oldest builds on, still
/// loads as a saved run's (`eval`, `fluctuation` and `train --resume` read them so): the check
/// that refuses a config.yaml cut short must not refuse an older layout. The runs tables hold
/// most of them; a few single runs keep their config.yaml.
#[test]
fn every_committed_run_config_loads_as_saved() {
    let dir = tempfile::tempdir().unwrap();
    let mut n = 0;
    for t in runs_tables() {
        for (run, text) in &t.configs {
            let f = dir.path().join(format!("config-{n}.yaml"));
            std::fs::write(&f, text).unwrap();
            if let Err(e) = Scenario::load_saved(&f, &[]) {
                panic!("{} run {run}: {e}", t.root.display());
            }
            n += 1;
        }
    }
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with("config.yaml"))
            {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(&results(), &mut files);
    for f in &files {
        if let Err(e) = Scenario::load_saved(f, &[]) {
            panic!("{}: {e}", f.display());
        }
    }
    n += files.len();
    assert!(n > 500, "{n} run configs");
}

/// The Fig. 3 ablation on LQR with closed-loop traces (docs/results/ablation-lqr-closed): its
/// grid.yaml, planned by smode's own `smode ablate` code, gives exactly the committed runs,
/// each with exactly its committed config.yaml.
#[test]
fn a_committed_grid_regenerates_its_runs_configs() {
    let root = results().join("ablation-lqr-closed");
    let table = runs_tables()
        .into_iter()
        .find(|t| t.root == root)
        .expect("ablation-lqr-closed has a runs table");
    let committed: BTreeMap<String, String> = table.configs.into_iter().collect();
    let req = GridRequest {
        config: Some(root.join("grid.yaml")),
        ..Default::default()
    };
    let grid = Grid::resolve(&req, Path::new("runs")).unwrap();
    let planned: BTreeMap<String, String> = grid
        .jobs
        .iter()
        .map(|j| {
            let name = j.dir.file_name().unwrap().to_string_lossy();
            (format!("runs/{name}"), j.scenario.to_yaml())
        })
        .collect();
    assert_eq!(
        planned.keys().collect::<Vec<_>>(),
        committed.keys().collect::<Vec<_>>(),
        "the grid plans other runs than runs.csv holds"
    );
    for (run, text) in &planned {
        let got = &committed[run];
        let first = text
            .lines()
            .zip(got.lines())
            .find(|(a, b)| a != b)
            .map(|(a, b)| format!("planned `{a}`, committed `{b}`"));
        assert!(
            text == got,
            "{run}: {}",
            first.unwrap_or_else(|| "a config cut short".into())
        );
    }
}

/// The rebuilding the two tests rely on reads base.yaml back as it was written, lists
/// included, and writes what it read.
#[test]
fn base_yaml_round_trips() {
    let text = "env: lqr\nnets:\n  mlp:\n    hidden:\n    - 64\n    - 64\n    activation: relu\n  smode:\n    neurons: []\nseed: 0\n";
    let pairs = flatten_yaml(text);
    assert_eq!(pairs[1], ("nets.mlp.hidden".into(), "[64, 64]".into()));
    assert_eq!(render_yaml(&pairs), text);
}
