//! The command line as a daily tool: lost answers, JSON failures, the
//! default link, `-v`, completions and man pages, and the parsing details
//! (help, scoped flags, units, ranges, long arguments, stdin).

use std::io::Read;
use std::net::TcpListener;
use std::path::Path;
use std::thread;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::FakeServer;

/// `rover` in a clean environment: no default link from this machine's
/// variables or configuration file.
fn rover_in(config_home: &Path) -> assert_cmd::Command {
    let mut c = crate::common::rover();
    c.env_remove("ROVER_PORT")
        .env_remove("ROVER_TCP")
        .env_remove("ROVER_CONFIG")
        .env_remove("RUST_LOG")
        .env("XDG_CONFIG_HOME", config_home);
    c
}

fn out(c: &mut assert_cmd::Command) -> (String, String, i32) {
    let o = c.output().unwrap();
    (
        String::from_utf8(o.stdout).unwrap(),
        String::from_utf8(o.stderr).unwrap(),
        o.status.code().unwrap_or(-1),
    )
}

fn run(args: &[&str]) -> (String, String, i32) {
    let home = tempfile::tempdir().unwrap();
    out(rover_in(home.path()).args(args))
}

fn run_stdin(args: &[&str], stdin: &str) -> (String, String, i32) {
    let home = tempfile::tempdir().unwrap();
    out(rover_in(home.path()).args(args).write_stdin(stdin))
}

/// A TCP peer that reads every command and never answers: the board's
/// answers are lost after the command went out.
fn silent_board() -> (String, thread::JoinHandle<usize>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let h = thread::spawn(move || {
        let Ok((mut s, _)) = listener.accept() else {
            return 0;
        };
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        while let Ok(n) = s.read(&mut buf) {
            if n == 0 {
                break;
            }
            got.extend_from_slice(&buf[..n]);
        }
        got.len()
    });
    (addr, h)
}

/// A port nobody listens on.
fn closed_port() -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let a = l.local_addr().unwrap().to_string();
    drop(l);
    a
}

/// The one JSON object on stdout.
fn one_object(stdout: &str) -> Value {
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one object on stdout: {stdout:?}");
    serde_json::from_str(lines[0]).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

#[test]
fn a_lost_answer_may_have_been_carried_out() {
    let (addr, board) = silent_board();
    let (stdout, err, code) = run(&["--tcp", &addr, "--timeout", "30ms", "throttle", "1=60"]);
    assert_eq!(code, 3, "{err}");
    assert!(stdout.is_empty(), "{stdout}");
    assert!(err.contains("may have been carried out"), "{err}");
    assert!(err.contains("`rover kill`"), "{err}");
    // The frame did go out (27 bytes, sent again as a throttle is safe to repeat).
    let sent = board.join().unwrap();
    assert!(sent >= 27 && sent % 27 == 0, "{sent} bytes");

    let (addr, board) = silent_board();
    let (stdout, err, code) = run(&[
        "--json",
        "--tcp",
        &addr,
        "--timeout",
        "30ms",
        "throttle",
        "1=60",
    ]);
    assert_eq!(code, 3, "{err}");
    let v = one_object(&stdout);
    assert_eq!(v["kind"], "transport");
    assert!(v["error"]
        .as_str()
        .unwrap()
        .contains("may have been carried out"));
    assert!(v["hint"].as_str().unwrap().contains("rover kill"));
    board.join().unwrap();
}

#[test]
fn a_timeout_shorter_than_a_round_trip_is_refused() {
    // 27 + 39 bytes at 10 bits each: 5.7 ms at 115200 baud.
    let (_, err, code) = run(&[
        "--port",
        "/nonexistent/rover-tty",
        "--timeout",
        "5ms",
        "nop",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("shorter than one round trip at 115200 baud"),
        "{err}"
    );
    assert!(err.contains("at least 6 ms"), "{err}");
    // 68.75 ms at 9600 baud, over a serial-to-TCP bridge of known rate.
    let (_, err, code) = run(&[
        "--tcp",
        &closed_port(),
        "--baud",
        "9600",
        "--timeout",
        "50ms",
        "nop",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("at 9600 baud") && err.contains("at least 69 ms"),
        "{err}"
    );
    // A round trip's worth is taken (the port then is missing: exit 3).
    let (_, err, code) = run(&[
        "--port",
        "/nonexistent/rover-tty",
        "--timeout",
        "6ms",
        "nop",
    ]);
    assert_eq!(code, 3, "{err}");
    // Over TCP of unknown rate nothing is refused.
    let (_, err, code) = run(&["--tcp", &closed_port(), "--timeout", "1ms", "nop"]);
    assert_eq!(code, 3, "{err}");
}

#[test]
fn sim_says_once_that_its_twin_ends_with_the_command() {
    for cmd in [
        &["telemetry", "on"][..],
        &["peripheral", "modi", "on"],
        &["csa-gains", "1", "1", "3", "3"],
    ] {
        let mut args = vec!["--sim"];
        args.extend_from_slice(cmd);
        let (_, err, code) = run(&args);
        assert_eq!(code, 0, "{cmd:?}: {err}");
        assert_eq!(
            err.matches("rover sim --pty-link").count(),
            1,
            "{cmd:?}: {err}"
        );
        assert!(err.contains("lives for this one command"), "{err}");
        // Not under --json.
        args.insert(0, "--json");
        let (_, err, code) = run(&args);
        assert_eq!(code, 0, "{err}");
        assert!(!err.contains("--pty-link"), "{err}");
    }
    for cmd in [&["nop"][..], &["telemetry", "off"], &["kill"]] {
        let mut args = vec!["--sim"];
        args.extend_from_slice(cmd);
        let (_, err, code) = run(&args);
        assert_eq!(code, 0, "{err}");
        assert!(!err.contains("--pty-link"), "{cmd:?}: {err}");
    }
}

#[test]
fn every_failure_under_json_is_one_object() {
    let refused = closed_port();
    let cases: Vec<(Vec<&str>, &str, i32)> = vec![
        (vec!["--json", "frobnicate"], "usage", 2),
        (vec!["--json", "watch", "--rate", "x"], "usage", 2),
        (vec!["nop", "--json", "--no-such-flag"], "usage", 2),
        (vec!["--json", "throttle", "1=150"], "usage", 2),
        (vec!["--json", "send", "throtle", "1=5"], "usage", 2),
        (
            vec!["--json", "frame", "encode", "throttle", "9=1"],
            "usage",
            2,
        ),
        (vec!["--json", "nop"], "usage", 2),
        (vec!["--json", "--tcp", &refused, "nop"], "transport", 3),
        (
            vec!["--json", "--port", "/nonexistent/rover-tty", "kill"],
            "transport",
            3,
        ),
        (vec!["--json", "frame", "decode", "EF", "BE"], "invalid", 1),
        (vec!["--json", "sim", "--start", "10,10,0"], "usage", 2),
    ];
    for (args, kind, exit) in cases {
        let (stdout, err, code) = run(&args);
        assert_eq!(code, exit, "{args:?}: {err}");
        let v = one_object(&stdout);
        assert_eq!(v["ok"], false, "{args:?}: {v}");
        assert_eq!(v["kind"], kind, "{args:?}: {v}");
        assert_eq!(v["exit_code"], exit, "{args:?}: {v}");
        assert!(!v["error"].as_str().unwrap().is_empty(), "{args:?}: {v}");
    }
    // A device refusal is one object too, with the response code.
    let server = FakeServer::start();
    let (stdout, _, code) = run(&["--json", "--tcp", &server.addr, "raw", "0x0042"]);
    assert_eq!(code, 1);
    let v = one_object(&stdout);
    assert_eq!(
        (v["kind"].as_str(), v["response"].as_str()),
        (Some("device"), Some("INV_CMD"))
    );
    // Without --json stdout stays empty.
    let (stdout, _, code) = run(&["frobnicate"]);
    assert_eq!((stdout.as_str(), code), ("", 2));
}

#[test]
fn rover_port_is_the_default_link_and_a_flag_wins() {
    let home = tempfile::tempdir().unwrap();
    let (_, err, code) = out(rover_in(home.path())
        .env("ROVER_PORT", "/nonexistent/rover-env-port")
        .arg("nop"));
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("/nonexistent/rover-env-port"), "{err}");
    let (stdout, err, code) = out(rover_in(home.path())
        .env("ROVER_PORT", "/nonexistent/rover-env-port")
        .args(["--sim", "nop"]));
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("SUCCESS"), "{stdout}");
    let (stdout, _, code) = out(rover_in(home.path())
        .env("ROVER_PORT", "/nonexistent/rover-env-port")
        .arg("link"));
    assert_eq!(code, 0);
    assert!(
        stdout.contains("--port /nonexistent/rover-env-port  (from the environment (ROVER_PORT))"),
        "{stdout}"
    );
    let (stdout, _, _) = out(rover_in(home.path())
        .env("ROVER_PORT", "/nonexistent/rover-env-port")
        .args(["--port", "/dev/other", "link"]));
    assert!(
        stdout.contains("--port /dev/other  (from the command line)"),
        "{stdout}"
    );
    // Both variables at once name two links.
    let (_, err, code) = out(rover_in(home.path())
        .env("ROVER_PORT", "/dev/a")
        .env("ROVER_TCP", "127.0.0.1:1")
        .arg("nop"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("ROVER_PORT and ROVER_TCP"), "{err}");
}

#[test]
fn rover_tcp_and_the_config_file_give_the_link() {
    let server = FakeServer::start();
    let port = server.addr.rsplit(':').next().unwrap().to_owned();
    let home = tempfile::tempdir().unwrap();
    let (stdout, err, code) = out(rover_in(home.path()).env("ROVER_TCP", &port).arg("nop"));
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("SUCCESS"), "{stdout}");

    let dir = home.path().join("roverhat");
    std::fs::create_dir(&dir).unwrap();
    let file = dir.join("config.toml");
    std::fs::write(
        &file,
        format!("tcp = \"{}\"\ntimeout = \"80ms\"\n", server.addr),
    )
    .unwrap();
    let (stdout, err, code) = out(rover_in(home.path()).arg("nop"));
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("SUCCESS"), "{stdout}");
    let (stdout, _, _) = out(rover_in(home.path()).arg("link"));
    assert!(
        stdout.contains(&format!("--tcp {}  (from {})", server.addr, file.display())),
        "{stdout}"
    );
    assert!(stdout.contains("timeout:  80 ms"), "{stdout}");
    // The environment wins over the file, a flag over both.
    let (stdout, _, _) = out(rover_in(home.path())
        .env("ROVER_PORT", "/dev/x")
        .arg("link"));
    assert!(
        stdout.contains("(from the environment (ROVER_PORT))"),
        "{stdout}"
    );
    let (stdout, _, _) = out(rover_in(home.path()).args(["--sim", "--timeout", "20ms", "link"]));
    assert!(
        stdout.contains("--sim  (from the command line)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("timeout:  20 ms  (from the command line)"),
        "{stdout}"
    );
    // A broken file is named.
    std::fs::write(&file, "port = 7\n").unwrap();
    let (_, err, code) = out(rover_in(home.path()).arg("nop"));
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("config.toml") && err.contains("not valid"),
        "{err}"
    );
    // Commands that open no link do not read it.
    let (_, err, code) = out(rover_in(home.path()).args(["frame", "encode", "kill"]));
    assert_eq!(code, 0, "{err}");
}

#[test]
fn verbose_logs_every_frame_with_timing() {
    let (_, err, code) = run(&["--sim", "-v", "nop"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("DEBUG") && err.contains(" send "), "{err}");
    assert!(
        err.contains(" answer ") && err.contains("round_trip_us="),
        "{err}"
    );
    assert!(!err.contains("EF BE AD DE"), "-v shows no bytes: {err}");
    let (_, err, _) = run(&["--sim", "-vv", "nop"]);
    assert!(err.contains("wrote bytes=EF BE AD DE 16 00"), "{err}");
    assert!(err.contains("read bytes=EF BE AD DE 16 00"), "{err}");
    let home = tempfile::tempdir().unwrap();
    let (_, err, _) = out(rover_in(home.path())
        .env("RUST_LOG", "roverhat=debug")
        .args(["--sim", "nop"]));
    assert!(err.contains(" answer "), "{err}");
    let (_, err, _) = run(&["--sim", "nop"]);
    assert!(err.is_empty(), "quiet without -v: {err}");
}

#[test]
fn completions_for_three_shells_and_a_man_page() {
    for (shell, needle) in [
        ("bash", "complete -F _rover"),
        ("zsh", "#compdef rover"),
        ("fish", "complete -c rover"),
        ("powershell", "Register-ArgumentCompleter"),
    ] {
        let (stdout, err, code) = run(&["completions", shell]);
        assert_eq!(code, 0, "{shell}: {err}");
        assert!(
            stdout.contains(needle),
            "{shell}: {}",
            &stdout[..200.min(stdout.len())]
        );
        assert!(
            stdout.contains("throttle") && stdout.contains("watch"),
            "{shell}"
        );
    }
    let (_, err, code) = run(&["completions", "tcsh"]);
    assert_eq!(code, 2, "{err}");
    let (stdout, _, code) = run(&["man"]);
    assert_eq!(code, 0);
    assert!(
        stdout.contains(".TH rover 1"),
        "{}",
        &stdout[..200.min(stdout.len())]
    );
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let (_, err, code) = run(&["man", "--out", d]);
    assert_eq!(code, 0, "{err}");
    assert!(dir.path().join("rover.1").is_file());
    assert!(dir.path().join("rover-watch.1").is_file());
    let (_, err, code) = run(&["man", "--out", &format!("{d}/missing")]);
    assert_eq!(code, 2, "{err}");
}

#[test]
fn subcommand_help_shows_the_vocabulary_it_promises() {
    for sub in [
        "throttle",
        "kill",
        "telemetry",
        "peripheral",
        "dead-zones",
        "csa-gains",
        "reset",
        "nop",
        "raw",
        "send",
    ] {
        let (stdout, _, code) = run(&[sub, "--help"]);
        assert_eq!(code, 0, "{sub}");
        if stdout.contains("vocabulary below") {
            assert!(stdout.contains("COMMAND vocabulary:"), "{sub}: {stdout}");
        }
        assert!(!stdout.contains("..="), "{sub}: {stdout}");
    }
}

#[test]
fn commands_without_a_link_refuse_link_flags() {
    for args in [
        &["ports", "--port", "/dev/ttyUSB0"][..],
        &["--tcp", "127.0.0.1:7878", "ports"],
        &["frame", "encode", "kill", "--sim"],
        &["--baud", "9600", "frame", "decode", "EF"],
        &["demo", "--timeout", "50ms"],
        &["demo", "--sim"],
        &["sim", "--sim"],
        &["sim", "--timeout", "50ms"],
    ] {
        let (stdout, err, code) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(stdout.is_empty(), "{args:?}");
        assert!(err.contains("drop --"), "{args:?}: {err}");
    }
    let (stdout, _, code) = run(&["sim", "--help"]);
    assert_eq!(code, 0);
    assert!(stdout.contains("virtual game controller"), "{stdout}");
    assert!(stdout.contains("no real controller"), "{stdout}");
}

#[test]
fn a_bare_port_is_on_localhost() {
    let server = FakeServer::start();
    let port = server.addr.rsplit(':').next().unwrap();
    let (stdout, err, code) = run(&["--tcp", port, "nop"]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("SUCCESS"), "{stdout}");
}

#[test]
fn messages_name_units_spell_ranges_and_cut_long_arguments() {
    let (_, err, code) = run(&["throttle", "1=50@100h"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("unknown unit 'h'") && err.contains("ms, s, min"),
        "{err}"
    );
    let (_, err, _) = run(&["throttle", "1=50@100"]);
    assert!(err.contains("has no unit"), "{err}");
    for args in [
        &["throttle", "1=150"][..],
        &["throttle", "7=1"],
        &["dead-zones", "1", "2", "3", "70000"],
        &["raw", "0x12345"],
        &["csa-gains", "0", "1", "2", "9"],
        &["watch", "--rate", "0"],
    ] {
        let (_, err, code) = run(args);
        assert_eq!(code, 2, "{args:?}");
        assert!(!err.contains("..="), "{args:?}: {err}");
        assert!(err.contains(" to "), "{args:?}: {err}");
    }
    let huge = format!("1={}", "9".repeat(30_000));
    let (_, err, code) = run(&["throttle", &huge]);
    assert_eq!(code, 2);
    assert!(err.len() < 600, "{} bytes: {}", err.len(), &err[..300]);
    assert!(err.contains("(30002 characters)"), "{err}");
    let word = "x".repeat(30_000);
    let (stdout, err, code) = run(&["--json", &word]);
    assert_eq!(code, 2);
    assert!(
        err.len() < 1000 && stdout.len() < 1000,
        "{} bytes",
        err.len()
    );
    let raw: Vec<String> = std::iter::once("raw".to_owned())
        .chain(std::iter::once("1".to_owned()))
        .chain((0..5000).map(|_| "00".to_owned()))
        .collect();
    let raw: Vec<&str> = raw.iter().map(String::as_str).collect();
    let (_, err, code) = run(&raw);
    assert_eq!(code, 2);
    assert!(err.len() < 600, "{} bytes", err.len());
}

#[test]
fn frame_decode_reads_stdin() {
    let (frame, _, code) = run(&["frame", "encode", "kill"]);
    assert_eq!(code, 0);
    for args in [&["frame", "decode"][..], &["frame", "decode", "-"]] {
        let (stdout, err, code) = run_stdin(args, &frame);
        assert_eq!(code, 0, "{err}");
        assert!(stdout.contains("0x0007"), "{stdout}");
    }
    let (_, err, code) = run_stdin(&["frame", "decode"], "EF BE\n");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("wrong length"), "{err}");
}

#[test]
fn format_and_switch_words_ignore_case() {
    let (stdout, err, code) = run(&["--sim", "watch", "--format", "JSON", "--count", "1"]);
    assert_eq!(code, 0, "{err}");
    one_object(&stdout);
    let (_, err, code) = run(&["--sim", "watch", "--format", "Csv", "--count", "1"]);
    assert_eq!(code, 0, "{err}");
    let (_, err, code) = run(&["frame", "encode", "telemetry", "ON"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_teleop_script_with_a_bad_line_fails_naming_it() {
    let (stdout, err, code) = run_stdin(
        &["--sim", "teleop", "--keys-from-stdin"],
        "w\nforwards please\nwait 50ms\nq\n",
    );
    assert_eq!(code, 1, "{stdout}\n{err}");
    assert!(err.contains("line 2"), "{err}");
    assert!(
        stdout.contains("kill") || stdout.contains("stopped"),
        "{stdout}"
    );
    let (_, err, code) = run_stdin(&["--sim", "teleop", "--keys-from-stdin"], "w\nq\n");
    assert_eq!(code, 0, "{err}");
}

#[cfg(not(feature = "ble"))]
#[test]
fn ble_without_the_feature_names_it() {
    for args in [
        &["ble", "scan"][..],
        &["--ble", "nop"],
        &["--ble=RoverHat", "kill"],
    ] {
        let (_, err, code) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("cargo feature `ble`"), "{args:?}: {err}");
    }
}

#[test]
fn a_start_outside_the_arena_is_a_usage_error() {
    let (_, err, code) = run(&["sim", "--start", "10,10,0"]);
    assert_eq!(code, 2, "{err}");
    assert!(!err.is_empty());
}

#[test]
fn watch_counts_intervals_for_its_rate() {
    let t0 = Instant::now();
    let (_, err, code) = run(&["--sim", "watch", "--rate", "10", "--count", "11"]);
    assert_eq!(code, 0, "{err}");
    assert!(t0.elapsed() >= Duration::from_millis(900));
    // "11 readings in 1.00 s (10.0 per second)": 10 intervals, not 11.
    let line = err.lines().find(|l| l.contains("readings in")).unwrap();
    let words: Vec<&str> = line.split_whitespace().collect();
    let secs: f64 = words[3].parse().unwrap();
    let hz: f64 = words[5].trim_start_matches('(').parse().unwrap();
    assert!(hz * secs < 10.6 && hz * secs > 9.0, "{line}");
}
