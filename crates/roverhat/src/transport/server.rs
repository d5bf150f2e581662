//! The `--server` link: the board of a `rover serve` hub, reached over
//! its WebSocket `/api/uart`.
//!
//! A serial port has one owner. `rover serve` owns it and lets others in:
//! this transport sends UART command frames to the server as binary
//! WebSocket messages and reads the response frames it sends back, so a
//! [`Rover`](crate::Rover) over it works as over a serial port while a
//! browser watches the same board. The server runs each frame with its own
//! client (retries and BUSY waits happen there), so give this link a
//! timeout long enough for that (a second is plenty).
//!
//! The token goes in an `Authorization: Bearer` header; a server that
//! refuses it answers 401 and [`ServerTransport::connect`] fails.
//!
//! ```no_run
//! use roverhat::transport::server::ServerTransport;
//! use roverhat::{Config, Rover};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let link = ServerTransport::connect("http://127.0.0.1:8080", "the-token")?;
//! let mut rover = Rover::new(link).with_config(Config::default().timeout(Duration::from_secs(1)));
//! rover.nop()?;
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

use super::{take_pending, Transport};
use crate::Error;

/// The path of the server's UART WebSocket.
pub const UART_PATH: &str = "/api/uart";

/// How long connecting and the WebSocket handshake may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// A byte stream to the board of a `rover serve` hub.
pub struct ServerTransport {
    ws: WebSocket<TcpStream>,
    pending: VecDeque<u8>,
    url: String,
}

impl std::fmt::Debug for ServerTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServerTransport")
            .field("url", &self.url)
            .finish_non_exhaustive()
    }
}

/// The `host:port` of a server URL: `http://HOST:PORT[/...]`, or
/// `HOST:PORT` alone.
///
/// # Errors
/// [`Error::Usage`] for another scheme (`https` is not supported by this
/// link) or a URL without a port.
pub fn authority(url: &str) -> Result<String, Error> {
    let rest = if let Some(rest) = url.strip_prefix("http://") {
        rest
    } else if url.contains("://") {
        return Err(Error::Usage(format!(
            "--server {url}: only http:// URLs are supported by this link (for HTTPS, tunnel \
             the server's port with SSH and use http://127.0.0.1:PORT)"
        )));
    } else {
        url
    };
    let host = rest.split(['/', '?']).next().unwrap_or("");
    if host.is_empty() || !host.contains(':') {
        return Err(Error::Usage(format!(
            "--server {url}: give the URL rover serve printed, such as http://127.0.0.1:8080"
        )));
    }
    Ok(host.to_owned())
}

impl ServerTransport {
    /// Connects to the server at `url` (`http://HOST:PORT`) with `token`.
    ///
    /// # Errors
    /// [`Error::Usage`] for a malformed URL; [`Error::Connect`] when the
    /// server cannot be reached or refuses the token (401).
    pub fn connect(url: &str, token: &str) -> Result<ServerTransport, Error> {
        let host = authority(url)?;
        let connect_err = |source| Error::Connect {
            addr: url.to_owned(),
            source,
        };
        let addrs: Vec<_> = std::net::ToSocketAddrs::to_socket_addrs(&host)
            .map_err(connect_err)?
            .collect();
        let mut last = io::Error::new(io::ErrorKind::NotFound, "the name resolves to no address");
        let mut stream = None;
        for addr in addrs {
            match TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT) {
                Ok(s) => {
                    stream = Some(s);
                    break;
                }
                Err(e) => last = e,
            }
        }
        let stream = stream.ok_or_else(|| connect_err(last))?;
        let _ = stream.set_nodelay(true);
        stream
            .set_read_timeout(Some(CONNECT_TIMEOUT))
            .and_then(|()| stream.set_write_timeout(Some(CONNECT_TIMEOUT)))
            .map_err(connect_err)?;
        let mut request = format!("ws://{host}{UART_PATH}")
            .into_client_request()
            .map_err(|e| Error::Usage(format!("--server {url}: {e}")))?;
        let bearer = HeaderValue::from_str(&format!("Bearer {token}")).map_err(|_| {
            Error::Usage(String::from("the token holds characters a header cannot"))
        })?;
        request.headers_mut().insert("authorization", bearer);
        let (ws, _) = tungstenite::client(request, stream).map_err(|e| {
            let why = match &e {
                tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))
                    if r.status() == 401 =>
                {
                    String::from("401: the server refused the token (give --token or ROVER_TOKEN)")
                }
                other => other.to_string(),
            };
            connect_err(io::Error::new(io::ErrorKind::ConnectionRefused, why))
        })?;
        Ok(ServerTransport {
            ws,
            pending: VecDeque::new(),
            url: url.to_owned(),
        })
    }

    /// Reads one message into `pending`, waiting up to `wait`. `Ok(false)`
    /// when nothing came in time.
    fn fill(&mut self, wait: Duration) -> io::Result<bool> {
        self.ws
            .get_mut()
            .set_read_timeout(Some(wait.max(Duration::from_millis(1))))?;
        match self.ws.read() {
            Ok(Message::Binary(b)) => {
                self.pending.extend(b.iter());
                Ok(true)
            }
            Ok(Message::Close(_)) => Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "the server closed the link",
            )),
            Ok(_) => Ok(true),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Ok(false)
            }
            Err(tungstenite::Error::Io(e)) => Err(e),
            Err(e) => Err(io::Error::new(io::ErrorKind::UnexpectedEof, e.to_string())),
        }
    }
}

impl Transport for ServerTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.ws
            .send(Message::Binary(bytes.to_vec().into()))
            .map_err(|e| match e {
                tungstenite::Error::Io(e) => e,
                e => io::Error::new(io::ErrorKind::BrokenPipe, e.to_string()),
            })
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        loop {
            if !self.pending.is_empty() {
                return Ok(take_pending(&mut self.pending, buf));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(0);
            }
            self.fill(deadline - now)?;
        }
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        while self.fill(Duration::from_millis(1))? {}
        let n = self.pending.len();
        self.pending.clear();
        Ok(n)
    }

    fn describe(&self) -> String {
        format!("server {}", self.url)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        assert_eq!(
            authority("http://127.0.0.1:8080").unwrap(),
            "127.0.0.1:8080"
        );
        assert_eq!(
            authority("http://pi.local:80/?token=x").unwrap(),
            "pi.local:80"
        );
        assert_eq!(authority("127.0.0.1:8080").unwrap(), "127.0.0.1:8080");
        assert!(authority("https://pi:443").is_err());
        assert!(authority("http://pi").is_err());
        assert!(authority("").is_err());
    }

    #[test]
    fn nobody_there() {
        let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = free.local_addr().unwrap();
        drop(free);
        let e = ServerTransport::connect(&format!("http://{addr}"), "t").unwrap_err();
        assert!(matches!(e, Error::Connect { .. }), "{e}");
    }
}
