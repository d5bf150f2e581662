//! The device's sensors as the responses and telemetry see them (D14,
//! D16, D17), and the BLE telemetry schedule of the Peripheral role (D15).

use super::*;

impl<B: Board> Device<B> {
    pub(super) fn read_imu(&mut self) -> ImuSample {
        match self.board.imu().read() {
            Ok(s) => s,
            Err(_) => {
                bump(&mut self.counters.hal_errors);
                ImuSample::default()
            }
        }
    }

    pub(super) fn read_tof(&mut self) -> u16 {
        // D14: the TOF sits on the MODI module.
        if !self.active.modi.is_on() {
            return 0;
        }
        match self.board.tof().read_mm() {
            Ok(mm) => mm,
            Err(_) => {
                bump(&mut self.counters.hal_errors);
                0
            }
        }
    }

    pub(super) fn read_currents(&mut self) -> [f32; 4] {
        let mut out = [0.0f32; 4];
        for ((slot, motor), gain) in out.iter_mut().zip(Motor::ALL).zip(self.active.gains) {
            match self.board.current().read_code(motor) {
                Ok(code) => *slot = code_to_amps(code, gain),
                Err(_) => bump(&mut self.counters.hal_errors),
            }
        }
        out
    }

    pub(super) fn sample(&mut self) -> SensorBlock {
        let imu = self.read_imu();
        let tof_mm = self.read_tof();
        let currents = self.read_currents();
        SensorBlock {
            accel: imu.accel,
            gyro: imu.gyro,
            tof_mm,
            currents,
        }
    }

    // ---- telemetry (D15) ---------------------------------------------------

    pub(super) fn telemetry_active(&self) -> bool {
        self.telemetry.is_on() && self.host_access() == HostAccess::Granted
    }

    pub(super) fn update_telemetry_schedule(&mut self) {
        if self.telemetry_active() {
            if self.timers.get(Timer::Telemetry).is_none() {
                self.phase = Phase::Imu;
                let at = self.now + Duration::from_millis(self.timing.telemetry_period_ms);
                self.timers.arm(Timer::Telemetry, at);
            }
        } else {
            if self.timers.get(Timer::Telemetry).is_some() && self.phase == Phase::Currents {
                // An interval cut short still uses up its index.
                self.telemetry_index = self.telemetry_index.wrapping_add(1);
            }
            self.phase = Phase::Imu;
            self.timers.clear(Timer::Telemetry);
        }
    }

    pub(super) fn gap_ms(&self) -> u64 {
        self.timing
            .telemetry_gap_ms
            .min(self.timing.telemetry_period_ms)
    }

    pub(super) fn telemetry_tick(&mut self, at: Instant) {
        if !self.telemetry_active() {
            self.phase = Phase::Imu;
            return;
        }
        let index = self.telemetry_index;
        let (packet, next) = match self.phase {
            Phase::Imu => {
                let imu = self.read_imu();
                let tof_mm = self.read_tof();
                self.phase = Phase::Currents;
                let pkt = Telemetry::Imu {
                    index,
                    accel: imu.accel,
                    gyro: imu.gyro,
                    tof_mm,
                };
                (pkt, self.after(at, self.gap_ms()))
            }
            Phase::Currents => {
                let currents = self.read_currents();
                self.phase = Phase::Imu;
                self.telemetry_index = index.wrapping_add(1);
                let pkt = Telemetry::Currents { index, currents };
                (
                    pkt,
                    self.after(
                        at,
                        self.timing
                            .telemetry_period_ms
                            .saturating_sub(self.gap_ms()),
                    ),
                )
            }
        };
        bump(&mut self.counters.telemetry_packets);
        self.emit(Output::BleNotify(Notification::Telemetry(packet)));
        self.timers.arm(Timer::Telemetry, next);
    }
}
