//! The SDK's examples run as a newcomer runs them first: `--sim`, the twin
//! in their own process.

use std::path::PathBuf;
use std::process::Command;

/// `target/<profile>/examples/NAME`, which `cargo test` builds beside this
/// test binary (`target/<profile>/deps/`).
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let profile = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps");
    profile.join("examples").join(name)
}

fn run(name: &str, args: &[&str]) -> (i32, String, String) {
    let path = example(name);
    let out = Command::new(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", path.display()));
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn square_drives_four_legs_on_the_in_process_twin() {
    let (code, out, err) = run("square", &["--sim", "--leg-ms", "100", "--turn-ms", "50"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("connected over"), "{out}");
    assert_eq!(out.matches("turn right").count(), 4, "{out}");
    assert!(out.contains("done: sent"), "{out}");
}

#[test]
fn log_telemetry_prints_readings_from_the_in_process_twin() {
    let (code, out, err) = run(
        "log_telemetry",
        &["--sim", "--count", "3", "--period-ms", "50"],
    );
    assert_eq!(code, 0, "{out}{err}");
    // Rows of comma-separated numbers; accel Z near +1 g (9.8 m/s²) at rest.
    let mut lines = out.lines();
    assert!(
        lines.next().is_some_and(|h| h.starts_with("time_s,")),
        "{out}"
    );
    let rows: Vec<&str> = lines.filter(|l| l.matches(',').count() >= 10).collect();
    assert!(rows.len() >= 3, "{out}");
    for r in &rows {
        let az: f64 = r
            .split(',')
            .nth(3)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("accel z in {r:?} of {out}"));
        assert!((az - 9.81).abs() < 0.3, "{r}");
    }
}

#[test]
fn an_example_without_a_link_says_which_to_give() {
    let (code, _, err) = run("square", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("--sim"), "{err}");
}
