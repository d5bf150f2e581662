//! The twin's BLE: the Peripheral role's host (connect, write Mailbox and
//! Command, take notifications) and the Central role's virtual game
//! controller (connect, stick reports).

use super::*;

impl Twin {
    // ---- BLE from a real host stack ------------------------------------------

    /// Hands the BLE side to a real host stack (`rover sim --hci`): from now
    /// on the stack reports what happens with [`Twin::ble_event`], and the
    /// in-process host and its pairing are not used.
    pub fn use_external_ble(&mut self) {
        self.external_ble = true;
    }

    /// An event of the real BLE stack, fed to the firmware now.
    pub fn ble_event(&mut self, event: BleEvent<'_>) {
        self.deliver(event);
    }

    // ---- BLE, Peripheral role ----------------------------------------------

    fn need(&self, role: Role) -> Result<(), BleApiError> {
        let actual = self.dev.role();
        if actual == role {
            Ok(())
        } else {
            Err(BleApiError::WrongRole {
                needed: Role::name(role),
                actual: Role::name(actual),
            })
        }
    }

    /// A BLE host asks to connect (Peripheral role). It is connected
    /// [`HOST_CONNECT_MS`](crate::ble::HOST_CONNECT_MS) after the board
    /// advertises; advance time to see it. Connecting again while connected
    /// does nothing.
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] in the Central role.
    pub fn host_connect(&mut self) -> Result<(), BleApiError> {
        self.need(Role::Peripheral)?;
        self.radio.host_connect(self.now);
        Ok(())
    }

    /// The host disconnects: the firmware stops the motors (D21), turns
    /// telemetry off, and advertises again. Returns whether a host was
    /// connected.
    pub fn host_disconnect(&mut self) -> bool {
        if self.radio.host_disconnect() {
            self.deliver(BleEvent::Disconnected);
            true
        } else {
            false
        }
    }

    /// Whether a Peripheral-role host is connected.
    #[must_use]
    pub fn host_connected(&self) -> bool {
        matches!(self.radio.link(), Some(LinkPeer::Host(_)))
    }

    /// The number of the connected host's link (1 for the first link the
    /// twin made, counting controller links too); a link that dropped is
    /// never up again under its number.
    #[must_use]
    pub fn host_link(&self) -> Option<u64> {
        match self.radio.link() {
            Some(LinkPeer::Host(n)) => Some(n),
            _ => None,
        }
    }

    fn need_host(&self) -> Result<(), BleApiError> {
        self.need(Role::Peripheral)?;
        if self.host_connected() {
            Ok(())
        } else {
            Err(BleApiError::NotConnected)
        }
    }

    /// The host writes the Mailbox characteristic (D22).
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] or [`BleApiError::NotConnected`].
    pub fn write_mailbox(&mut self, bytes: &[u8]) -> Result<(), BleApiError> {
        self.need_host()?;
        self.dev.handle(
            Instant::from_micros(self.now),
            Input::Ble(BleEvent::MailboxWrite(bytes)),
        );
        self.drain();
        Ok(())
    }

    /// The host writes the Command characteristic (D22): the command runs
    /// with the mailbox, and its Command Response notification is queued.
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] or [`BleApiError::NotConnected`].
    pub fn write_command(&mut self, bytes: &[u8]) -> Result<(), BleApiError> {
        self.need_host()?;
        self.dev.handle(
            Instant::from_micros(self.now),
            Input::Ble(BleEvent::CommandWrite(bytes)),
        );
        self.drain();
        Ok(())
    }

    /// Takes the notifications sent to the host so far, oldest first.
    pub fn take_notifications(&mut self) -> Vec<BleNotification> {
        self.notifications.drain(..).collect()
    }

    /// Takes the oldest notification sent to the host.
    pub fn pop_notification(&mut self) -> Option<BleNotification> {
        self.notifications.pop_front()
    }

    /// Notifications waiting for the host.
    #[must_use]
    pub fn notifications_pending(&self) -> usize {
        self.notifications.len()
    }

    // ---- BLE, Central role: the virtual game controller ------------------

    /// Switches the virtual game controller on (Central role). It connects
    /// once the board scans, pairs (the first time) and encrypts the link,
    /// each after a short delay (see [`crate::ble`]), and reconnects by
    /// itself after a board reset.
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] in the Peripheral role.
    pub fn controller_connect(&mut self) -> Result<(), BleApiError> {
        self.need(Role::Central)?;
        self.radio.controller_connect(self.now);
        Ok(())
    }

    /// Switches the controller off: its link drops and the motors stop
    /// (D21). Returns whether it was connected.
    pub fn controller_disconnect(&mut self) -> bool {
        if self.radio.controller_disconnect() {
            self.deliver(BleEvent::Disconnected);
            true
        } else {
            false
        }
    }

    /// Whether the controller's link is up.
    #[must_use]
    pub fn controller_connected(&self) -> bool {
        self.radio.link() == Some(LinkPeer::Controller)
    }

    /// The controller sends a report: stick axes, raw int16, positive Y
    /// forward. Tank drive through the dead zones (D20).
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] or [`BleApiError::NotConnected`].
    pub fn controller_report(
        &mut self,
        lx: i16,
        ly: i16,
        rx: i16,
        ry: i16,
    ) -> Result<(), BleApiError> {
        self.need(Role::Central)?;
        if !self.controller_connected() {
            return Err(BleApiError::NotConnected);
        }
        self.trace_event(self.now, &TraceEvent::Sticks { lx, ly, rx, ry });
        let report = StickReport { lx, ly, rx, ry };
        self.dev.handle(
            Instant::from_micros(self.now),
            Input::Ble(BleEvent::Controller(report)),
        );
        self.drain();
        Ok(())
    }
}
