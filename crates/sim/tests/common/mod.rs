//! Shared helpers: the guide's example frames, a plain serial host on the
//! pseudo-terminal (std file I/O, no SDK), a server in a thread, traces.
#![allow(dead_code)]

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use clap::Parser;
use roverhat_protocol::accumulator::{Feed, ResponseAccumulator};
use roverhat_protocol::frame::ResponseFrame;
use roverhat_sim::cli::SimArgs;
use roverhat_sim::serve::{ServeError, Server};
use roverhat_sim::signal::Shutdown;
use roverhat_sim::trace::{parse_line, TraceRecord, TraceWriter};
use roverhat_sim::twin::Trace;

/// The six example frames of the guide's "UART Interface Debug" section.
pub const GUIDE_FRAMES: [(u16, &str); 6] = [
    (0x0005, "0xEF 0xBE 0xAD 0xDE 0x05 0x00 0x32 0x9C 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0xAB"),
    (0x0013, "0xEF 0xBE 0xAD 0xDE 0x13 0x00 0x64 0x64 0x64 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x13"),
    (0x0007, "0xEF 0xBE 0xAD 0xDE 0x07 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x07"),
    (0x0003, "0xEF 0xBE 0xAD 0xDE 0x03 0x00 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x67"),
    (0x0014, "0xEF 0xBE 0xAD 0xDE 0x14 0x00 0x00 0xFF 0xFF 0xFF 0xFF 0x64 0x88 0x13 0x00 0x00 0x32 0x00 0x00 0x00 0x00 0xE7 0x10 0x27 0x00 0x00 0x09"),
    (0x0015, "0xEF 0xBE 0xAD 0xDE 0x15 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x15"),
];

pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|t| u8::from_str_radix(t.trim_start_matches("0x"), 16).unwrap())
        .collect()
}

pub fn guide(id: u16) -> Vec<u8> {
    let (_, s) = GUIDE_FRAMES.iter().find(|(i, _)| *i == id).unwrap();
    let f = hex(s);
    assert_eq!(f.len(), 27);
    f
}

/// A 27-byte command frame built by hand: preamble, id, mailbox, XOR-8 of
/// bytes 4..=25 (D1).
pub fn frame(id: u16, mailbox: &[u8]) -> Vec<u8> {
    let mut f = vec![0xEF, 0xBE, 0xAD, 0xDE];
    f.extend_from_slice(&id.to_le_bytes());
    let mut mb = mailbox.to_vec();
    mb.resize(20, 0);
    f.extend_from_slice(&mb);
    let crc = f[4..].iter().fold(0u8, |a, b| a ^ b);
    f.push(crc);
    f
}

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    sim: SimArgs,
}

pub fn args(list: &[&str]) -> SimArgs {
    let mut v = vec!["sim"];
    v.extend_from_slice(list);
    Cli::try_parse_from(v).unwrap().sim
}

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "roverhat-sim-{name}-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A server stepping in its own thread until dropped or stopped.
pub struct Running {
    pub shutdown: Shutdown,
    pub pty: Option<PathBuf>,
    pub tcp: Option<std::net::SocketAddr>,
    handle: Option<JoinHandle<Result<Server, ServeError>>>,
}

impl Running {
    pub fn start(args: &SimArgs) -> Running {
        let mut server = Server::new(args).unwrap();
        let pty = server.pty_path();
        let tcp = server.tcp_addr();
        let shutdown = Shutdown::new();
        let stop = shutdown.clone();
        let handle = std::thread::spawn(move || {
            // A bound on the test's life, whatever happens to the host.
            let give_up = Instant::now() + Duration::from_secs(60);
            while !stop.requested() && Instant::now() < give_up {
                server.step()?;
            }
            server.finish("end_of_script");
            Ok(server)
        });
        Running {
            shutdown,
            pty,
            tcp,
            handle: Some(handle),
        }
    }

    pub fn stop(mut self) -> Server {
        self.shutdown.request();
        self.handle.take().unwrap().join().unwrap().unwrap()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.shutdown.request();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// A host on the pseudo-terminal, with plain file I/O.
pub struct PtyHost {
    file: File,
    acc: ResponseAccumulator,
}

impl PtyHost {
    pub fn open(path: &Path) -> PtyHost {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY | nix::libc::O_NONBLOCK)
            .open(path)
            .unwrap();
        PtyHost {
            file,
            acc: ResponseAccumulator::new(),
        }
    }

    /// Throws away whatever is waiting.
    pub fn discard(&mut self) {
        let mut buf = [0u8; 256];
        while let Ok(n) = self.file.read(&mut buf) {
            if n == 0 {
                break;
            }
        }
        self.acc.clear();
    }

    pub fn send(&mut self, bytes: &[u8]) {
        self.file.write_all(bytes).unwrap();
    }

    /// The next valid response frame, or `None` after `timeout`.
    pub fn response(&mut self, timeout: Duration) -> Option<([u8; 39], ResponseFrame)> {
        read_response(&mut self.file, &mut self.acc, timeout)
    }

    /// Sends `bytes` and waits up to a second for the answer.
    pub fn command(&mut self, bytes: &[u8]) -> ([u8; 39], ResponseFrame) {
        self.discard();
        self.send(bytes);
        self.response(Duration::from_secs(1))
            .expect("no response within 1 s")
    }
}

pub fn read_response(
    r: &mut impl Read,
    acc: &mut ResponseAccumulator,
    timeout: Duration,
) -> Option<([u8; 39], ResponseFrame)> {
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; 64];
    loop {
        match r.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                let mut rest = &buf[..n];
                while !rest.is_empty() {
                    match acc.feed(rest) {
                        Feed::Consumed => rest = &[],
                        Feed::Dropped { rest: r, .. } => rest = r,
                        Feed::Frame { frame, .. } => {
                            // One command in flight: nothing follows its answer.
                            return Some((frame.to_bytes(), frame));
                        }
                    }
                }
                continue;
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
            Err(e) => panic!("host read: {e}"),
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

pub fn read_trace(path: &Path) -> Vec<TraceRecord> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| parse_line(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

/// A trace held in memory, readable while the twin writes it.
#[derive(Clone, Default)]
pub struct SharedBuf(pub Arc<Mutex<Vec<u8>>>);

impl Write for SharedBuf {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl SharedBuf {
    pub fn trace(&self) -> Trace {
        TraceWriter::new(Box::new(self.clone()))
    }
    pub fn text(&self) -> String {
        String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
    }
    pub fn records(&self) -> Vec<TraceRecord> {
        self.text()
            .lines()
            .map(|l| parse_line(l).unwrap())
            .collect()
    }
}
