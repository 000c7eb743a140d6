//! The code's shape (docs/architecture.md): no import cycles among the files of `src/`, the
//! scenario imported only from above it, and every function and file within the size limits.

use std::process::Command;

fn tool(script: &str, args: &[&str]) -> (bool, String) {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("python3")
        .arg(format!("{root}/tools/{script}"))
        .args(args)
        .arg(format!("{root}/src"))
        .output()
        .expect("python3 runs (tools/setup.sh needs it too)");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    (out.status.success(), text)
}

#[test]
fn no_import_cycles() {
    let (ok, text) = tool("modcycles.py", &[]);
    assert!(ok, "{text}");
}

/// `scenario` composes the task, net and algorithm configs: none of them may import it.
#[test]
fn only_the_layers_above_the_scenario_import_it() {
    let (_, graph) = tool("modcycles.py", &["--graph"]);
    // The layers above it (and their submodules): the loop, a trained run, grids, figures.
    let above = ["trainer", "trained", "ablation", "fluctuation", "commands"];
    for line in graph.lines() {
        let Some((from, to)) = line.split_once(" -> ") else {
            continue;
        };
        if to == "scenario" {
            let top = from.split("::").next().unwrap_or(from);
            assert!(
                above.contains(&top),
                "{from} imports the scenario but sits below it"
            );
        }
    }
    assert!(graph.contains("scenario -> algos::dsac"), "{graph}");
}

#[test]
fn functions_and_files_within_the_size_limits() {
    let (ok, text) = tool("fnlen.py", &[]);
    assert!(ok, "{text}");
}
