//! `rover serve` in a real browser: headless Chromium driven through
//! chromedriver (WebDriver), against the twin served on TCP with its
//! event trace, so what the page does is checked on the board's side.
//!
//! Runs when `ROVER_BROWSER_TESTS=1` (CI installs Debian's `chromium` and
//! `chromium-driver` first); then a missing browser or driver fails the
//! test. Without the variable the test returns at once. With
//! `ROVER_SCREENSHOTS=DIR` it also writes the page's screenshots at a
//! desktop and a phone width (`serve-desktop.png`, `serve-phone.png`).

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use fantoccini::actions::{
    InputSource, MouseActions, PointerAction, TouchActions, MOUSE_BUTTON_LEFT,
};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::Value;

const TOKEN: &str = "browser-test-token";

/// A child process killed (SIGKILL) when dropped.
struct Kid(Child);

impl Drop for Kid {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn find(tool: &str, env: &str) -> PathBuf {
    if let Some(p) = std::env::var_os(env) {
        return PathBuf::from(p);
    }
    for dir in ["/usr/bin", "/usr/lib/chromium", "/usr/local/bin"] {
        let p = Path::new(dir).join(tool);
        if p.exists() {
            return p;
        }
    }
    panic!(
        "ROVER_BROWSER_TESTS is set but {tool} was not found (apt-get install chromium \
         chromium-driver, or set {env})"
    );
}

/// The twin on TCP with its trace in `trace`; returns its address.
fn twin(trace: &Path) -> (Kid, String) {
    let mut child = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "sim",
            "--tcp",
            "127.0.0.1:0",
            "--nvm",
            ":memory:",
            "--seed",
            "7",
            "--trace",
        ])
        .arg(trace)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let banner = lines.next().unwrap().unwrap();
    let addr = banner
        .strip_prefix("tcp: ")
        .unwrap_or_else(|| panic!("{banner}"))
        .to_owned();
    (Kid(child), addr)
}

/// `rover --tcp TWIN serve`; returns the URL it printed.
fn serve(twin: &str) -> (Kid, String) {
    let http = format!("127.0.0.1:{}", free_port());
    let mut child = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args(["--tcp", twin, "serve", "--http", &http, "--token", TOKEN])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let banner = lines.next().unwrap().unwrap();
    let url = banner
        .strip_prefix("rover serve: ")
        .unwrap_or_else(|| panic!("{banner}"))
        .to_owned();
    assert_eq!(url, format!("http://{http}/?token={TOKEN}"));
    (Kid(child), url)
}

/// The twin's `motors` events so far: (virtual ms, throttles).
fn motors(trace: &Path) -> Vec<(f64, [i64; 4])> {
    events(trace)
        .iter()
        .filter(|e| e["event"] == "motors")
        .map(|e| {
            let t: Vec<i64> = e["throttle"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_i64().unwrap())
                .collect();
            (e["t_ms"].as_f64().unwrap(), [t[0], t[1], t[2], t[3]])
        })
        .collect()
}

fn events(trace: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(trace).unwrap_or_default();
    // The last line may be half written.
    text.lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// The trace's last events, for failure messages.
fn tail(trace: &Path) -> String {
    let evs = events(trace);
    let from = evs.len().saturating_sub(16);
    evs[from..].iter().map(|e| format!("\n  {e}")).collect()
}

fn last_motors(trace: &Path) -> Option<[i64; 4]> {
    motors(trace).last().map(|m| m.1)
}

/// Waits until the trace's latest motors satisfy `pred`; returns how long it took.
fn wait_trace(trace: &Path, within: Duration, pred: impl Fn([i64; 4]) -> bool) -> Option<Duration> {
    let t0 = Instant::now();
    while t0.elapsed() < within {
        if last_motors(trace).is_some_and(&pred) {
            return Some(t0.elapsed());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn moving(m: [i64; 4]) -> bool {
    m.iter().any(|&t| t != 0)
}

async fn browser(driver_port: u16, profile: &Path) -> Client {
    let chromium = find("chromium", "ROVER_CHROMIUM");
    let caps = serde_json::json!({
        "goog:chromeOptions": {
            "binary": chromium,
            "args": [
                "--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
                format!("--user-data-dir={}", profile.display()),
                "--window-size=1280,900",
            ],
        }
    });
    let Value::Object(caps) = caps else {
        panic!("the capabilities are a JSON object")
    };
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let url = format!("http://127.0.0.1:{driver_port}");
    let t0 = Instant::now();
    loop {
        match ClientBuilder::new(connector.clone())
            .capabilities(caps.clone())
            .connect(&url)
            .await
        {
            Ok(c) => return c,
            Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("chromedriver did not start a session: {e}"),
        }
    }
}

async fn text(c: &Client, css: &str) -> String {
    c.find(Locator::Css(css))
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

async fn wait_text(c: &Client, css: &str, within: Duration, pred: impl Fn(&str) -> bool) -> String {
    let t0 = Instant::now();
    loop {
        let t = text(c, css).await;
        if pred(&t) || t0.elapsed() > within {
            return t;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Presses on the joystick and drags it up and a little right; the
/// pointer stays down until [`release`].
async fn drag(c: &Client) {
    let stick = c.find(Locator::Css("#stick")).await.unwrap();
    let actions = MouseActions::new("mouse".into())
        .then(PointerAction::MoveToElement {
            element: stick,
            duration: None,
            x: 0,
            y: 0,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::MoveBy {
            duration: Some(Duration::from_millis(100)),
            x: 30,
            y: -90,
        });
    c.perform_actions(actions).await.unwrap();
}

async fn release(c: &Client) {
    let actions = MouseActions::new("mouse".into()).then(PointerAction::Up {
        button: MOUSE_BUTTON_LEFT,
    });
    c.perform_actions(actions).await.unwrap();
    c.release_actions().await.unwrap();
}

async fn open_page(c: &Client, url: &str) {
    c.goto(url).await.unwrap();
    let state = wait_text(c, "#link-state", Duration::from_secs(5), |t| {
        t.starts_with("connected")
    })
    .await;
    assert!(
        state.starts_with("connected"),
        "the page did not connect: {state}"
    );
}

#[test]
fn the_dashboard_in_chromium() {
    if std::env::var_os("ROVER_BROWSER_TESTS").is_none() {
        eprintln!("the browser test runs with ROVER_BROWSER_TESTS=1 (chromium and chromium-driver installed)");
        return;
    }
    let driver = find("chromedriver", "ROVER_CHROMEDRIVER");
    let dir = std::env::temp_dir().join(format!("rover-browser-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The trace and the fresh browser profile go, pass or fail.
    let _cleanup = RemoveDir(dir.clone());
    let trace = dir.join("trace.jsonl");
    let (_twin, twin_addr) = twin(&trace);
    let (mut server, url) = serve(&twin_addr);
    let base = url.split('?').next().unwrap().to_owned();
    let driver_port = free_port();
    let _driver = Kid(Process::new(driver)
        .arg(format!("--port={driver_port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap());
    let shots = std::env::var_os("ROVER_SCREENSHOTS").map(PathBuf::from);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let c = browser(driver_port, &dir.join("profile")).await;

        // Without the token: the 401 page and nothing else.
        c.goto(&base).await.unwrap();
        let msg = text(&c, "#unauthorized").await;
        assert!(msg.starts_with("401"), "{msg}");

        // With it: the page connects and the readings change.
        open_page(&c, &url).await;
        let first = wait_text(&c, "#accel-value", Duration::from_secs(3), |t| {
            !t.is_empty()
        })
        .await;
        assert_eq!(first.split(' ').count(), 3, "{first}");
        let later = wait_text(&c, "#gyro-value", Duration::from_secs(3), |t| !t.is_empty()).await;
        let changed = wait_text(&c, "#gyro-value", Duration::from_secs(3), |t| t != later).await;
        assert_ne!(changed, later, "the readings do not change");
        assert!(text(&c, "#stats").await.contains("commands sent"));

        // Dragging the joystick moves the twin's motors; the page shows it.
        drag(&c).await;
        assert!(
            wait_trace(&trace, Duration::from_secs(2), moving).is_some(),
            "the drag moved no motor"
        );
        let bar = wait_text(&c, "#throttle-1-text", Duration::from_secs(2), |t| t != "0").await;
        assert_ne!(bar, "0");
        assert_eq!(text(&c, "#driver").await, "you drive");
        if let Some(dir) = &shots {
            tokio::time::sleep(Duration::from_millis(4000)).await;
            std::fs::write(dir.join("serve-desktop.png"), c.screenshot().await.unwrap()).unwrap();
        }
        release(&c).await;
        assert!(
            wait_trace(&trace, Duration::from_millis(400), |m| !moving(m)).is_some(),
            "letting go did not stop"
        );

        // STOP stops at once, pressed by a second finger while the stick
        // is still held.
        drag(&c).await;
        assert!(wait_trace(&trace, Duration::from_secs(2), moving).is_some());
        let stop = c.find(Locator::Css("#stop")).await.unwrap();
        let finger = TouchActions::new("finger".into())
            .then(PointerAction::MoveToElement {
                element: stop,
                duration: None,
                x: 0,
                y: 0,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            });
        let t0 = Instant::now();
        c.perform_actions(finger).await.unwrap();
        let took = wait_trace(&trace, Duration::from_secs(1), |m| !moving(m));
        let took = took.map(|_| t0.elapsed());
        assert_eq!(text(&c, "#sent").await, "STOP");
        // Well inside the drive's own 250 ms timeout, with room for a
        // loaded machine.
        assert!(
            took.is_some_and(|t| t < Duration::from_millis(200)),
            "STOP took {took:?}: {}",
            tail(&trace)
        );
        // On the board's side it was the Kill (0x0007) that stopped them,
        // not the drive's own timeout running out.
        let evs = events(&trace);
        let (stop_at, _) = *motors(&trace).iter().rev().find(|m| m.1 == [0; 4]).unwrap();
        // The Kill's answer is logged when it leaves the twin, a few
        // milliseconds after the motors stop; a drive's timeout would be
        // 250 ms after the last drive, with no Kill near it.
        let killed = evs.iter().any(|e| {
            e["event"] == "response"
                && e["command_id"] == 7
                && (-5.0..50.0).contains(&(e["t_ms"].as_f64().unwrap() - stop_at))
        });
        assert!(killed, "no Kill at {stop_at} ms: {}", tail(&trace));
        // And it stays stopped while the stick is held.
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(last_motors(&trace), Some([0; 4]));
        release(&c).await;

        if let Some(dir) = &shots {
            c.set_window_size(412, 915).await.unwrap();
            drag(&c).await;
            tokio::time::sleep(Duration::from_millis(4000)).await;
            std::fs::write(dir.join("serve-phone.png"), c.screenshot().await.unwrap()).unwrap();
            release(&c).await;
            c.set_window_size(1280, 900).await.unwrap();
        }

        // Closing the tab while driving: the motors stop within 300 ms.
        let page = c.window().await.unwrap();
        let keeper = c.new_window(true).await.unwrap();
        c.switch_to_window(page).await.unwrap();
        drag(&c).await;
        assert!(wait_trace(&trace, Duration::from_secs(2), moving).is_some());
        std::thread::sleep(Duration::from_millis(300));
        assert!(
            last_motors(&trace).is_some_and(moving),
            "still driving before the close"
        );
        let t0 = Instant::now();
        c.close_window().await.unwrap();
        let took =
            wait_trace(&trace, Duration::from_secs(1), |m| m == [0; 4]).map(|_| t0.elapsed());
        assert!(
            took.is_some_and(|t| t <= Duration::from_millis(300)),
            "closing the tab stopped after {took:?}"
        );
        c.switch_to_window(keeper.handle).await.unwrap();

        // The server SIGKILLed while a browser drives: the board stops the
        // motors itself within the 250 ms of the last drive (D8).
        open_page(&c, &url).await;
        drag(&c).await;
        assert!(wait_trace(&trace, Duration::from_secs(2), moving).is_some());
        std::thread::sleep(Duration::from_millis(300));
        server.0.kill().unwrap();
        let _ = server.0.wait();
        assert!(
            wait_trace(&trace, Duration::from_secs(1), |m| m == [0; 4]).is_some(),
            "the motors kept running"
        );
        let evs = events(&trace);
        let last_drive = evs
            .iter()
            .filter(|e| e["event"] == "response" && e["command_id"] == 0x14 && e["code"] == 0)
            .filter_map(|e| e["t_ms"].as_f64())
            .next_back()
            .unwrap();
        let (stop_at, _) = *motors(&trace).iter().rev().find(|m| m.1 == [0; 4]).unwrap();
        let gap = stop_at - last_drive;
        assert!(
            gap > 0.0 && gap <= 250.0 + 15.0,
            "stopped {gap} ms after the last drive"
        );
        // The page sees the server go.
        let state = wait_text(&c, "#link-state", Duration::from_secs(3), |t| {
            t == "server lost"
        })
        .await;
        assert_eq!(state, "server lost");
        let _ = c.close().await;
    });
}

/// A directory removed when dropped.
struct RemoveDir(PathBuf);

impl Drop for RemoveDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
