//! A serial port that another program holds: a second `rover` says so,
//! names the holder, and leaves it alone.

use std::io::{BufRead, BufReader};
use std::process::{Command as Process, Stdio};

use crate::common::run;

#[test]
fn a_port_in_use_is_reported_as_in_use_and_the_holder_keeps_working() {
    let dir = std::env::temp_dir().join(format!("rover-busy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("r.pty");
    let link_s = link.to_str().unwrap().to_owned();
    let mut sim = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args(["sim", "--pty-link", &link_s, "--nvm", ":memory:"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The banner comes once the pty is up.
    let mut banner = String::new();
    BufReader::new(sim.stdout.take().unwrap())
        .read_line(&mut banner)
        .unwrap();

    let holder = Process::new(env!("CARGO_BIN_EXE_rover"))
        // A generous timeout: a loaded machine must not fail the holder.
        .args([
            "--port",
            &link_s,
            "--timeout",
            "1s",
            "watch",
            "--count",
            "25",
            "--rate",
            "10",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));

    let (_, err, code) = run(&["--port", &link_s, "throttle", "1=60"]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("is in use by another program"), "{err}");
    assert!(err.contains("(rover)"), "the holder is named: {err}");
    assert!(!err.contains("not found"), "{err}");

    // The holder was left alone: it reads to the end.
    let out = holder.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout} {stderr}");
    assert!(stderr.contains("25 readings"), "{stdout} {stderr}");

    let _ = sim.kill();
    let _ = sim.wait();
    let _ = std::fs::remove_dir_all(&dir);
}
