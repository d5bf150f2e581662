//! Puts this board's `memory.x` first on the linker's search path, so
//! cortex-m-rt's `link.x` includes it (and not another crate's).

use std::env;
use std::fs;
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory.x");
    let Some(out) = env::var_os("OUT_DIR").map(PathBuf::from) else {
        return;
    };
    if let Err(e) = fs::write(out.join("memory.x"), include_bytes!("memory.x")) {
        println!("cargo:warning=could not write memory.x: {e}");
        return;
    }
    println!("cargo:rustc-link-search={}", out.display());
}
