//! `rover ports`: the serial ports this machine has, with USB details
//! where the system gives them, so the board's port can be told from the
//! others before passing it to `--port`.
//!
//! On a Raspberry Pi the HAT sits on the GPIO UART, which the system names
//! through the `/dev/serial0` and `/dev/serial1` links; those are listed
//! with the port they point to.
//!
//! ```
//! use roverhat_cli::ports::PortInfo;
//!
//! let p = PortInfo::plain("/dev/ttyAMA0");
//! assert_eq!(p.summary(), "/dev/ttyAMA0");
//! ```

use std::path::Path;

use serde::Serialize;
use serde_json::Value;
use serialport::SerialPortType;

use crate::{Console, Exit};

/// One serial port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortInfo {
    /// The path to pass to `--port`.
    pub name: String,
    /// What kind of port: `usb`, `pci`, `bluetooth`, `link` or `other`.
    pub kind: &'static str,
    /// USB vendor and product ids.
    pub usb_id: Option<(u16, u16)>,
    /// USB manufacturer string.
    pub manufacturer: Option<String>,
    /// USB product string.
    pub product: Option<String>,
    /// USB serial number.
    pub serial_number: Option<String>,
    /// For a link such as `/dev/serial0`: the port it points to.
    pub target: Option<String>,
}

/// One port in `rover ports --json`.
#[derive(Serialize)]
struct PortJson<'a> {
    name: &'a str,
    kind: &'static str,
    usb_vid: Option<u16>,
    usb_pid: Option<u16>,
    manufacturer: Option<&'a str>,
    product: Option<&'a str>,
    serial_number: Option<&'a str>,
    target: Option<&'a str>,
}

/// `rover ports --json`.
#[derive(Serialize)]
struct PortsJson {
    ports: Vec<Value>,
}

impl PortInfo {
    /// A port known by name only.
    #[must_use]
    pub fn plain(name: &str) -> PortInfo {
        PortInfo {
            name: name.to_owned(),
            kind: "other",
            usb_id: None,
            manufacturer: None,
            product: None,
            serial_number: None,
            target: None,
        }
    }

    /// One line: the name, then what is known about it.
    #[must_use]
    pub fn summary(&self) -> String {
        let mut s = self.name.clone();
        if let Some(t) = &self.target {
            s.push_str(&format!(" -> {t} (the GPIO UART on a Raspberry Pi)"));
        }
        if let Some((vid, pid)) = self.usb_id {
            s.push_str(&format!("  USB {vid:04x}:{pid:04x}"));
        } else if self.kind != "other" && self.kind != "link" {
            s.push_str(&format!("  {}", self.kind));
        }
        for v in [&self.manufacturer, &self.product].into_iter().flatten() {
            s.push_str(&format!(" {v}"));
        }
        if let Some(sn) = &self.serial_number {
            s.push_str(&format!(" (serial {sn})"));
        }
        s
    }

    /// The port as a JSON object.
    #[must_use]
    pub fn to_json(&self) -> Value {
        serde_json::to_value(PortJson {
            name: &self.name,
            kind: self.kind,
            usb_vid: self.usb_id.map(|(v, _)| v),
            usb_pid: self.usb_id.map(|(_, p)| p),
            manufacturer: self.manufacturer.as_deref(),
            product: self.product.as_deref(),
            serial_number: self.serial_number.as_deref(),
            target: self.target.as_deref(),
        })
        .unwrap_or(Value::Null)
    }
}

/// The serial ports found: the `/dev/serial*` links first, then every port
/// the system lists, by name. Empty when the system cannot list them.
#[must_use]
pub fn list() -> Vec<PortInfo> {
    let mut out = Vec::new();
    for link in ["/dev/serial0", "/dev/serial1"] {
        if let Ok(target) = std::fs::canonicalize(link) {
            out.push(PortInfo {
                kind: "link",
                target: Some(target.display().to_string()),
                ..PortInfo::plain(link)
            });
        }
    }
    // The system's list reads /sys/class/tty; without it there is nothing
    // to list (and asking would fail).
    if cfg!(target_os = "linux") && !Path::new("/sys/class/tty").is_dir() {
        return out;
    }
    let mut found: Vec<PortInfo> = serialport::available_ports()
        .unwrap_or_default()
        .into_iter()
        .map(|p| {
            let mut info = PortInfo::plain(&p.port_name);
            match p.port_type {
                SerialPortType::UsbPort(u) => {
                    info.kind = "usb";
                    info.usb_id = Some((u.vid, u.pid));
                    info.manufacturer = u.manufacturer;
                    info.product = u.product;
                    info.serial_number = u.serial_number;
                }
                SerialPortType::PciPort => info.kind = "pci",
                SerialPortType::BluetoothPort => info.kind = "bluetooth",
                SerialPortType::Unknown => {}
            }
            info
        })
        .collect();
    found.sort_by(|a, b| a.name.cmp(&b.name));
    out.extend(found);
    out
}

/// `rover ports`.
pub fn run(json: bool, con: &mut Console<'_>) -> Exit {
    let ports = list();
    let text = if json {
        let v = PortsJson {
            ports: ports.iter().map(PortInfo::to_json).collect(),
        };
        format!("{}\n", crate::output::to_json(&v))
    } else if ports.is_empty() {
        String::from(
            "no serial ports found; check the cable or adapter, and on a Raspberry Pi enable \
             the UART in raspi-config (it then appears as /dev/serial0)\n",
        )
    } else {
        ports.iter().map(|p| format!("{}\n", p.summary())).collect()
    };
    con.print(&text);
    Exit::Success
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summaries() {
        let usb = PortInfo {
            name: "/dev/ttyUSB0".into(),
            kind: "usb",
            usb_id: Some((0x0403, 0x6001)),
            manufacturer: Some("FTDI".into()),
            product: Some("FT232R USB UART".into()),
            serial_number: Some("A10K".into()),
            target: None,
        };
        assert_eq!(
            usb.summary(),
            "/dev/ttyUSB0  USB 0403:6001 FTDI FT232R USB UART (serial A10K)"
        );
        assert_eq!(usb.to_json()["usb_vid"], 0x0403);
        let link = PortInfo {
            kind: "link",
            target: Some("/dev/ttyAMA0".into()),
            ..PortInfo::plain("/dev/serial0")
        };
        assert!(link.summary().starts_with("/dev/serial0 -> /dev/ttyAMA0"));
        let pci = PortInfo {
            kind: "pci",
            ..PortInfo::plain("/dev/ttyS4")
        };
        assert_eq!(pci.summary(), "/dev/ttyS4  pci");
        // Listing never fails, whatever the machine has.
        let _ = list();
    }
}
