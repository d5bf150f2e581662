//! Puts this board's memory layout first on the linker's search path as
//! `memory.x`, so cortex-m-rt's `link.x` includes it: `memory-probe.x` (the image
//! from 0, flashed by a probe) or, with feature `uf2`, `memory-uf2.x` (the
//! image above a UF2 bootloader's MBR area).

use std::env;
use std::fs;
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory-probe.x");
    println!("cargo:rerun-if-changed=memory-uf2.x");
    let Some(out) = env::var_os("OUT_DIR").map(PathBuf::from) else {
        return;
    };
    let layout: &[u8] = if env::var_os("CARGO_FEATURE_UF2").is_some() {
        include_bytes!("memory-uf2.x")
    } else {
        include_bytes!("memory-probe.x")
    };
    if let Err(e) = fs::write(out.join("memory.x"), layout) {
        println!("cargo:warning=could not write memory.x: {e}");
        return;
    }
    println!("cargo:rustc-link-search={}", out.display());
}
