//! Looking inside the twin (views, snapshots, the plant, the device, the
//! radio, the NVM bytes) and its trace.

use super::*;

impl Twin {
    // ---- looking inside ----------------------------------------------------

    /// A read-only picture of the twin now.
    #[must_use]
    pub fn view(&self) -> TwinView {
        let plant = &self.dev.board().plant;
        TwinView {
            t_us: self.now,
            pose: plant.pose(),
            speed_mps: plant.speed(),
            yaw_rate_rps: plant.yaw_rate(),
            at_wall: plant.at_wall(),
            throttles: self.throttles,
            currents_a: plant.motor_currents(),
            tof_distance_m: plant.tof_distance_m(),
            leds: self.dev.leds(),
            role: self.dev.role(),
            ble: self.dev.ble_state(),
            telemetry: self.dev.telemetry(),
            settings: self.dev.settings(),
            host_connected: self.host_connected(),
            controller_connected: self.controller_connected(),
            counters: self.dev.counters(),
        }
    }

    /// The firmware's own picture (settings stored and in force, NVM slot,
    /// deadlines, counters, ...).
    #[must_use]
    pub fn snapshot(&self) -> Snapshot {
        self.dev.snapshot()
    }

    /// The plant.
    #[must_use]
    pub fn plant(&self) -> &Plant {
        &self.dev.board().plant
    }

    /// The plant, writable (to move the rover or change the battery; takes
    /// effect from now).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.dev.board_mut().plant
    }

    /// The firmware device.
    #[must_use]
    pub fn device(&self) -> &Device<SimBoard> {
        &self.dev
    }

    /// The BLE stack.
    #[must_use]
    pub fn radio(&self) -> &Radio {
        &self.radio
    }

    /// The NVM contents.
    #[must_use]
    pub fn nvm_bytes(&self) -> &[u8] {
        self.dev.board().nvm.as_bytes()
    }

    // ---- trace -----------------------------------------------------------

    /// Writes `event` at `t_us` to the trace, if one is configured. A write
    /// error ends the trace; see [`Twin::trace_error`].
    pub fn trace_event(&mut self, t_us: u64, event: &TraceEvent) {
        if let Some(w) = self.trace.as_mut() {
            if let Err(e) = w.write(t_us, event) {
                self.trace = None;
                self.trace_error = Some(e);
            }
        }
    }

    /// Traces a fault a link injected.
    pub fn trace_fault(&mut self, fault: &FaultEvent) {
        let (t, e) = TraceEvent::from_fault(fault);
        self.trace_event(t, &e);
    }

    /// Whether a trace is being written.
    #[must_use]
    pub fn tracing(&self) -> bool {
        self.trace.is_some()
    }

    /// The error that ended the trace, if one did.
    #[must_use]
    pub fn trace_error(&self) -> Option<&io::Error> {
        self.trace_error.as_ref()
    }

    /// Ends the trace with a `stop` event and hands the writer back.
    pub fn finish_trace(&mut self, reason: &str) -> Option<Trace> {
        self.trace_event(
            self.now,
            &TraceEvent::Stop {
                reason: reason.into(),
            },
        );
        self.trace.take()
    }
}
