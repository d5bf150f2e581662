//! How the server keeps the twin in step with real time: paced and
//! flat-out stepping, catching up after a late wake-up, moving bytes
//! between the links and the twin, and waiting for the next deadline.

use super::*;

impl Server {
    pub(super) fn step_paced(&mut self) -> Result<(), ServeError> {
        let target = self.pacer.virtual_now().unwrap_or(self.twin.now());
        // Nothing goes out to a host between reading the clock and taking
        // its new bytes (catching up only queues, `exchange` takes before
        // it releases), so a command written in answer to our last byte is
        // never stamped before it was sent.
        self.catch_up(target)?;
        self.twin.advance_to(target);
        let now = self.twin.now();
        self.exchange(now)?;
        self.poll_keys();
        let on_wire = self.link_deadline();
        if on_wire.is_some() && self.paced() {
            self.last_on_wire = Some(Instant::now());
        }
        let next = [self.twin.next_deadline(), on_wire]
            .into_iter()
            .flatten()
            .min();
        let wait = next.map_or(MAX_WAIT, |t| self.pacer.time_until(t));
        if on_wire.is_none()
            && self
                .last_on_wire
                .is_some_and(|t| t.elapsed() < PACED_TURNAROUND)
        {
            // A host that waits for each answer writes its next command
            // within this window of the answer's last byte: poll for it
            // without sleeping (no wake-up latency on the command's start),
            // as the loop does between paced bytes anyway.
            return Ok(());
        }
        self.wait(wait)
    }

    /// Whether a link paces its bytes at a baud rate.
    fn paced(&self) -> bool {
        self.ports.iter().any(|p| p.link.baud().is_some())
    }

    pub(super) fn step_max(&mut self) -> Result<(), ServeError> {
        let now = self.twin.now();
        let active = self.exchange(now)? | self.poll_keys();
        if active {
            self.last_activity = Instant::now();
            self.last_activity_us = now;
        }
        // Bytes on the wire belong to the exchange with the host.
        if let Some(t) = self.link_deadline() {
            self.twin.advance_to(t);
            return Ok(());
        }
        let quiet = self.last_activity.elapsed();
        if quiet < MAX_SPEED_HOLD {
            return self.wait(MAX_SPEED_HOLD - quiet);
        }
        let limit = self.last_activity_us.saturating_add(MAX_IDLE_RUN_US);
        match self.twin.next_deadline().filter(|&t| t <= limit) {
            Some(t) => {
                self.twin.advance_to(t);
                Ok(())
            }
            None => self.wait(MAX_WAIT),
        }
    }

    pub(super) fn link_deadline(&self) -> Option<u64> {
        self.ports
            .iter()
            .filter_map(|p| p.link.next_deadline())
            .min()
    }

    /// Lands the bytes on the wire to the device that arrived by `target`
    /// one arrival at a time, each at its own virtual time, the twin
    /// running up to each first, so that no firmware deadline after a byte
    /// (the inter-byte timeout, D4) fires before that byte is in. What the
    /// device writes meanwhile goes on the wire to the host at its own time
    /// too, but is released only by the [`Server::exchange`] that follows.
    /// Takes nothing new from the hosts: what they sent meanwhile is taken
    /// there, as usual.
    pub(super) fn catch_up(&mut self, target: u64) -> Result<(), ServeError> {
        let Server {
            twin,
            ports,
            reply_to,
            buf,
            ..
        } = self;
        let mut last = None;
        while let Some(t) = ports
            .iter()
            .filter_map(|p| p.link.next_arrival())
            .min()
            .filter(|&t| t <= target)
        {
            // Every arrival is taken below; this only guards against one
            // that would not move.
            if last.is_some_and(|l| t <= l) {
                break;
            }
            last = Some(t);
            twin.advance_to(t);
            let now = twin.now();
            for (i, port) in ports.iter_mut().enumerate() {
                buf.clear();
                port.link.recv_arrived(now, buf);
                if !buf.is_empty() {
                    twin.uart_input(now, buf);
                    *reply_to = i;
                }
            }
            let out = twin.take_uart_output();
            if let Some(port) = ports.get_mut(*reply_to).filter(|_| !out.is_empty()) {
                port.link
                    .queue_output(now, &out)
                    .map_err(|source| ServeError::Link {
                        link: port.endpoint.to_string(),
                        source,
                    })?;
            }
        }
        Ok(())
    }

    /// Moves bytes between the links and the twin at virtual time `now`;
    /// returns whether any moved.
    pub(super) fn exchange(&mut self, now: u64) -> Result<bool, ServeError> {
        let Server {
            twin,
            ports,
            reply_to,
            buf,
            log_clients,
            ..
        } = self;
        let mut moved = false;
        for (i, port) in ports.iter_mut().enumerate() {
            let fail = |source| ServeError::Link {
                link: port.endpoint.to_string(),
                source,
            };
            buf.clear();
            port.link.recv(now, buf).map_err(fail)?;
            for e in port.link.take_client_events() {
                if *log_clients {
                    eprintln!("roverhat twin: {} {e}", port.endpoint);
                }
                twin.trace_event(
                    now,
                    &TraceEvent::Client {
                        addr: e.addr.to_string(),
                        connected: e.connected,
                        clients: e.clients,
                    },
                );
            }
            let connected = port.link.is_connected();
            if connected != port.connected {
                port.connected = connected;
                twin.trace_event(now, &TraceEvent::Host { connected });
            }
            if !buf.is_empty() {
                twin.uart_input(now, buf);
                *reply_to = i;
                moved = true;
            }
        }
        let out = twin.take_uart_output();
        if !out.is_empty() {
            moved = true;
            if let Some(port) = ports.get_mut(*reply_to) {
                port.link
                    .send(now, &out)
                    .map_err(|source| ServeError::Link {
                        link: port.endpoint.to_string(),
                        source,
                    })?;
            }
        }
        for port in ports.iter_mut() {
            port.link.poll(now).map_err(|source| ServeError::Link {
                link: port.endpoint.to_string(),
                source,
            })?;
            for fault in port.link.inner_mut().take_events() {
                twin.trace_fault(&fault);
            }
        }
        Ok(moved)
    }

    /// Applies waiting key presses to the virtual controller; returns
    /// whether there were any.
    pub(super) fn poll_keys(&mut self) -> bool {
        let Some(kb) = self.keys.as_mut() else {
            return false;
        };
        let mut any = false;
        while let Some(action) = kb.next_action() {
            any = true;
            match action {
                keys::Action::Sticks { ly, ry } => {
                    let _ = self.twin.controller_report(0, ly, 0, ry);
                }
                keys::Action::Toggle => {
                    if self.twin.controller_connected() || self.twin.radio().controller_on() {
                        self.twin.controller_disconnect();
                    } else {
                        let _ = self.twin.controller_connect();
                    }
                }
            }
        }
        any
    }

    pub(super) fn wait(&self, d: Duration) -> Result<(), ServeError> {
        let mut d = d.min(MAX_WAIT);
        if self.keys.is_some() {
            d = d.min(Duration::from_millis(5));
        }
        if d.is_zero() {
            return Ok(());
        }
        let share = if self.ports.len() > 1 {
            d.min(Duration::from_millis(2))
        } else {
            d
        };
        match self.ports.first() {
            Some(p) => p
                .link
                .wait_readable(share)
                .map_err(|source| ServeError::Link {
                    link: p.endpoint.to_string(),
                    source,
                }),
            None => {
                std::thread::sleep(d);
                Ok(())
            }
        }
    }
}
