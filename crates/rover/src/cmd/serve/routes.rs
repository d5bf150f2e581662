//! The routes: the page and its assets, the JSON API and the two
//! WebSockets.
//!
//! | route | what |
//! |---|---|
//! | `GET /` | the dashboard page (`/app.js`, `/app.css` beside it) |
//! | `GET /api/reading` | the latest reading, SDK field names, and its age |
//! | `GET /api/status` | link, link statistics, telemetry, throttles, who drives |
//! | `POST /api/command` | `{"command": "throttle 1=50"}`, the CLI's vocabulary |
//! | `POST /api/kill` | Kill All Motors |
//! | `GET /api/ws` | readings and status pushed; drives from the one driver |
//! | `GET /api/uart` | UART frames, binary, for the `--server` link |
//!
//! Every route is behind the token ([`super::auth`]); both WebSockets also
//! check `Origin`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::header::{CACHE_CONTROL, CONTENT_TYPE};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{middleware, Json, Router};
use roverhat::protocol::accumulator::{CommandAccumulator, Feed};
use roverhat::protocol::frame::{ResponseFrame, SensorBlock};
use roverhat::sim::{Color, Role, SimHandle, TwinView};
use roverhat::{Error, ResponseCode};
use serde::Deserialize;
use serde_json::{json, Map, Value};
use tokio::sync::oneshot;

use super::auth::{self, Token};
use super::board::{self, Job, Jobs, Shared, Snapshot};
use crate::vocab::{self, Request};

/// How often `/api/ws` pushes a reading and the status.
pub const PUSH_PERIOD: Duration = Duration::from_millis(100);

/// How long a handler waits for the board thread's answer.
const ANSWER_WAIT: Duration = Duration::from_secs(5);

/// Everything the handlers share.
#[derive(Clone)]
pub struct AppState {
    /// The token.
    pub token: Token,
    /// The board thread's queue.
    pub jobs: Jobs,
    /// The board's latest state.
    pub shared: Shared,
    /// Who holds the drive: a WebSocket client's id.
    pub driver: Arc<Mutex<Option<u64>>>,
    /// The next client id.
    next_client: Arc<AtomicU64>,
    /// The in-process twin behind the link (`--sim`): its LEDs and BLE role.
    twin: Option<SimHandle>,
}

impl AppState {
    /// The state of a server with `token` over a board thread.
    #[must_use]
    pub fn new(token: Token, jobs: Jobs, shared: Shared) -> AppState {
        AppState {
            token,
            jobs,
            shared,
            driver: Arc::new(Mutex::new(None)),
            next_client: Arc::new(AtomicU64::new(1)),
            twin: None,
        }
    }

    /// Shows the state of `twin`, the board behind the link, in the status.
    #[must_use]
    pub fn with_twin(mut self, twin: Option<SimHandle>) -> AppState {
        self.twin = twin;
        self
    }

    fn status(&self, snapshot: &Snapshot) -> Value {
        let view = self.twin.as_ref().map(SimHandle::view);
        status_json(snapshot, self.driver(), view.as_ref())
    }

    fn driver(&self) -> Option<u64> {
        *self.driver.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn set_driver(&self, f: impl FnOnce(&mut Option<u64>)) {
        f(&mut self.driver.lock().unwrap_or_else(PoisonError::into_inner));
    }

    async fn ask(&self, make: impl FnOnce(oneshot::Sender<board::Answer>) -> Job) -> board::Answer {
        let (tx, rx) = oneshot::channel();
        if self.jobs.send(make(tx)).is_err() {
            return Err(gone());
        }
        match tokio::time::timeout(ANSWER_WAIT, rx).await {
            Ok(Ok(answer)) => answer,
            _ => Err(gone()),
        }
    }
}

fn gone() -> Error {
    Error::Io {
        link: String::from("rover serve"),
        source: std::io::Error::new(std::io::ErrorKind::BrokenPipe, "the board thread stopped"),
    }
}

/// The server's routes over `state`, all behind the token.
pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/app.js", get(app_js))
        .route("/app.css", get(app_css))
        .route("/api/reading", get(reading))
        .route("/api/status", get(status))
        .route("/api/command", post(command))
        .route("/api/kill", post(kill))
        .route("/api/ws", get(ws))
        .route("/api/uart", get(uart))
        .layer(middleware::from_fn_with_state(
            state.token.clone(),
            auth::require_token,
        ))
        .with_state(state)
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(CONTENT_TYPE, kind), (CACHE_CONTROL, "no-store")], body).into_response()
}

async fn index() -> Response {
    asset(
        "text/html; charset=utf-8",
        include_str!("../../../web/index.html"),
    )
}

async fn app_js() -> Response {
    asset(
        "text/javascript; charset=utf-8",
        include_str!("../../../web/app.js"),
    )
}

async fn app_css() -> Response {
    asset(
        "text/css; charset=utf-8",
        include_str!("../../../web/app.css"),
    )
}

/// The reading as JSON: the SDK's names and units, and its age.
#[must_use]
pub fn reading_json(snapshot: &Snapshot) -> Value {
    match &snapshot.reading {
        None => Value::Null,
        Some(r) => json!({
            "accel_mps2": r.accel_mps2(),
            "gyro_rad_s": r.gyro_rad_s(),
            "tof_m": r.tof_m(),
            "currents_a": r.currents_a(),
            "age_ms": u64::try_from(r.at.elapsed().as_millis()).unwrap_or(u64::MAX),
        }),
    }
}

/// The status as JSON; `twin` is the board itself when it is the
/// in-process twin (the UART does not tell the LEDs or the BLE role).
#[must_use]
pub fn status_json(snapshot: &Snapshot, driver: Option<u64>, twin: Option<&TwinView>) -> Value {
    let s = &snapshot.stats;
    let ms = |d: Option<Duration>| d.map(|d| d.as_secs_f64() * 1000.0);
    json!({
        "link": snapshot.link,
        "link_ok": snapshot.error.is_none(),
        "link_error": snapshot.error,
        "stats": {
            "commands_sent": s.commands_sent,
            "responses": s.responses,
            "timeouts": s.timeouts,
            "retries": s.retries,
            "busy": s.busy,
            "crc_drops": s.crc_drops,
            "stale_bytes": s.stale_bytes,
            "loss": s.loss(),
            "latency_p50_ms": ms(s.latency.p50()),
            "latency_p99_ms": ms(s.latency.p99()),
        },
        "telemetry": snapshot.telemetry,
        "throttles": snapshot.throttles,
        "csa_full_scale_a": twin
            .map_or(snapshot.gains, |v| v.settings.gains)
            .map(|g| g.full_scale_amps()),
        "ble_role": twin.map(|v| match v.role {
            Role::Central => "central",
            Role::Peripheral => "peripheral",
        }),
        "leds": twin.map(|v| v.leds.0.map(|c| match c {
            Color::Off => "off",
            Color::Blue => "blue",
            Color::Green => "green",
            Color::Cyan => "cyan",
        })),
        "driver": driver,
        "drive_timeout_ms": board::DRIVE_TIMEOUT.as_millis(),
    })
}

async fn reading(State(state): State<AppState>) -> Json<Value> {
    Json(reading_json(&board::snapshot(&state.shared)))
}

async fn status(State(state): State<AppState>) -> Json<Value> {
    Json(state.status(&board::snapshot(&state.shared)))
}

/// The body of `POST /api/command`.
#[derive(Debug, Deserialize)]
pub struct CommandBody {
    /// Words of the vocabulary, such as `throttle 1=50`.
    pub command: String,
}

fn answer_json(id: roverhat::CommandId, answer: board::Answer) -> Response {
    match answer {
        Ok(reply) => Json(json!({
            "command_id": id.value(),
            "command": id.name(),
            "code": ResponseCode::Success.name(),
            "ok": true,
            "attempts": reply.attempts,
            "latency_ms": reply.latency.as_secs_f64() * 1000.0,
        }))
        .into_response(),
        Err(e) => match crate::device::device_code(&e) {
            Some(code) => Json(json!({
                "command_id": id.value(),
                "command": id.name(),
                "code": code.name(),
                "ok": false,
                "error": e.to_string(),
            }))
            .into_response(),
            None => (
                StatusCode::BAD_GATEWAY,
                Json(json!({ "ok": false, "error": e.to_string(), "hint": e.hint() })),
            )
                .into_response(),
        },
    }
}

async fn command(
    State(state): State<AppState>,
    body: Result<Json<CommandBody>, axum::extract::rejection::JsonRejection>,
) -> Response {
    let Ok(Json(body)) = body else {
        return bad_request("the body must be JSON: {\"command\": \"throttle 1=50\"}");
    };
    let words: Vec<&str> = body.command.split_whitespace().collect();
    let request = match vocab::parse(&words) {
        Ok(r) => r,
        Err(e) => return bad_request(&e.to_string()),
    };
    let id = request.command_id();
    let answer = state.ask(|tx| Job::Request(request, tx)).await;
    answer_json(id, answer)
}

fn bad_request(message: &str) -> Response {
    (
        StatusCode::BAD_REQUEST,
        Json(json!({ "ok": false, "error": message })),
    )
        .into_response()
}

async fn kill(State(state): State<AppState>) -> Response {
    let answer = state.ask(|tx| Job::Kill(Some(tx))).await;
    answer_json(roverhat::CommandId::KillAll, answer)
}

fn forbidden_origin() -> Response {
    (
        StatusCode::FORBIDDEN,
        "403 forbidden: a WebSocket from another site's page",
    )
        .into_response()
}

async fn ws(
    State(state): State<AppState>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    if !auth::origin_allowed(&headers) {
        return forbidden_origin();
    }
    upgrade.on_upgrade(move |socket| dashboard_socket(state, socket))
}

/// What a page sends on `/api/ws`.
#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClientMessage {
    /// Drive: tank sides or arcade axes, percent.
    Drive(DriveAxes),
    /// Take the drive from whoever holds it.
    Take,
    /// Give the drive back.
    Release,
    /// Kill All Motors, from anyone.
    Stop,
}

/// Tank (`left`, `right`) or arcade (`forward`, `turn`) percent.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum DriveAxes {
    /// Left and right side.
    Tank {
        /// Left side, -100..=100.
        left: f64,
        /// Right side, -100..=100.
        right: f64,
    },
    /// Forward and turn (right positive).
    Arcade {
        /// Forward, -100..=100.
        forward: f64,
        /// Turn, -100..=100.
        turn: f64,
    },
}

impl DriveAxes {
    /// Left and right side throttles, percent.
    #[must_use]
    #[allow(clippy::cast_possible_truncation)]
    pub fn sides(&self) -> (i32, i32) {
        let p = |v: f64| {
            if v.is_finite() {
                v.clamp(-100.0, 100.0).round() as i32
            } else {
                0
            }
        };
        match *self {
            DriveAxes::Tank { left, right } => (p(left), p(right)),
            DriveAxes::Arcade { forward, turn } => {
                roverhat_tui::teleop::arcade_mix(p(forward), p(turn))
            }
        }
    }
}

async fn dashboard_socket(state: AppState, mut socket: WebSocket) {
    let me = state.next_client.fetch_add(1, Ordering::Relaxed);
    let _ = socket
        .send(Message::Text(
            json!({ "hello": { "client": me } }).to_string().into(),
        ))
        .await;
    let mut tick = tokio::time::interval(PUSH_PERIOD);
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let snap = board::snapshot(&state.shared);
                let msg = json!({
                    "reading": reading_json(&snap),
                    "status": state.status(&snap),
                    "you": me,
                });
                if socket.send(Message::Text(msg.to_string().into())).await.is_err() {
                    break;
                }
            }
            msg = socket.recv() => {
                let Some(Ok(msg)) = msg else { break };
                let text = match msg {
                    Message::Text(t) => t,
                    Message::Close(_) => break,
                    _ => continue,
                };
                if let Some(reply) = on_message(&state, me, text.as_str()) {
                    if socket.send(Message::Text(reply.to_string().into())).await.is_err() {
                        break;
                    }
                }
            }
        }
    }
    // The driver went away: stop now rather than wait for the timeout.
    if state.driver() == Some(me) {
        state.set_driver(|d| *d = None);
        let _ = state.jobs.send(Job::Kill(None));
    }
}

fn on_message(state: &AppState, me: u64, text: &str) -> Option<Value> {
    let msg: ClientMessage = match serde_json::from_str(text) {
        Ok(m) => m,
        Err(e) => {
            return Some(json!({ "error": format!(
                "not a message of /api/ws ({e}); send {{\"drive\": {{\"left\": L, \"right\": R}}}}, \
                 {{\"drive\": {{\"forward\": F, \"turn\": T}}}}, \"take\", \"release\" or \"stop\""
            ) }))
        }
    };
    match msg {
        ClientMessage::Drive(axes) => {
            let mut mine = false;
            state.set_driver(|d| {
                if d.is_none() {
                    *d = Some(me);
                }
                mine = *d == Some(me);
            });
            if !mine {
                return Some(
                    json!({ "error": "another client holds the drive; take it over first" }),
                );
            }
            let (l, r) = axes.sides();
            let _ = state.jobs.send(Job::Drive(l, r, Instant::now()));
            None
        }
        ClientMessage::Take => {
            state.set_driver(|d| *d = Some(me));
            None
        }
        ClientMessage::Release => {
            let mut was = false;
            state.set_driver(|d| {
                if *d == Some(me) {
                    *d = None;
                    was = true;
                }
            });
            if was {
                let _ = state.jobs.send(Job::Kill(None));
            }
            None
        }
        ClientMessage::Stop => {
            let _ = state.jobs.send(Job::Kill(None));
            None
        }
    }
}

async fn uart(
    State(state): State<AppState>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    if !auth::origin_allowed(&headers) {
        return forbidden_origin();
    }
    upgrade.on_upgrade(move |socket| uart_socket(state, socket))
}

/// The `--server` link: command frames in, response frames out. Each
/// frame is run by the server's own client, so retries and BUSY waits
/// happen here and the answer goes back as the board gave it.
async fn uart_socket(state: AppState, mut socket: WebSocket) {
    let mut acc = CommandAccumulator::new();
    while let Some(Ok(msg)) = socket.recv().await {
        let bytes = match msg {
            Message::Binary(b) => b,
            Message::Close(_) => break,
            _ => continue,
        };
        let mut input: &[u8] = &bytes;
        while !input.is_empty() {
            let (frame, rest) = match acc.feed(input) {
                Feed::Frame { frame, rest } => (Some(frame), rest),
                Feed::Consumed => (None, &[][..]),
                Feed::Dropped { rest, .. } => (None, rest),
            };
            input = rest;
            let Some(frame) = frame else { continue };
            let id = frame.command_id;
            let request = match frame.command() {
                Ok(c) => Request::Command(c),
                Err(_) => Request::Raw(frame),
            };
            let answer = state.ask(|tx| Job::Request(request, tx)).await;
            let response = match answer {
                Ok(reply) => ResponseFrame::new(
                    id,
                    ResponseCode::Success,
                    reply.reading.map_or(SensorBlock::default(), |r| r.raw),
                ),
                Err(e) => match crate::device::device_code(&e) {
                    Some(code) => ResponseFrame::new(id, code, SensorBlock::default()),
                    // No answer from the board: none for the client either.
                    None => continue,
                },
            };
            if socket
                .send(Message::Binary(response.to_bytes().to_vec().into()))
                .await
                .is_err()
            {
                return;
            }
        }
    }
}

/// The keys of a JSON object, for tests of the field names.
#[must_use]
pub fn keys(v: &Value) -> Vec<String> {
    v.as_object()
        .map_or_else(Vec::new, |m: &Map<String, Value>| {
            m.keys().cloned().collect()
        })
}
