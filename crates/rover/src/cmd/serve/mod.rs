//! `rover serve`: the web dashboard and phone teleop, and the hub through
//! which several programs share one board.
//!
//! The blocking client runs on its own thread ([`board`]); the web side is
//! axum on a single-threaded tokio runtime ([`routes`]), every route behind
//! a token ([`auth`]). A browser that drives sends its sticks at least
//! every 100 ms; each becomes a Set All Motor Throttles (Finite) with a
//! 250 ms timeout ([`board::DRIVE_TIMEOUT`]), so the board stops the
//! motors on its own when the tab closes, the phone sleeps, the network
//! drops or this server dies.
//!
//! Other programs reach the board through the same server with the link
//! flag `--server URL` (`rover --server http://127.0.0.1:8080 watch`): the
//! SDK's [`roverhat::transport::server`] link carries UART frames over the
//! WebSocket `/api/uart`, and this server's client sends them on.

pub mod auth;
pub mod board;
pub mod routes;
#[cfg(feature = "tls")]
pub mod tls;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use clap::Args;

use crate::link::LinkArgs;
use crate::{Console, Exit, Failure};
use auth::Token;

/// The default address: this machine only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

/// The environment variable that sets the token.
pub const TOKEN_ENV: &str = "ROVER_TOKEN";

/// `rover serve`'s own flags (the token is the global `--token`).
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Address to listen on; a non-loopback address is reachable by the network
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_ADDR)]
    pub http: String,

    /// Certificate chain (PEM) to serve HTTPS with (with --tls-key)
    #[arg(long, value_name = "PATH", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,

    /// Private key (PEM) of --tls-cert
    #[arg(long, value_name = "PATH", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
}

/// The token a server or a `--server` client uses: `--token`, else
/// `ROVER_TOKEN`; `None` when neither is set.
///
/// # Errors
/// A token with characters a URL would have to escape.
pub fn given_token(flag: Option<&str>) -> Result<Option<Token>, String> {
    match flag
        .map(str::to_owned)
        .or_else(|| std::env::var(TOKEN_ENV).ok())
    {
        Some(t) => Token::new(&t).map(Some),
        None => Ok(None),
    }
}

/// How long a `--server` client waits for the hub's answer unless
/// `--timeout` says otherwise: the hub retries on its own link first.
pub const SERVER_TIMEOUT: Duration = Duration::from_secs(1);

/// A client over the board of the hub at `url` (`--server`), with the
/// token of `--token` or `ROVER_TOKEN`.
///
/// # Errors
/// Usage without a token; the SDK's error when the hub cannot be reached
/// or refuses the token.
pub fn open_server(url: &str, token: Option<&str>) -> Result<roverhat::Rover, Failure> {
    let token = given_token(token).map_err(Failure::Usage)?.ok_or_else(|| {
        Failure::Usage(format!(
            "--server needs the hub's token: give --token TOKEN or set {TOKEN_ENV} (rover serve \
             printed it in its URL)"
        ))
    })?;
    let link = roverhat::transport::server::ServerTransport::connect(url, token.as_str())?;
    Ok(roverhat::Rover::new(link))
}

/// Runs `rover serve` until Ctrl-C or SIGTERM; kills the motors on the way out.
pub fn run(args: &ServeArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    match serve(args, link, json, con) {
        Ok(()) => Exit::Success,
        Err(f) => con.fail(&f),
    }
}

fn serve(
    args: &ServeArgs,
    link: &LinkArgs,
    json: bool,
    con: &mut Console<'_>,
) -> Result<(), Failure> {
    let addr: SocketAddr = args.http.parse().map_err(|_| {
        Failure::Usage(format!(
            "--http {}: not an address; give IP:PORT such as {DEFAULT_ADDR} or 0.0.0.0:8080",
            args.http
        ))
    })?;
    let token = match given_token(link.token.as_deref()).map_err(Failure::Usage)? {
        Some(t) => t,
        None => Token::random().map_err(Failure::Usage)?,
    };
    let tls = tls_config(args)?;
    let (rover, twin) = link.open_watched()?;
    crate::interrupt::install();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Usage(format!("cannot start the web server: {e}")))?;
    let (jobs, queue) = mpsc::channel();
    let (shared, board) = board::start(rover, queue);
    let state = routes::AppState::new(token.clone(), jobs, shared).with_twin(twin);
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(addr))
        .map_err(|e| Failure::Usage(format!("cannot listen on {addr}: {e}")))?;
    let local = listener.local_addr().unwrap_or(addr);
    let scheme = if tls.is_some() { "https" } else { "http" };
    let url = format!("{scheme}://{local}/?token={}", token.as_str());
    if json {
        con.print(&format!(
            "{}\n",
            serde_json::json!({ "url": url, "addr": local.to_string() })
        ));
    } else {
        con.print(&format!("rover serve: {url}\n"));
    }
    if local.ip().is_unspecified() {
        con.note(&format!(
            "note: {} listens on every interface; open the URL with this machine's name or \
             address in its place\n",
            local.ip()
        ));
    }
    if !local.ip().is_loopback() && tls.is_none() {
        con.note(&format!(
            "warning: {local} is reachable from the network and the link is not encrypted: \
             anyone on it can read the token and drive; give --tls-cert and --tls-key \
             (cargo feature `tls`) or serve on 127.0.0.1 behind an SSH tunnel\n"
        ));
    }
    let app = routes::router(state);
    let served = runtime.block_on(async move {
        let server = async {
            #[cfg(feature = "tls")]
            if let Some(config) = tls {
                let listener = tls::TlsListener::new(listener, config);
                return axum::serve(listener, app).await;
            }
            #[cfg(not(feature = "tls"))]
            let _: Option<()> = tls;
            axum::serve(listener, app).await
        };
        tokio::select! {
            r = server => r,
            () = interrupted() => Ok(()),
        }
    });
    // Dropping the runtime drops every handler and with them the queue's
    // senders: the board thread kills the motors and ends.
    drop(runtime);
    let _ = board.join();
    served.map_err(|e| Failure::Usage(format!("the web server stopped: {e}")))
}

async fn interrupted() {
    while !crate::interrupt::requested() {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[cfg(feature = "tls")]
fn tls_config(
    args: &ServeArgs,
) -> Result<Option<std::sync::Arc<tokio_rustls::rustls::ServerConfig>>, Failure> {
    match (&args.tls_cert, &args.tls_key) {
        (Some(cert), Some(key)) => tls::config(cert, key).map(Some).map_err(Failure::Usage),
        _ => Ok(None),
    }
}

#[cfg(not(feature = "tls"))]
fn tls_config(args: &ServeArgs) -> Result<Option<()>, Failure> {
    if args.tls_cert.is_some() || args.tls_key.is_some() {
        return Err(Failure::Usage(String::from(
            "--tls-cert and --tls-key need rover built with the cargo feature `tls` \
             (cargo install roverhat-cli --features tls)",
        )));
    }
    Ok(None)
}
