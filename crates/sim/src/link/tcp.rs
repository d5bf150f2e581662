//! The UART byte stream over TCP, shared by several clients at once.
//!
//! [`TcpLink::bind`] listens on `127.0.0.1` unless told otherwise (the twin
//! is a development tool; listening on other interfaces must be asked for).
//! Up to [`MAX_CLIENTS`] clients may be connected together (a `watch` in
//! one terminal, commands from another); one more is accepted and closed at
//! once, so it sees an end of stream instead of hanging.
//!
//! The board has one UART, so the clients take turns at it, one command in
//! flight at a time:
//!
//! - a client with bytes waiting gets the UART (clients in turn, round
//!   robin); its bytes go to the device up to the end of one command frame
//!   (preamble and 27 bytes; stray bytes before it go along, and the
//!   firmware discards them as it would on the wire);
//! - the device's answer goes back to that client alone, and the UART is
//!   free again once the whole answer (39 bytes) has gone out, or no
//!   answer came within the wait ([`TcpLink::answer_wait_us`]: the frame's
//!   and the answer's wire time at the `--baud` rate, plus
//!   [`ANSWER_SLACK_US`]), as with a frame the firmware dropped;
//! - while no other client has bytes waiting, the client that has the
//!   UART may send its next frames at once (what comes back is its own
//!   either way); while others wait, it sends one frame a turn;
//! - a client that stops halfway through a frame loses its turn after that
//!   wait, or after [`STALL`] of real time;
//! - bytes the device sends outside any turn go to the client whose frame
//!   came last.
//!
//! Telemetry needs nothing of its own here: on the UART it is the sensor
//! values in every answer (D14), board state that one client turns on for
//! all (P6).
//!
//! Every client that connects or leaves is reported by
//! [`ByteLink::take_client_events`]; the serve loop logs it. Bytes the
//! device sends while no client is connected are discarded, as a UART's
//! output is with nothing on the wire.

use std::collections::VecDeque;
use std::io::{self, Read};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

use nix::poll::{PollFd, PollFlags};
use roverhat_protocol::frame::{COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN};

use super::{ByteLink, ClientEvent, Pending};

/// The default listening address's IP: loopback only.
pub const DEFAULT_IP: [u8; 4] = [127, 0, 0, 1];

/// Most clients connected at once.
pub const MAX_CLIENTS: usize = 16;

/// How long past its wire time an answer is waited for, µs of virtual
/// time (the firmware answers within 1 ms, D23).
pub const ANSWER_SLACK_US: u64 = 100_000;

/// How long a client that stopped halfway through a frame keeps its turn,
/// in real time.
pub const STALL: Duration = Duration::from_secs(1);

/// Bytes a client may have waiting for its turn; past this the oldest are
/// dropped.
const MAX_WAITING_INPUT: usize = 64 * 1024;

/// Where a frame is in the bytes a client has sent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Scan {
    /// Preamble bytes matched so far (0..=4), or 4 and `body` counting.
    matched: usize,
    /// Bytes of the frame after the preamble seen so far.
    body: usize,
}

impl Scan {
    /// Takes one byte; `true` when it ends a frame.
    fn feed(&mut self, b: u8) -> bool {
        if self.matched == PREAMBLE.len() {
            self.body += 1;
            if self.body == COMMAND_FRAME_LEN - PREAMBLE.len() {
                *self = Scan::default();
                return true;
            }
            return false;
        }
        if PREAMBLE.get(self.matched) == Some(&b) {
            self.matched += 1;
        } else {
            // The preamble repeats no prefix of itself: a mismatch can only
            // start a new match at its first byte.
            self.matched = usize::from(PREAMBLE.first() == Some(&b));
        }
        false
    }

    /// Whether part of a frame has been seen.
    fn in_frame(self) -> bool {
        self.matched > 0
    }
}

/// The client that has the UART, and how far its turn is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Turn {
    client: u64,
    /// When the turn began or its last frame went in, µs.
    since_us: u64,
    /// The frame coming in.
    scan: Scan,
    /// Answer bytes owed for the frames that went in (39 each), and the
    /// bytes the device has sent back so far.
    owed: usize,
    got: usize,
}

impl Turn {
    /// Answers still owed, whole frames.
    fn answers_owed(&self) -> u64 {
        let left = self.owed.saturating_sub(self.got);
        left.div_ceil(RESPONSE_FRAME_LEN) as u64
    }
}

#[derive(Debug)]
struct Client {
    id: u64,
    stream: TcpStream,
    addr: SocketAddr,
    input: VecDeque<u8>,
    pending: Pending,
    last_input: Instant,
}

/// The device's end of a TCP listener. See the [module docs](self).
#[derive(Debug)]
pub struct TcpLink {
    listener: TcpListener,
    clients: Vec<Client>,
    next_id: u64,
    floor: Option<Turn>,
    last_sender: Option<u64>,
    turn: usize,
    /// Wire time of one frame and its answer, µs (0 unpaced).
    wire_us: u64,
    events: Vec<ClientEvent>,
    refused: u64,
    connections: u64,
}

impl TcpLink {
    /// Listens on `addr` (port 0 picks a free port; see
    /// [`TcpLink::local_addr`]).
    ///
    /// # Errors
    /// The system's error if the address cannot be bound.
    pub fn bind(addr: SocketAddr) -> io::Result<TcpLink> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(TcpLink {
            listener,
            clients: Vec::new(),
            next_id: 0,
            floor: None,
            last_sender: None,
            turn: 0,
            wire_us: 0,
            events: Vec::new(),
            refused: 0,
            connections: 0,
        })
    }

    /// Waits for answers as long as a link paced at `baud` needs (a frame
    /// and its answer on the wire, 10 bits a byte, plus
    /// [`ANSWER_SLACK_US`]); `None` for an unpaced link.
    #[must_use]
    pub fn paced_at(mut self, baud: Option<u32>) -> TcpLink {
        self.wire_us = baud.filter(|&b| b > 0).map_or(0, |b| {
            let bits = ((COMMAND_FRAME_LEN + RESPONSE_FRAME_LEN) * 10) as u64;
            bits.saturating_mul(1_000_000).div_ceil(u64::from(b))
        });
        self
    }

    /// How long one answer is waited for before the UART goes to the next
    /// client, µs of virtual time.
    #[must_use]
    pub fn answer_wait_us(&self) -> u64 {
        self.wire_us.saturating_add(ANSWER_SLACK_US)
    }

    /// The address actually listened on.
    ///
    /// # Errors
    /// The system's error.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// The address of the client that has the UART, else of the one that
    /// connected first.
    #[must_use]
    pub fn peer(&self) -> Option<SocketAddr> {
        self.floor
            .map(|t| t.client)
            .and_then(|id| self.clients.iter().find(|c| c.id == id))
            .or_else(|| self.clients.first())
            .map(|c| c.addr)
    }

    /// The clients connected now.
    #[must_use]
    pub fn clients(&self) -> Vec<SocketAddr> {
        self.clients.iter().map(|c| c.addr).collect()
    }

    /// Clients refused because [`MAX_CLIENTS`] were connected.
    #[must_use]
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Clients that were served, in total.
    #[must_use]
    pub fn connections(&self) -> u64 {
        self.connections
    }

    fn leave(&mut self, index: usize) {
        if index < self.clients.len() {
            let c = self.clients.remove(index);
            let _ = c.stream.shutdown(Shutdown::Both);
            // A frame cut short: the firmware drops its start (D4). Answers
            // still owed are waited for, and go nowhere.
            if let Some(t) = self.floor.as_mut().filter(|t| t.client == c.id) {
                t.scan = Scan::default();
            }
            self.events.push(ClientEvent {
                addr: c.addr,
                connected: false,
                clients: self.clients.len(),
            });
        }
    }

    fn read_clients(&mut self) {
        let mut buf = [0u8; 1024];
        let mut gone = Vec::new();
        for (i, c) in self.clients.iter_mut().enumerate() {
            loop {
                match c.stream.read(&mut buf) {
                    Ok(0) => {
                        gone.push(i);
                        break;
                    }
                    Ok(n) => {
                        c.input.extend(buf.get(..n).unwrap_or_default());
                        c.last_input = Instant::now();
                        let over = c.input.len().saturating_sub(MAX_WAITING_INPUT);
                        c.input.drain(..over);
                    }
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(_) => {
                        gone.push(i);
                        break;
                    }
                }
            }
        }
        for i in gone.into_iter().rev() {
            self.leave(i);
        }
    }

    fn accept_pending(&mut self) -> io::Result<()> {
        loop {
            match self.listener.accept() {
                Ok((stream, addr)) => {
                    if self.clients.len() >= MAX_CLIENTS {
                        let _ = stream.shutdown(Shutdown::Both);
                        self.refused += 1;
                        continue;
                    }
                    stream.set_nonblocking(true)?;
                    stream.set_nodelay(true)?;
                    self.clients.push(Client {
                        id: self.next_id,
                        stream,
                        addr,
                        input: VecDeque::new(),
                        pending: Pending::default(),
                        last_input: Instant::now(),
                    });
                    self.next_id += 1;
                    self.connections += 1;
                    self.events.push(ClientEvent {
                        addr,
                        connected: true,
                        clients: self.clients.len(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // A client that gave up before we accepted it.
                Err(e) if e.kind() == io::ErrorKind::ConnectionAborted => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// Ends the turn when it is over: every answer owed is back and no
    /// frame is half in; or the answers are overdue; or the client stopped
    /// halfway through a frame.
    fn expire(&mut self, now_us: u64) {
        let Some(t) = self.floor else { return };
        let owed = t.answers_owed();
        let over = if owed > 0 {
            let wait = owed
                .saturating_mul(self.wire_us)
                .saturating_add(ANSWER_SLACK_US);
            now_us.saturating_sub(t.since_us) >= wait
        } else if t.scan.in_frame() {
            let stalled = self
                .clients
                .iter()
                .find(|c| c.id == t.client)
                .is_none_or(|c| c.input.is_empty() && c.last_input.elapsed() >= STALL);
            stalled || now_us.saturating_sub(t.since_us) >= self.answer_wait_us()
        } else {
            true
        };
        if over {
            self.floor = None;
        }
    }

    /// Hands the UART to the next client with bytes waiting, and moves the
    /// holder's bytes to `out`: all of them while nobody else waits (what
    /// comes back is its own either way), else one frame.
    fn take_turns(&mut self, now_us: u64, out: &mut Vec<u8>) {
        self.expire(now_us);
        if self.floor.is_none() {
            let n = self.clients.len();
            let next = (0..n)
                .map(|k| (self.turn + k) % n)
                .find(|&i| self.clients.get(i).is_some_and(|c| !c.input.is_empty()));
            if let Some((i, c)) = next.and_then(|i| self.clients.get(i).map(|c| (i, c))) {
                self.turn = i + 1;
                self.floor = Some(Turn {
                    client: c.id,
                    since_us: now_us,
                    scan: Scan::default(),
                    owed: 0,
                    got: 0,
                });
            }
        }
        let Some(holder) = self.floor.map(|t| t.client) else {
            return;
        };
        // While others wait, the holder sends one frame a turn.
        let others = self
            .clients
            .iter()
            .any(|c| c.id != holder && !c.input.is_empty());
        let Some(t) = self.floor.as_mut() else { return };
        if others && t.answers_owed() > 0 && !t.scan.in_frame() {
            return;
        }
        let Some(c) = self.clients.iter_mut().find(|c| c.id == holder) else {
            return;
        };
        while let Some(b) = c.input.pop_front() {
            out.push(b);
            if t.scan.feed(b) {
                t.owed += RESPONSE_FRAME_LEN;
                t.since_us = now_us;
                self.last_sender = Some(holder);
                if others {
                    break;
                }
            }
        }
        self.expire(now_us);
    }

    fn flush(&mut self) {
        let mut gone = Vec::new();
        for (i, c) in self.clients.iter_mut().enumerate() {
            if c.pending.flush_to(&mut c.stream).is_err() {
                gone.push(i);
            }
        }
        for i in gone.into_iter().rev() {
            self.leave(i);
        }
    }
}

impl ByteLink for TcpLink {
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        // Read first: a client that has just closed is noticed before the
        // new ones are counted.
        self.read_clients();
        self.accept_pending()?;
        self.read_clients();
        self.take_turns(now_us, out);
        Ok(())
    }

    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        let to = match self.floor.as_mut() {
            Some(t) => {
                t.got += data.len();
                Some(t.client)
            }
            None => self.last_sender,
        };
        if let Some(c) = to.and_then(|id| self.clients.iter_mut().find(|c| c.id == id)) {
            c.pending.push(data);
        }
        self.poll(now_us)
    }

    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        self.flush();
        self.expire(now_us);
        Ok(())
    }

    fn next_deadline(&self) -> Option<u64> {
        // Only answers owed: a frame still coming in waits on its client,
        // not on time.
        let t = self.floor?;
        let owed = t.answers_owed();
        (owed > 0).then(|| {
            t.since_us.saturating_add(
                owed.saturating_mul(self.wire_us)
                    .saturating_add(ANSWER_SLACK_US),
            )
        })
    }

    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        let mut fds = vec![PollFd::new(self.listener.as_fd(), PollFlags::POLLIN)];
        for c in &self.clients {
            fds.push(PollFd::new(c.stream.as_fd(), PollFlags::POLLIN));
        }
        super::wait_fds(&mut fds, timeout)
    }

    fn is_connected(&self) -> bool {
        !self.clients.is_empty()
    }

    fn take_client_events(&mut self) -> Vec<ClientEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::{Ipv4Addr, SocketAddrV4};

    fn local() -> TcpLink {
        TcpLink::bind(SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0))).unwrap()
    }

    fn connect(link: &TcpLink) -> TcpStream {
        let s = TcpStream::connect(link.local_addr().unwrap()).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        s
    }

    fn device_read(link: &mut TcpLink, now: u64, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            link.recv(now, &mut got).unwrap();
            link.wait_readable(Duration::from_millis(10)).unwrap();
        }
        got
    }

    fn until(link: &mut TcpLink, cond: impl Fn(&TcpLink) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut sink = Vec::new();
        while !cond(link) && Instant::now() < deadline {
            link.recv(0, &mut sink).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(cond(link));
    }

    fn frame(tag: u8) -> Vec<u8> {
        let mut f = PREAMBLE.to_vec();
        f.resize(COMMAND_FRAME_LEN, tag);
        f
    }

    #[test]
    fn scan_finds_frames_after_stray_bytes() {
        let mut s = Scan::default();
        let mut bytes = vec![0xEF, 0x00, 0xEF, 0xEF];
        bytes.extend_from_slice(&frame(7)[1..]);
        let ends: Vec<usize> = bytes
            .iter()
            .enumerate()
            .filter_map(|(i, &b)| s.feed(b).then_some(i))
            .collect();
        assert_eq!(ends, [bytes.len() - 1]);
        assert!(!s.in_frame());
    }

    #[test]
    fn round_trip_all_bytes() {
        let mut link = local();
        assert!(link.local_addr().unwrap().ip().is_loopback());
        let mut c = connect(&link);
        // Stray bytes only: they reach the device and hold nothing up.
        let all: Vec<u8> = (0..=255).filter(|&b| b != 0xEF).collect();
        c.write_all(&all).unwrap();
        assert_eq!(device_read(&mut link, 0, all.len()), all);
        assert!(link.is_connected());
        assert!(link.peer().is_some());
        let back_all: Vec<u8> = (0..=255).collect();
        link.send(0, &back_all).unwrap();
        // Nobody's frame came yet: nobody gets it.
        c.write_all(&frame(1)).unwrap();
        assert_eq!(device_read(&mut link, 0, 27), frame(1));
        link.send(0, &back_all).unwrap();
        let mut back = vec![0u8; 256];
        c.read_exact(&mut back).unwrap();
        assert_eq!(back, back_all);
    }

    /// Two clients, each a frame: one goes to the device, its answer back
    /// to it alone; then the other's.
    #[test]
    fn two_clients_take_turns_and_get_their_own_answers() {
        let mut link = local();
        let mut a = connect(&link);
        let mut b = connect(&link);
        until(&mut link, |l| l.clients().len() == 2);
        let events = link.take_client_events();
        assert_eq!(events.len(), 2);
        assert!(events.iter().all(|e| e.connected) && events[1].clients == 2);
        a.write_all(&frame(0xA)).unwrap();
        b.write_all(&frame(0xB)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let first = device_read(&mut link, 0, 27);
        assert_eq!(first.len(), 27, "one frame at a time");
        let mut more = Vec::new();
        link.recv(10, &mut more).unwrap();
        assert!(more.is_empty(), "the other frame waits for the answer");
        assert_eq!(link.next_deadline(), Some(ANSWER_SLACK_US));
        let (mine, other, tag) = if first == frame(0xA) {
            (&mut a, &mut b, 0xB)
        } else {
            (&mut b, &mut a, 0xA)
        };
        link.send(20, &[0x11; RESPONSE_FRAME_LEN]).unwrap();
        let mut got = [0u8; RESPONSE_FRAME_LEN];
        mine.read_exact(&mut got).unwrap();
        assert_eq!(got, [0x11; RESPONSE_FRAME_LEN]);
        assert_eq!(device_read(&mut link, 30, 27), frame(tag));
        link.send(40, &[0x22; RESPONSE_FRAME_LEN]).unwrap();
        other.read_exact(&mut got).unwrap();
        assert_eq!(got, [0x22; RESPONSE_FRAME_LEN]);
        // Nothing crossed over.
        mine.set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        assert!(mine.read(&mut got).is_err());
    }

    /// A client that sends frames back to back gets them all through while
    /// it is alone, and one a turn while another waits.
    #[test]
    fn back_to_back_frames_take_turns_with_a_waiting_client() {
        let mut link = local();
        let mut a = connect(&link);
        let mut b = connect(&link);
        until(&mut link, |l| l.clients().len() == 2);
        let two: Vec<u8> = [frame(1), frame(2)].concat();
        a.write_all(&two).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(device_read(&mut link, 0, 54), two, "alone: both at once");
        link.send(0, &[0; 2 * RESPONSE_FRAME_LEN]).unwrap();
        let mut back = [0u8; 2 * RESPONSE_FRAME_LEN];
        a.read_exact(&mut back).unwrap();
        // b's turn next (round robin); then three from a and one from b:
        // a's first, b's, then a's others together.
        b.write_all(&frame(8)).unwrap();
        assert_eq!(device_read(&mut link, 0, 27), frame(8));
        link.send(0, &[0; RESPONSE_FRAME_LEN]).unwrap();
        let mut one = [0u8; RESPONSE_FRAME_LEN];
        b.read_exact(&mut one).unwrap();
        a.write_all(&[frame(3), frame(4), frame(5)].concat())
            .unwrap();
        b.write_all(&frame(9)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(device_read(&mut link, 0, 27), frame(3), "one of a's");
        link.send(0, &[0; RESPONSE_FRAME_LEN]).unwrap();
        assert_eq!(
            device_read(&mut link, 0, 27),
            frame(9),
            "b waited one frame"
        );
        link.send(0, &[0; RESPONSE_FRAME_LEN]).unwrap();
        assert_eq!(
            device_read(&mut link, 0, 54),
            [frame(4), frame(5)].concat(),
            "a alone again"
        );
    }

    /// A frame the device never answers (the firmware dropped it) holds
    /// the UART only for the answer wait.
    #[test]
    fn an_unanswered_frame_frees_the_uart_after_the_wait() {
        let mut link = local().paced_at(Some(115_200));
        assert_eq!(link.answer_wait_us(), 5_730 + ANSWER_SLACK_US);
        let mut a = connect(&link);
        let mut b = connect(&link);
        until(&mut link, |l| l.clients().len() == 2);
        a.write_all(&frame(0xA)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(device_read(&mut link, 0, 27), frame(0xA));
        b.write_all(&frame(0xB)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let mut got = Vec::new();
        link.recv(1_000, &mut got).unwrap();
        assert!(got.is_empty());
        let wait = link.answer_wait_us();
        assert_eq!(device_read(&mut link, wait, 27), frame(0xB));
    }

    #[test]
    fn clients_leaving_are_reported_and_the_rest_served() {
        let mut link = local();
        let a = connect(&link);
        let mut b = connect(&link);
        until(&mut link, |l| l.clients().len() == 2);
        drop(a);
        until(&mut link, |l| l.clients().len() == 1);
        let events = link.take_client_events();
        assert_eq!(
            events.last().map(|e| (e.connected, e.clients)),
            Some((false, 1))
        );
        b.write_all(&frame(3)).unwrap();
        assert_eq!(device_read(&mut link, 0, 27), frame(3));
        link.send(0, b"ok").unwrap();
        let mut buf = [0u8; 2];
        b.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"ok");
        assert_eq!(link.connections(), 2);
    }

    #[test]
    fn clients_past_the_limit_are_refused() {
        let mut link = local();
        let held: Vec<TcpStream> = (0..MAX_CLIENTS).map(|_| connect(&link)).collect();
        until(&mut link, |l| l.clients().len() == MAX_CLIENTS);
        let mut extra = connect(&link);
        until(&mut link, |l| l.refused() == 1);
        let mut buf = [0u8; 1];
        assert!(matches!(extra.read(&mut buf), Ok(0) | Err(_)));
        drop(held);
    }

    #[test]
    fn output_without_a_client_is_discarded() {
        let mut link = local();
        link.send(0, b"lost").unwrap();
        let mut c = connect(&link);
        until(&mut link, TcpLink::is_connected);
        c.write_all(&frame(5)).unwrap();
        assert_eq!(device_read(&mut link, 0, 27), frame(5));
        link.send(0, b"kept").unwrap();
        let mut buf = [0u8; 4];
        c.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"kept");
    }
}
