//! Firmware size on a Cortex-M4F (`thumbv7em-none-eabihf`).
//!
//! Builds `crates/firmware/examples/footprint.rs` (the whole core on stub
//! hardware) with the workspace's `embedded` profile and reports
//! flash = text + data (code, constants, initial values of statics) and
//! RAM = data + bss (statics; the stack comes on top), read with
//! `llvm-size`, then where the bytes come from and the largest symbols
//! (`llvm-nm`). Then the same for the board image of
//! `boards/qemu-mps2-an386` (the core with its drivers, as QEMU runs it).
//! Fails when a budget is exceeded or cannot be checked.

use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::process::Command;

/// The Cortex-M target of every firmware image.
pub const TARGET: &str = "thumbv7em-none-eabihf";
/// The cargo profile of the image.
pub const PROFILE: &str = "embedded";
/// Flash budget, bytes.
pub const FLASH_BUDGET: u64 = 24 * 1024;
/// RAM budget, bytes (stack not included).
pub const RAM_BUDGET: u64 = 4 * 1024;

/// Options of `cargo xtask footprint`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// How many of the largest symbols to list.
    #[arg(long, default_value_t = 15)]
    pub top: usize,
    /// Write the figures as JSON to this file too.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
    /// Print a notice instead of failing when the target or llvm-size
    /// cannot be had.
    #[arg(long)]
    pub skip: bool,
}

/// Sizes of one image, in bytes.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// What was measured.
    pub image: String,
    /// Code and constants.
    pub text: u64,
    /// Initialised statics.
    pub data: u64,
    /// Zeroed statics.
    pub bss: u64,
    /// text + data.
    pub flash: u64,
    /// data + bss (stack not included).
    pub ram: u64,
    /// Flash budget.
    pub flash_budget: u64,
    /// RAM budget.
    pub ram_budget: u64,
    /// Flash bytes by origin (crate or role).
    pub flash_by_origin: BTreeMap<String, u64>,
    /// RAM bytes by origin.
    pub ram_by_origin: BTreeMap<String, u64>,
    /// The largest symbols: bytes, nm type, name.
    pub largest: Vec<(u64, String, String)>,
}

/// Runs the task; returns the figures (None when skipped).
pub fn run(args: &Args) -> Result<Option<Figures>> {
    let size = match tools() {
        Ok(t) => t,
        Err(e) => return util::missing(args.skip, e).map(|_| None),
    };
    util::run(util::cargo().args([
        "build",
        "-q",
        "-p",
        "roverhat-firmware",
        "--example",
        "footprint",
        "--target",
        TARGET,
        "--profile",
        PROFILE,
    ]))?;
    let elf = util::target_dir()
        .join(TARGET)
        .join(PROFILE)
        .join("examples/footprint");
    let mut f = measure(
        &size,
        &elf,
        "core on stub hardware (examples/footprint)",
        args.top,
    )?;
    f.flash_budget = FLASH_BUDGET;
    f.ram_budget = RAM_BUDGET;
    print(&f);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&f)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    check(&f)?;
    // The real image beside it: the core with its drivers on QEMU's
    // mps2-an386 board (xtask/src/qemu.rs).
    println!();
    let board = crate::qemu::footprint(&size, args.top)?;
    print(&board);
    check(&board)?;
    Ok(Some(f))
}

/// Installs the target and finds `llvm-size`, installing llvm with apt
/// when root. Returns the size tool.
pub fn tools() -> Result<String> {
    util::ensure_target(TARGET)?;
    if let Some(s) = util::find_llvm_tool("size") {
        return Ok(s);
    }
    util::apt_install(&["llvm"]).context("llvm-size is needed")?;
    util::find_llvm_tool("size").context("llvm-size not found after installing llvm")
}

/// Measures one ELF file.
pub fn measure(size: &str, elf: &std::path::Path, image: &str, top: usize) -> Result<Figures> {
    if !elf.is_file() {
        bail!("{} was not built", elf.display());
    }
    let out = util::output(Command::new(size).arg(elf))?;
    // Berkeley format: text data bss dec hex filename
    let nums: Vec<u64> = out
        .lines()
        .nth(1)
        .context("llvm-size printed no figures")?
        .split_whitespace()
        .take(3)
        .map(str::parse)
        .collect::<Result<_, _>>()
        .context("llvm-size printed something unexpected")?;
    let [text, data, bss] = nums[..] else {
        bail!("llvm-size printed fewer than three figures");
    };
    let mut f = Figures {
        image: image.to_string(),
        text,
        data,
        bss,
        flash: text + data,
        ram: data + bss,
        flash_budget: 0,
        ram_budget: 0,
        flash_by_origin: BTreeMap::new(),
        ram_by_origin: BTreeMap::new(),
        largest: Vec::new(),
    };
    if let Some(nm) = util::find_llvm_tool("nm") {
        let out = util::output(
            Command::new(nm)
                .args(["--print-size", "--size-sort", "--demangle", "--radix=d"])
                .arg(elf),
        )?;
        let mut syms: Vec<(u64, String, String)> = out.lines().filter_map(symbol).collect();
        for (bytes, ty, name) in &syms {
            let who = origin(name).to_string();
            let map = if ty.chars().any(|c| "bBdD".contains(c)) {
                &mut f.ram_by_origin
            } else {
                &mut f.flash_by_origin
            };
            *map.entry(who).or_default() += bytes;
        }
        syms.sort_by_key(|s| std::cmp::Reverse(s.0));
        syms.truncate(top);
        f.largest = syms;
    }
    Ok(f)
}

/// One `nm` line (address, size, type, name) as (size, type, clean name).
fn symbol(line: &str) -> Option<(u64, String, String)> {
    let mut it = line.splitn(4, ' ');
    let _addr = it.next()?;
    let size: u64 = it.next()?.parse().ok()?;
    let ty = it.next()?.to_string();
    let mut name = it.next()?.to_string();
    if size == 0 {
        return None;
    }
    if let Some(i) = name.rfind("::h") {
        if name.len() - i == 19 && name[i + 3..].chars().all(|c| c.is_ascii_hexdigit()) {
            name.truncate(i);
        }
    }
    Some((size, ty, name))
}

fn origin(name: &str) -> &'static str {
    if name.contains("roverhat_firmware") {
        "roverhat_firmware"
    } else if name.contains("roverhat_protocol") {
        "roverhat_protocol"
    } else if name.contains("DEVICE") {
        "the Device<Board> static"
    } else if name.starts_with("footprint") {
        "example loop and stubs"
    } else if name.starts_with("roverhat_qemu_mps2_an386") {
        "board drivers, sensor model and loop"
    } else if name.contains("roverhat_nrf52840") {
        "nRF52840 board tasks and drivers"
    } else if name.contains("roverhat_ble") {
        "roverhat_ble"
    } else if name.contains("trouble_host") || name.contains("bt_hci") {
        "BLE host (trouble-host, bt-hci)"
    } else if name.contains("nrf_sdc")
        || name.contains("nrf_mpsl")
        || name.starts_with("sdc_")
        || name.starts_with("mpsl_")
    {
        "SoftDevice Controller and MPSL"
    } else if name.contains("embassy") {
        "embassy"
    } else if name.contains("sequential_storage") {
        "sequential-storage"
    } else if name.contains("compiler_builtins")
        || name.starts_with("__aeabi")
        || ["memcpy", "memmove", "memset", "memcmp"]
            .iter()
            .any(|m| name.starts_with(m))
    {
        "compiler builtins (mem*)"
    } else if [
        "__INTERRUPTS",
        "__EXCEPTIONS",
        "Reset",
        "DefaultHandler",
        "HardFault",
        "DefaultPreInit",
    ]
    .iter()
    .any(|m| name.starts_with(m))
        || name == "main"
    {
        "cortex-m-rt (vectors, reset)"
    } else {
        "other"
    }
}

/// Prints the figures as the report's plain text.
pub fn print(f: &Figures) {
    print!("{}", text(f));
}

/// The figures as the report's plain text.
pub fn text(f: &Figures) -> String {
    use std::fmt::Write;
    let kib = |b: u64| b as f64 / 1024.0;
    let mut s = String::new();
    let _ = writeln!(s, "target: {TARGET}, image: {}", f.image);
    let _ = writeln!(
        s,
        "text: {} bytes, data: {} bytes, bss: {} bytes",
        f.text, f.data, f.bss
    );
    let _ = writeln!(
        s,
        "flash: {} bytes ({:.1} KiB, budget {} KiB)",
        f.flash,
        kib(f.flash),
        f.flash_budget / 1024
    );
    let _ = writeln!(
        s,
        "ram: {} bytes ({:.1} KiB, budget {} KiB, stack not included)",
        f.ram,
        kib(f.ram),
        f.ram_budget / 1024
    );
    if !f.flash_by_origin.is_empty() {
        let _ = writeln!(s, "\nby origin (bytes):");
        for (w, b) in &f.flash_by_origin {
            let _ = writeln!(s, "  flash {b:6}  {w}");
        }
        for (w, b) in &f.ram_by_origin {
            let _ = writeln!(s, "  ram   {b:6}  {w}");
        }
        let _ = writeln!(s, "\nlargest symbols (bytes, type, name):");
        for (b, t, n) in &f.largest {
            let _ = writeln!(s, "{b:7} {t} {n}");
        }
    }
    s
}

/// Fails when the figures exceed their budgets.
pub fn check(f: &Figures) -> Result<()> {
    let mut over = Vec::new();
    if f.flash >= f.flash_budget {
        over.push(format!("flash {} >= {}", f.flash, f.flash_budget));
    }
    if f.ram >= f.ram_budget {
        over.push(format!("ram {} >= {}", f.ram, f.ram_budget));
    }
    if !over.is_empty() {
        bail!("{}: over budget: {}", f.image, over.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nm_lines_parse_and_lose_their_hash() {
        let s = symbol(
            "00001234 00000056 T roverhat_firmware::device::Device<B>::poll::h0123456789abcdef",
        )
        .unwrap();
        assert_eq!(
            s,
            (
                56,
                "T".into(),
                "roverhat_firmware::device::Device<B>::poll".into()
            )
        );
        assert_eq!(symbol("00001234 00000000 T empty"), None);
        assert_eq!(symbol("garbage"), None);
    }

    #[test]
    fn origins() {
        assert_eq!(origin("roverhat_protocol::crc::xor8"), "roverhat_protocol");
        assert_eq!(origin("__aeabi_memcpy"), "compiler builtins (mem*)");
        assert_eq!(origin("main"), "cortex-m-rt (vectors, reset)");
        assert_eq!(origin("something"), "other");
    }

    #[test]
    fn budgets_fail_when_exceeded() {
        let mut f = Figures {
            image: "x".into(),
            text: 10,
            data: 0,
            bss: 0,
            flash: 10,
            ram: 0,
            flash_budget: 10,
            ram_budget: 10,
            flash_by_origin: BTreeMap::new(),
            ram_by_origin: BTreeMap::new(),
            largest: vec![],
        };
        assert!(check(&f).is_err());
        f.flash = 9;
        assert!(check(&f).is_ok());
    }
}
