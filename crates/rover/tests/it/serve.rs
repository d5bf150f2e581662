//! `rover serve`'s routes on the twin: the token in front of every route,
//! the `Origin` check of the WebSockets, commands and their errors, the
//! drive over `/api/ws` (one driver, the board's own 250 ms stop), and
//! the `--server` link of the SDK through it.

use std::net::SocketAddr;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use roverhat::sim::{SimHandle, TwinConfig};
use roverhat::transport::server::ServerTransport;
use roverhat::{Config, Rover};
use roverhat_cli::cmd::serve::auth::Token;
use roverhat_cli::cmd::serve::board;
use roverhat_cli::cmd::serve::routes::{self, AppState};
use serde_json::Value;
use tower::ServiceExt;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

const TOKEN: &str = "t0ken-for-tests";

fn app() -> (axum::Router, SimHandle) {
    let sim = SimHandle::new(TwinConfig::default()).unwrap();
    let rover = Rover::new(sim.transport()).with_config(sim.client_config());
    let (jobs, queue) = mpsc::channel();
    let (shared, _board) = board::start(rover, queue);
    let state =
        AppState::new(Token::new(TOKEN).unwrap(), jobs, shared).with_twin(Some(sim.clone()));
    (routes::router(state), sim)
}

/// A real listener on 127.0.0.1 over a fresh twin, on its own thread.
fn listen() -> (SocketAddr, SimHandle) {
    let (router, sim) = app();
    let std_listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    std_listener.set_nonblocking(true).unwrap();
    let addr = std_listener.local_addr().unwrap();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(std_listener).unwrap();
            axum::serve(listener, router).await.unwrap();
        });
    });
    (addr, sim)
}

const ROUTES: &[(&str, &str)] = &[
    ("GET", "/"),
    ("GET", "/app.js"),
    ("GET", "/app.css"),
    ("GET", "/api/reading"),
    ("GET", "/api/status"),
    ("POST", "/api/command"),
    ("POST", "/api/kill"),
    ("GET", "/api/ws"),
    ("GET", "/api/uart"),
];

async fn call(
    router: &axum::Router,
    req: Request<Body>,
) -> (StatusCode, axum::http::HeaderMap, String) {
    let res = router.clone().oneshot(req).await.unwrap();
    let status = res.status();
    let headers = res.headers().clone();
    let body = res.into_body().collect().await.unwrap().to_bytes();
    (status, headers, String::from_utf8_lossy(&body).into_owned())
}

fn json(body: &str) -> Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}"))
}

fn command(cmd: &str) -> Request<Body> {
    Request::post("/api/command")
        .header("authorization", format!("Bearer {TOKEN}"))
        .header("content-type", "application/json")
        .body(Body::from(
            serde_json::json!({ "command": cmd }).to_string(),
        ))
        .unwrap()
}

#[tokio::test]
async fn every_route_is_401_without_the_token_and_nothing_moves() {
    let (router, sim) = app();
    for (method, path) in ROUTES {
        for auth in [
            None,
            Some("Bearer wrong"),
            Some("Bearer t0ken-for-test"),
            Some(TOKEN),
        ] {
            let mut req = Request::builder().method(*method).uri(*path);
            if let Some(a) = auth {
                req = req.header("authorization", a);
            }
            let body = if *path == "/api/command" {
                Body::from("{\"command\": \"throttle 1=50\"}")
            } else {
                Body::empty()
            };
            let (status, _, text) = call(
                &router,
                req.header("content-type", "application/json")
                    .body(body)
                    .unwrap(),
            )
            .await;
            assert_eq!(
                status,
                StatusCode::UNAUTHORIZED,
                "{method} {path} with {auth:?}"
            );
            if path.starts_with("/api/") {
                assert!(
                    json(&text)["error"].as_str().unwrap().starts_with("401"),
                    "{text}"
                );
            } else {
                assert!(text.contains("401: this rover needs its token"), "{text}");
            }
        }
        // A wrong token in the query or the cookie is refused too.
        let req = Request::builder()
            .method(*method)
            .uri(format!("{path}?token=nope"))
            .header("cookie", "rover_token=nope")
            .body(Body::empty())
            .unwrap();
        assert_eq!(
            call(&router, req).await.0,
            StatusCode::UNAUTHORIZED,
            "{path}"
        );
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(
        sim.view().throttles,
        [0; 4],
        "a refused command reached the board"
    );
}

#[tokio::test]
async fn with_the_token_every_get_is_200() {
    let (router, _sim) = app();
    for (method, path) in ROUTES
        .iter()
        .filter(|(m, p)| *m == "GET" && !p.ends_with("ws") && !p.ends_with("uart"))
    {
        let req = Request::builder()
            .method(*method)
            .uri(*path)
            .header("authorization", format!("Bearer {TOKEN}"))
            .body(Body::empty())
            .unwrap();
        let (status, headers, _) = call(&router, req).await;
        assert_eq!(status, StatusCode::OK, "{path}");
        assert!(
            headers.get("set-cookie").is_none(),
            "a header token sets no cookie"
        );
    }
    // The token in the query: 200 and the page's cookie, HttpOnly and SameSite=Strict.
    let req = Request::get(format!("/?token={TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let (status, headers, body) = call(&router, req).await;
    assert_eq!(status, StatusCode::OK);
    assert!(body.contains("<canvas id=\"chart-accel\""), "{body}");
    let cookie = headers.get("set-cookie").unwrap().to_str().unwrap();
    assert_eq!(
        cookie,
        format!("rover_token={TOKEN}; Path=/; HttpOnly; SameSite=Strict")
    );
    // The cookie alone lets the page's requests through.
    let req = Request::get("/api/status")
        .header("cookie", format!("other=1; rover_token={TOKEN}"))
        .body(Body::empty())
        .unwrap();
    assert_eq!(call(&router, req).await.0, StatusCode::OK);
    // Nothing of the page comes from elsewhere.
    for asset in [
        include_str!("../../web/index.html"),
        include_str!("../../web/app.js"),
        include_str!("../../web/app.css"),
    ] {
        assert!(
            !asset.contains("http://") && !asset.contains("https://") && !asset.contains("//cdn")
        );
    }
}

#[tokio::test]
async fn reading_and_status_fields() {
    let (router, _sim) = app();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let req = Request::get("/api/reading")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let r = json(&call(&router, req).await.2);
    assert_eq!(
        routes::keys(&r),
        ["accel_mps2", "age_ms", "currents_a", "gyro_rad_s", "tof_m"]
    );
    // The twin at rest: gravity on Z.
    assert!(
        (r["accel_mps2"][2].as_f64().unwrap() - 9.8).abs() < 0.2,
        "{r}"
    );
    assert!(r["age_ms"].as_u64().unwrap() < 200, "{r}");
    let req = Request::get("/api/status")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let s = json(&call(&router, req).await.2);
    assert_eq!(s["telemetry"], true, "{s}");
    assert_eq!(s["link_ok"], true, "{s}");
    assert_eq!(s["driver"], Value::Null, "{s}");
    assert!(s["stats"]["responses"].as_u64().unwrap() >= 2, "{s}");
    // D16: CSA gain code 3 (the default) is 0.825 A full scale.
    assert_eq!(s["csa_full_scale_a"][0].as_f64().unwrap() as f32, 0.825);
    // The twin tells what the UART cannot: its BLE role and LEDs (D19).
    assert_eq!(s["ble_role"], "central", "{s}");
    assert_eq!(s["leds"].as_array().map(Vec::len), Some(4), "{s}");
}

#[tokio::test]
async fn commands_of_the_vocabulary_and_their_errors() {
    let (router, sim) = app();
    let (status, _, body) = call(&router, command("throttle 1=50 2=-40")).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let r = json(&body);
    assert_eq!(
        (r["code"].as_str(), r["command_id"].as_u64()),
        (Some("SUCCESS"), Some(5)),
        "{r}"
    );
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [50, -40, 0, 0])
        .is_some());

    // The vocabulary's own message, 400, nothing sent.
    let (status, _, body) = call(&router, command("throttle 1=150")).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(
        json(&body)["error"]
            .as_str()
            .unwrap()
            .contains("-100 to 100"),
        "{body}"
    );
    let (status, _, body) = call(&router, command("trottle 1=5")).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(
        json(&body)["error"].as_str().unwrap().contains("throttle"),
        "{body}"
    );
    let req = Request::post("/api/command")
        .header("authorization", format!("Bearer {TOKEN}"))
        .header("content-type", "application/json")
        .body(Body::from("{not json"))
        .unwrap();
    assert_eq!(call(&router, req).await.0, StatusCode::BAD_REQUEST);

    // The board's own refusal comes back as its code.
    let (status, _, body) = call(&router, command("raw 0x0003 65")).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(json(&body)["code"], "INV_PARAM", "{body}");

    let req = Request::post("/api/kill")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let (status, _, body) = call(&router, req).await;
    assert_eq!(
        (status, json(&body)["command_id"].as_u64()),
        (StatusCode::OK, Some(7)),
        "{body}"
    );
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [0; 4])
        .is_some());
}

type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>;

fn socket(
    addr: SocketAddr,
    path: &str,
    headers: &[(&'static str, String)],
) -> Result<Socket, tungstenite::Error> {
    let mut req = format!("ws://{addr}{path}").into_client_request().unwrap();
    for (k, v) in headers {
        req.headers_mut().insert(*k, v.parse().unwrap());
    }
    tungstenite::connect(req).map(|(ws, _)| ws)
}

fn status_of(e: tungstenite::Error) -> u16 {
    match e {
        tungstenite::Error::Http(r) => r.status().as_u16(),
        other => panic!("not an HTTP refusal: {other}"),
    }
}

fn next_json(ws: &mut Socket) -> Value {
    loop {
        if let Message::Text(t) = ws.read().unwrap() {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

#[test]
fn websockets_check_the_token_and_the_origin() {
    let (addr, _sim) = listen();
    let cookie = ("cookie", format!("rover_token={TOKEN}"));
    for path in ["/api/ws", "/api/uart"] {
        assert_eq!(status_of(socket(addr, path, &[]).unwrap_err()), 401);
        // Another site's page, even with the cookie.
        let evil = ("origin", String::from("http://evil.example"));
        assert_eq!(
            status_of(socket(addr, path, &[cookie.clone(), evil]).unwrap_err()),
            403
        );
        let other_port = ("origin", format!("http://127.0.0.1:{}", addr.port() + 1));
        assert_eq!(
            status_of(socket(addr, path, &[cookie.clone(), other_port]).unwrap_err()),
            403
        );
        // The page itself.
        let own = ("origin", format!("http://{addr}"));
        socket(addr, path, &[cookie.clone(), own]).unwrap();
    }
}

#[test]
fn one_driver_drives_and_the_board_stops_by_itself() {
    let (addr, sim) = listen();
    let auth = [("authorization", format!("Bearer {TOKEN}"))];
    let mut a = socket(addr, "/api/ws", &auth).unwrap();
    let mut b = socket(addr, "/api/ws", &auth).unwrap();
    let me_a = next_json(&mut a)["hello"]["client"].as_u64().unwrap();
    let me_b = next_json(&mut b)["hello"]["client"].as_u64().unwrap();

    // Readings and status come at a steady rate.
    let t0 = Instant::now();
    let mut pushes = 0;
    while pushes < 5 {
        if next_json(&mut a).get("reading").is_some() {
            pushes += 1;
        }
    }
    let took = t0.elapsed();
    assert!(
        took > Duration::from_millis(300) && took < Duration::from_millis(900),
        "{took:?}"
    );

    // Tank: left side motors 1 and 3, right 2 and 4.
    a.send(Message::text("{\"drive\": {\"left\": 60, \"right\": -30}}"))
        .unwrap();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles
            == [60, -30, 60, -30])
        .is_some());
    // Arcade axes, mixed as teleop mixes them.
    a.send(Message::text(
        "{\"drive\": {\"forward\": 50, \"turn\": 50}}",
    ))
    .unwrap();
    let moving = sim.wait_for(Duration::from_secs(1), |v| v.throttles == [50, 0, 50, 0]);
    assert!(moving.is_some());

    // The second client watches: its drive is refused and it sees who drives.
    b.send(Message::text(
        "{\"drive\": {\"left\": -100, \"right\": -100}}",
    ))
    .unwrap();
    let refused = loop {
        let m = next_json(&mut b);
        if let Some(e) = m.get("error") {
            break e.as_str().unwrap().to_owned();
        }
    };
    assert!(
        refused.contains("another client holds the drive"),
        "{refused}"
    );
    let seen = loop {
        let m = next_json(&mut b);
        if let Some(s) = m.get("status") {
            break s["driver"].as_u64();
        }
    };
    assert_eq!(seen, Some(me_a));

    // No newer drive: the board itself stops the motors after 250 ms (D8).
    let last = sim.now_us();
    let stopped = sim
        .wait_for(Duration::from_secs(2), |v| v.throttles == [0; 4])
        .unwrap();
    let after_ms = (stopped.t_us - last) / 1000;
    assert!(
        after_ms <= 250 + 30,
        "stopped {after_ms} ms after the last drive"
    );

    // An explicit take-over, then the new driver drives.
    b.send(Message::text("\"take\"")).unwrap();
    b.send(Message::text("{\"drive\": {\"left\": 20, \"right\": 20}}"))
        .unwrap();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [20; 4])
        .is_some());
    let driver = loop {
        let m = next_json(&mut a);
        if let Some(s) = m.get("status") {
            if s["driver"].as_u64() == Some(me_b) {
                break me_b;
            }
        }
    };
    assert_eq!(driver, me_b);
    // The driver's socket closes: the motors stop at once, not after the timeout.
    b.send(Message::text("{\"drive\": {\"left\": 20, \"right\": 20}}"))
        .unwrap();
    std::thread::sleep(Duration::from_millis(30));
    b.close(None).unwrap();
    let t0 = Instant::now();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [0; 4])
        .is_some());
    assert!(
        t0.elapsed() < Duration::from_millis(200),
        "{:?}",
        t0.elapsed()
    );

    // STOP from anyone.
    a.send(Message::text("{\"drive\": {\"left\": 40, \"right\": 40}}"))
        .unwrap();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [40; 4])
        .is_some());
    a.send(Message::text("\"stop\"")).unwrap();
    assert!(sim
        .wait_for(Duration::from_millis(100), |v| v.throttles == [0; 4])
        .is_some());
    // Nonsense gets a message, not a closed socket.
    a.send(Message::text("{\"fly\": 1}")).unwrap();
    let e = loop {
        if let Some(e) = next_json(&mut a).get("error") {
            break e.as_str().unwrap().to_owned();
        }
    };
    assert!(e.contains("not a message of /api/ws"), "{e}");
}

#[test]
fn the_sdk_reaches_the_board_through_the_server() {
    let (addr, sim) = listen();
    let url = format!("http://{addr}");
    let link = ServerTransport::connect(&url, TOKEN).unwrap();
    let mut rover = Rover::new(link).with_config(Config::default().timeout(Duration::from_secs(1)));
    assert!(rover.link_name().contains(&url), "{}", rover.link_name());
    let reading = rover.read_sensors().unwrap();
    assert!((reading.accel_mps2()[2] - 9.8).abs() < 0.2);
    rover
        .set_all([50, 0, 0, -25].map(|p| roverhat::Throttle::new(p).unwrap()))
        .unwrap();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [50, 0, 0, -25])
        .is_some());
    // The board's refusal comes through as the SDK's error.
    let e = rover.send_raw(0x0003, [0x65; 20]).unwrap_err();
    assert!(e.is_device_error(), "{e}");
    rover.kill().unwrap();
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles == [0; 4])
        .is_some());

    let e = ServerTransport::connect(&url, "wrong").unwrap_err();
    assert!(e.to_string().contains("401"), "{e}");
}

#[test]
fn the_cli_over_the_server_link() {
    let (addr, sim) = listen();
    let url = format!("http://{addr}");
    let r = roverhat_cli::run([
        "rover", "--server", &url, "--token", TOKEN, "throttle", "3=35",
    ]);
    assert_eq!(r.exit.code(), 0, "{}", r.stderr);
    assert!(sim
        .wait_for(Duration::from_secs(1), |v| v.throttles[2] == 35)
        .is_some());
    let r = roverhat_cli::run([
        "rover", "--server", &url, "--token", TOKEN, "--json", "watch", "--count", "3",
    ]);
    assert_eq!(r.exit.code(), 0, "{}", r.stderr);
    assert_eq!(r.stdout.lines().count(), 3, "{}", r.stdout);
    // Wrong token: the link fails (exit 3); no token at all is a usage error.
    let r = roverhat_cli::run(["rover", "--server", &url, "--token", "nope", "nop"]);
    assert_eq!(r.exit.code(), 3, "{}", r.stderr);
    assert!(r.stderr.contains("401"), "{}", r.stderr);
    if std::env::var_os("ROVER_TOKEN").is_none() {
        let r = roverhat_cli::run(["rover", "--server", &url, "nop"]);
        assert_eq!(r.exit.code(), 2, "{}", r.stderr);
        assert!(r.stderr.contains("ROVER_TOKEN"), "{}", r.stderr);
    }
}
