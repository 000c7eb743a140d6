// mujoco-rs 7 emits no rpath (removed upstream in PR #98), so without this the binary and the test
// binaries would need LD_LIBRARY_PATH to find libmujoco.so.3.17.0.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
