//! `rover record`, `replay`, `plot`, `demo --record` and `sim --record`
//! end to end, through the binary: the files they write, the files they
//! refuse, and what Ctrl-C and SIGKILL leave behind.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use roverhat::record::{self, Event, Recording};
use serde_json::Value;

fn rover() -> Process {
    Process::new(env!("CARGO_BIN_EXE_rover"))
}

fn run(args: &[&str]) -> (String, String, i32) {
    let out = rover().args(args).output().unwrap();
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.status.code().unwrap_or(-1),
    )
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rover-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("the child did not stop");
        }
        thread::sleep(Duration::from_millis(10));
    }
}

/// One recording of the demo mission for the tests that read it (the twin
/// at 4x, its default).
fn demo_file() -> &'static Path {
    static FILE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    FILE.get_or_init(|| {
        let file = temp("demo-shared.mcap");
        let (_, err, code) = run(&["demo", "--record", s(&file)]);
        assert_eq!(code, 0, "{err}");
        assert!(err.contains("recorded"), "{err}");
        file
    })
}

fn signal(child: &Child, sig: &str) {
    let pid = child.id().to_string();
    assert!(Process::new("kill")
        .args([sig, &pid])
        .status()
        .unwrap()
        .success());
}

/// Waits until `path` holds at least one complete chunk with a reading.
fn wait_for_readings(path: &Path) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        if let Ok(r) = Recording::open(path) {
            if r.readings().count() > 3 {
                return;
            }
        }
        thread::sleep(Duration::from_millis(100));
    }
    panic!("no readings reached {}", path.display());
}

#[test]
fn record_then_replay_as_json_gives_the_recorded_readings() {
    let file = temp("sim.mcap");
    let (out, err, code) = run(&[
        "--sim",
        "record",
        "--out",
        s(&file),
        "--duration",
        "1500ms",
        "--rate",
        "20",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.is_empty(), "{out}");
    assert!(
        err.contains("recorded") && err.contains("readings"),
        "{err}"
    );
    let run_ = Recording::open(&file).unwrap();
    assert!(run_.truncated().is_none());
    let counts = run_.counts();
    for topic in record::CHANNELS {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "{topic}: {counts:?}"
        );
    }
    let readings: Vec<_> = run_.readings().cloned().collect();
    assert!(
        (20..=40).contains(&readings.len()),
        "about 20 Hz for 1.5 s: {}",
        readings.len()
    );

    let (out, err, code) = run(&["replay", s(&file), "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), readings.len());
    for (row, r) in rows.iter().zip(&readings) {
        let sensors = &row["sensors"];
        assert_eq!(sensors["accel_x_raw"], r.raw.accel[0]);
        assert_eq!(sensors["accel_z_raw"], r.raw.accel[2]);
        assert_eq!(sensors["gyro_y_raw"], r.raw.gyro[1]);
        assert_eq!(sensors["tof_mm"], r.raw.tof_mm);
        assert_eq!(
            sensors["motor4_current_a"].as_f64().unwrap() as f32,
            r.raw.currents[3]
        );
        assert_eq!(row["source"], "uart");
    }
    assert_eq!(rows[0]["seq"], 0);
    assert!(err.contains("readings over"), "{err}");

    // csv and table carry one row a reading after their header.
    let (out, _, code) = run(&["replay", s(&file), "--format", "csv"]);
    assert_eq!(code, 0);
    assert_eq!(out.lines().count(), readings.len() + 1);
    assert!(out.starts_with("seq,t_s,accel_x_mg"));
    let (out, _, code) = run(&["replay", s(&file)]);
    assert_eq!(code, 0);
    assert_eq!(out.lines().count(), readings.len() + 1);

    // At the recorded pace a replay takes about as long as the run.
    let t0 = Instant::now();
    let (_, _, code) = run(&["replay", s(&file), "--speed", "4", "--format", "csv"]);
    assert_eq!(code, 0);
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(300),
        "1.5 s at x4 takes about 0.37 s: {took:?}"
    );
}

#[test]
fn sigint_ends_the_file_properly() {
    let file = temp("sigint.mcap");
    let mut child = rover()
        .args(["--sim", "record", "--out", s(&file), "--rate", "20"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_readings(&file);
    signal(&child, "-INT");
    let status = wait(&mut child, Duration::from_secs(10));
    assert_eq!(status.code(), Some(0));
    let bytes = std::fs::read(&file).unwrap();
    assert!(bytes.ends_with(b"\x89MCAP0\r\n"), "the footer's magic");
    let run_ = Recording::open(&file).unwrap();
    assert!(run_.truncated().is_none());
    assert!(run_.readings().count() > 3);
    // The last command puts telemetry back off (it was off at the start).
    let last_command = run_.entries().iter().rev().find_map(|e| match &e.event {
        Event::Command { id, mailbox, .. } => Some((id.value(), mailbox[0])),
        _ => None,
    });
    assert_eq!(last_command, Some((0x0019, 0)));
}

#[test]
fn sigkill_leaves_a_file_replay_reads_up_to_its_last_chunk() {
    let file = temp("sigkill.mcap");
    let mut child = rover()
        .args(["--sim", "record", "--out", s(&file), "--rate", "20"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_readings(&file);
    thread::sleep(Duration::from_millis(1300));
    child.kill().unwrap();
    let _ = child.wait();
    let bytes = std::fs::read(&file).unwrap();
    assert!(
        !bytes.ends_with(b"\x89MCAP0\r\n"),
        "no footer after SIGKILL"
    );
    let (out, err, code) = run(&["replay", s(&file), "--format", "csv"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("cut short"), "{err}");
    assert!(out.lines().count() > 5, "{out}");
    let (_, err, code) = run(&["plot", s(&file), "--out", s(&temp("sigkill.svg"))]);
    assert_eq!(code, 0, "{err}");
}

/// The text of every `<text>` element.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = t.split_once('>')?.1;
            Some(body.split_once("</text>")?.0.trim().to_owned())
        })
        .collect()
}

fn svg_checks(svg: &str) {
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    let texts = svg_texts(svg);
    for text in [
        "acceleration (m/s²)",
        "angular rate (rad/s)",
        "TOF distance (m)",
        "motor currents (A)",
        "throttles (%)",
        "path (m), ground truth",
        "accel x",
        "accel z",
        "gyro z",
        "I1",
        "I4",
        "CSA full scale ±0.825 A",
        "M1",
        "M4",
        "t (s)",
        "x (m)",
    ] {
        assert!(
            texts.iter().any(|t| t == text),
            "no text {text:?} in {texts:?}"
        );
    }
    // Series are polylines: 3 accel, 3 gyro, TOF, 4 currents and 2 full
    // scale lines, 4 throttles, the path, and the legend's samples.
    let lines = svg.matches("<polyline").count();
    assert!(lines >= 18, "{lines} polylines");
    // The TOF panel has data once MODI is on.
    assert!(!texts.iter().any(|t| t.contains("no data")));
    // Tick labels on the axes: numbers.
    let numbers = texts.iter().filter(|t| t.parse::<f64>().is_ok()).count();
    assert!(numbers > 40, "{numbers} tick labels");
}

#[test]
fn demo_record_and_plot_as_svg_and_png() {
    let file = demo_file();
    let run_ = Recording::open(file).unwrap();
    let poses = run_
        .entries()
        .iter()
        .filter(|e| matches!(e.event, Event::Pose(_)))
        .count();
    assert!(poses > 20, "{poses}");
    assert!(
        run_.readings().any(|r| r.tof_mm() > 0),
        "MODI is on in the demo"
    );

    let svg_path = temp("demo.svg");
    let (_, err, code) = run(&["plot", s(file), "--out", s(&svg_path)]);
    assert_eq!(code, 0, "{err}");
    svg_checks(&std::fs::read_to_string(&svg_path).unwrap());

    let png_path = temp("demo.png");
    let (_, err, code) = run(&["plot", s(file), "--out", s(&png_path), "--size", "800x600"]);
    assert_eq!(code, 0, "{err}");
    match roverhat_cli::cmd::plot::find_font() {
        Ok(_) => {
            let decoder =
                png::Decoder::new(std::io::Cursor::new(std::fs::read(&png_path).unwrap()));
            let mut reader = decoder.read_info().unwrap();
            let mut buf = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut buf).unwrap();
            assert_eq!((info.width, info.height), (800, 600));
            let px: Vec<[u8; 3]> = buf[..info.buffer_size()]
                .chunks(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let count = |rgb: [u8; 3]| px.iter().filter(|p| **p == rgb).count();
            // Axes and text are black; series in their colours.
            assert!(count([0, 0, 0]) > 2000, "axes and text");
            assert!(count([214, 39, 40]) > 100, "accel x / gyro x");
            assert!(count([148, 103, 189]) > 100, "TOF, I4, M4");
            assert!(count([31, 119, 180]) > 100, "I1, M1, path");
            // Text is anti-aliased: grey levels between black and white.
            let greys = px
                .iter()
                .filter(|p| p[0] == p[1] && p[1] == p[2] && (40..200).contains(&p[0]))
                .count();
            assert!(greys > 200, "anti-aliased text: {greys}");
        }
        Err(_) => {
            // No font on this machine: an SVG beside it, and a note.
            assert!(
                err.contains("writing") && err.contains("as SVG instead"),
                "{err}"
            );
            svg_checks(&std::fs::read_to_string(png_path.with_extension("svg")).unwrap());
        }
    }
}

#[test]
fn dashboard_replays_a_recording_with_pause_and_step_keys() {
    let file = demo_file();
    let frames = |keys: &str, n: &str| -> Vec<Value> {
        use std::io::Write;
        let mut args = vec![
            "--json",
            "dashboard",
            "--replay",
            s(file),
            "--frames",
            n,
            "--interval",
            "200ms",
            "--size",
            "100x30",
        ];
        if !keys.is_empty() {
            args.push("--keys-from-stdin");
        }
        let mut child = rover()
            .args(&args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(keys.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    // Playing: each frame is 100 ms further on, the charts fill.
    let played = frames("", "3");
    let t: Vec<f64> = played.iter().map(|f| f["t_s"].as_f64().unwrap()).collect();
    assert_eq!(t, [0.2, 0.4, 0.6]);
    let text = played[2]["lines"].to_string();
    assert!(
        text.contains("replay demo-shared.mcap") && text.contains("playing"),
        "{text}"
    );
    assert!(
        text.contains("accel (g)") && text.contains("Central"),
        "{text}"
    );
    // Space pauses: the position stays; `.` steps one reading on. (The
    // end of a key script quits, so the scripts wait at their end.)
    let paused = frames("space\nwait 5s\n", "2");
    assert_eq!(paused[0]["paused"], true);
    assert_eq!(paused[0]["t_s"], paused[1]["t_s"]);
    let stepped = frames("space\n.\nwait 5s\n", "1");
    assert!(
        stepped[0]["t_s"].as_f64().unwrap() > 0.1,
        "{}",
        stepped[0]["t_s"]
    );
    // A link flag with --replay is a usage error.
    let (_, err, code) = run(&["--sim", "dashboard", "--replay", s(file), "--once"]);
    assert_eq!(code, 2);
    assert!(err.contains("drop the link flags"), "{err}");
}

#[test]
fn png_without_a_font_falls_back_to_svg_and_says_so() {
    let file = demo_file();
    let png_path = temp("nofont.png");
    let out = rover()
        .args(["plot", s(file), "--out", s(&png_path)])
        .env("ROVER_FONT", "/nonexistent/font.ttf")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("a PNG needs a font") && err.contains("as SVG instead"),
        "{err}"
    );
    assert!(!png_path.exists());
    svg_checks(&std::fs::read_to_string(png_path.with_extension("svg")).unwrap());
}

#[test]
fn sim_record_keeps_the_ground_truth_of_a_served_twin() {
    let file = temp("served.mcap");
    let mut child = rover()
        .args([
            "sim",
            "--tcp",
            "127.0.0.1:0",
            "--nvm",
            ":memory:",
            "--record",
            s(&file),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let banner = lines.next().unwrap().unwrap();
    let addr = banner.strip_prefix("tcp: ").unwrap().to_owned();
    let (_, err, code) = run(&["--tcp", &addr, "throttle", "1=30", "2=30", "3=30", "4=30"]);
    assert_eq!(code, 0, "{err}");
    thread::sleep(Duration::from_millis(400));
    signal(&child, "-INT");
    assert_eq!(wait(&mut child, Duration::from_secs(10)).code(), Some(0));
    let run_ = Recording::open(&file).unwrap();
    assert!(run_.truncated().is_none());
    let twin: Vec<_> = run_
        .entries()
        .iter()
        .filter_map(|e| match &e.event {
            Event::Twin(t) => Some(t.clone()),
            _ => None,
        })
        .collect();
    assert!(twin.len() > 3, "{}", twin.len());
    assert!(twin.iter().any(|t| t.throttles == [30; 4]));
    assert!(
        twin.last().unwrap().x_m > twin.first().unwrap().x_m,
        "it drove forward"
    );
}

#[test]
fn bad_files_exit_2_with_the_reason() {
    let empty = temp("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let text = temp("text.mcap");
    std::fs::write(&text, b"seq,t_s\n0,0.1\n").unwrap();
    let header = temp("header.mcap");
    std::fs::write(&header, b"\x89MCAP0\r\n\x01\x10\x00\x00").unwrap();
    let foreign = temp("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::fs::File::create(&foreign).unwrap()).unwrap();
        let ch = w
            .add_channel(0, "/camera/image", "raw", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 1,
                log_time: 1,
                publish_time: 1,
            },
            b"\x00",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let missing = temp("missing.mcap");
    for (file, reason) in [
        (&empty, "empty"),
        (&text, "not an MCAP file"),
        (&header, "no message could be read"),
        (&foreign, "not a roverhat recording"),
        (&missing, "cannot read"),
    ] {
        for cmd in ["replay", "plot"] {
            let svg = temp("bad.svg");
            let args: Vec<&str> = if cmd == "replay" {
                vec!["replay", s(file)]
            } else {
                vec!["plot", s(file), "--out", s(&svg)]
            };
            let (out, err, code) = run(&args);
            assert_eq!(code, 2, "{cmd} {file:?}: {err}");
            assert!(out.is_empty(), "{out}");
            assert!(
                err.contains(reason) && err.contains(s(file)),
                "{cmd}: {err}"
            );
        }
    }
    let (_, err, code) = run(&["replay", s(&foreign), "--speed", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("max"), "{err}");
    let (_, err, code) = run(&["plot", s(&foreign), "--out", "x.jpg"]);
    assert_eq!(code, 2);
    assert!(err.contains(".svg or .png"), "{err}");
    let (_, err, code) = run(&["--sim", "record", "--out", "/nonexistent/dir/x.mcap"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/dir/x.mcap"), "{err}");
}

/// The official reader (PyPI `mcap`) opens a recording, finds every
/// channel JSON with a JSON Schema, and decodes every message. Runs when
/// `ROVERHAT_PYTHON_MCAP` names a Python that has the package (`.ci/run`
/// makes one); fails, rather than skips, when it names one that does not.
#[test]
fn the_official_python_reader_accepts_the_file() {
    let Some(python) = std::env::var_os("ROVERHAT_PYTHON_MCAP") else {
        eprintln!("ROVERHAT_PYTHON_MCAP is not set: the Python mcap check does not run here");
        return;
    };
    let file = demo_file();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap_check.py");
    let out = Process::new(&python)
        .arg(&script)
        .arg(file)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    let ours = Recording::open(file).unwrap();
    assert_eq!(v["messages"], ours.entries().len() as u64);
    for topic in record::CHANNELS {
        assert_eq!(
            v["channels"][topic]["schema_encoding"], "jsonschema",
            "{topic}: {v}"
        );
        assert_eq!(v["channels"][topic]["message_encoding"], "json");
        assert_eq!(
            v["channels"][topic]["count"],
            ours.counts().get(topic).copied().unwrap_or(0)
        );
    }
    assert_eq!(
        v["channels"]["/roverhat/pose"]["schema"],
        "foxglove.PoseInFrame"
    );
    assert_eq!(v["channels"]["/tf"]["schema"], "foxglove.FrameTransform");
}
