//! The request/response discipline (module docs of [`super`]): one command
//! in flight, retries of what is safe to repeat, waiting out reset windows,
//! and what the client does after a reset.

use super::*;

/// A reset the client expects or has seen announced by `BUSY`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PendingReset {
    /// When it happens, if the client caused it.
    pub(crate) due: Option<Instant>,
}

impl Rover {
    pub(crate) fn execute(&mut self, id: CommandId, mailbox: Mailbox) -> Result<Reply, Error> {
        let max_tries = if safe_to_repeat(id) {
            self.config.attempts.max(1)
        } else {
            1
        };
        let mut busy_since: Option<Instant> = None;
        let mut attempts = 0u32;
        loop {
            self.settle_reset()?;
            let mut tries = 0u32;
            let (answer, sent) = loop {
                tries += 1;
                attempts += 1;
                if attempts > 1 {
                    self.stats.retries += 1;
                }
                self.stats.commands_sent += 1;
                let timeout = self.attempt_timeout();
                let sent = Instant::now();
                let got = self.observed_attempt(id, &mailbox, attempts, sent, timeout)?;
                match got {
                    Some(answer) => break (answer, sent),
                    None => {
                        self.stats.timeouts += 1;
                        if let Some(rto) = &mut self.rto {
                            rto.on_timeout();
                        }
                        if tries >= max_tries {
                            return Err(Error::NoResponse {
                                command: id,
                                link: self.backend.describe(),
                                attempts,
                                timeout,
                            });
                        }
                    }
                }
            };
            let latency = answer.at.saturating_duration_since(sent);
            if let Some(rto) = &mut self.rto {
                rto.on_round_trip(latency);
            }
            self.stats.responses += 1;
            self.stats.latency.record(latency);
            if answer.code == ResponseCode::Busy {
                self.stats.busy += 1;
                let now = Instant::now();
                let since = *busy_since.get_or_insert(sent);
                let waited = now.saturating_duration_since(since);
                if waited >= self.config.busy_wait {
                    return Err(Error::Busy {
                        command: id,
                        waited,
                    });
                }
                let reset = *self.reset.get_or_insert(PendingReset { due: None });
                let until = match reset.due {
                    Some(due) if due > now => due,
                    _ => now + self.config.busy_poll,
                };
                let until = until.min(since + self.config.busy_wait);
                thread::sleep(until.saturating_duration_since(now));
                continue;
            }
            // Anything but NOP and Kill answers BUSY in a reset window (D10),
            // so another answer means an announced reset is over.
            if matches!(self.reset, Some(PendingReset { due: None }))
                && !matches!(id, CommandId::Nop | CommandId::KillAll)
            {
                self.reset = None;
                self.after_reset();
            }
            return match answer.code {
                ResponseCode::Success => {
                    self.after_success(id, &mailbox, answer.at);
                    let reading = answer.sensors.map(|s| Reading {
                        at: answer.at,
                        ..Reading::new(s, Source::Uart)
                    });
                    if let Some(r) = &reading {
                        self.observe_reading(r);
                    }
                    Ok(Reply {
                        command: id,
                        reading,
                        latency,
                        attempts,
                    })
                }
                ResponseCode::InvParam => Err(Error::InvalidParam { command: id }),
                ResponseCode::InvCmd => Err(Error::InvalidCommand { command: id }),
                ResponseCode::Failure => Err(Error::Failure { command: id }),
                ResponseCode::Busy | ResponseCode::Unknown(_) => Err(Error::UnknownCode {
                    command: id,
                    code: answer.code.value(),
                }),
            };
        }
    }

    /// One attempt sent at `sent`, shown to the observer before and after.
    pub(crate) fn observed_attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        attempt: u32,
        sent: Instant,
        timeout: Duration,
    ) -> Result<Option<Answer>, Error> {
        use crate::observe::{AnswerEvent, CommandEvent};
        if let Some(o) = &mut self.observer {
            o.command(&CommandEvent {
                id,
                mailbox,
                attempt,
                at: sent,
                time: std::time::SystemTime::now(),
            });
        }
        tracing::debug!(command = %id, attempt, timeout_ms = timeout.as_millis() as u64, link = %self.backend.describe(), "send");
        let got = self
            .backend
            .attempt(id, mailbox, sent + timeout, &mut self.stats);
        match &got {
            Ok(Some(a)) => tracing::debug!(
                command = %id,
                code = %a.code,
                round_trip_us = a.at.saturating_duration_since(sent).as_micros() as u64,
                "answer"
            ),
            Ok(None) => {
                tracing::debug!(command = %id, attempt, waited_us = sent.elapsed().as_micros() as u64, "no answer")
            }
            Err(e) => tracing::debug!(command = %id, error = %e, "link error"),
        }
        if let (Some(o), Ok(answer)) = (&mut self.observer, &got) {
            o.answer(&AnswerEvent {
                id,
                code: answer.as_ref().map(|a| a.code),
                attempt,
                latency: answer
                    .as_ref()
                    .map_or_else(|| sent.elapsed(), |a| a.at.saturating_duration_since(sent)),
                time: std::time::SystemTime::now(),
                stats: &self.stats,
            });
        }
        got
    }

    pub(crate) fn after_success(&mut self, id: CommandId, mailbox: &Mailbox, at: Instant) {
        let delay = match id {
            CommandId::SystemReset => Some(self.config.system_reset_delay),
            CommandId::SetPeripheralState | CommandId::SetCsaGains => {
                Some(self.config.settings_reset_delay)
            }
            CommandId::ControlTelemetry => {
                self.telemetry_wanted = mailbox.first() == Some(&1);
                None
            }
            _ => None,
        };
        if let Some(delay) = delay {
            self.reset = Some(PendingReset {
                due: Some(at + delay),
            });
        }
    }

    /// If a reset this client caused is due, waits until the device answers
    /// again, then counts it and restores telemetry.
    pub(crate) fn settle_reset(&mut self) -> Result<(), Error> {
        let Some(PendingReset { due: Some(due) }) = self.reset else {
            return Ok(());
        };
        if Instant::now() < due {
            return Ok(());
        }
        self.reset = None;
        let give_up = due + self.config.boot_grace;
        let mailbox = Command::Nop.encode_mailbox();
        let mut tries = 0;
        loop {
            self.stats.commands_sent += 1;
            tries += 1;
            let sent = Instant::now();
            let timeout = self.attempt_timeout();
            let got = self.observed_attempt(CommandId::Nop, &mailbox, tries, sent, timeout)?;
            if let Some(a) = got {
                self.stats.responses += 1;
                self.stats
                    .latency
                    .record(a.at.saturating_duration_since(sent));
                break;
            }
            self.stats.timeouts += 1;
            if Instant::now() >= give_up {
                break;
            }
        }
        self.after_reset();
        Ok(())
    }

    pub(crate) fn after_reset(&mut self) {
        self.stats.resets_seen += 1;
        // A power-on reset disables telemetry (D12).
        if self.telemetry_wanted {
            self.telemetry_wanted = false;
            if self.config.restore_telemetry {
                // Best effort: a failure shows in the statistics, and the
                // caller's own command reports the link's state.
                let _ = self.set_telemetry(Switch::On);
            }
        }
    }
}
