//! Command-line handling shared by the examples: `--tcp ADDR`, `--port
//! PATH` or `--sim` (a twin in this process, at real time), plus `--name
//! VALUE` options of each example.

use std::collections::HashMap;

use roverhat::{Error, Rover};

/// Parsed arguments: the link and the other `--name value` pairs.
pub struct Args {
    link: Option<(String, String)>,
    options: HashMap<String, String>,
}

impl Args {
    /// Parses `std::env::args`; prints `usage` and exits 2 on a bad line.
    pub fn parse(usage: &str) -> Args {
        let mut link = None;
        let mut options = HashMap::new();
        let mut args = std::env::args().skip(1);
        while let Some(flag) = args.next() {
            let Some(name) = flag.strip_prefix("--") else {
                fail(usage, &format!("unexpected argument {flag:?}"));
            };
            if name == "help" {
                println!("{usage}");
                std::process::exit(0);
            }
            if name == "sim" {
                link = Some(("sim".to_owned(), String::new()));
                continue;
            }
            let Some(value) = args.next() else {
                fail(usage, &format!("{flag} needs a value"));
            };
            match name {
                "tcp" | "port" => link = Some((name.to_owned(), value)),
                _ => {
                    options.insert(name.to_owned(), value);
                }
            }
        }
        if link.is_none() {
            fail(usage, "give --tcp ADDR, --port PATH or --sim");
        }
        Args { link, options }
    }

    /// Opens the link given on the command line.
    pub fn connect(&self) -> Result<Rover, Error> {
        match &self.link {
            Some((kind, target)) if kind == "tcp" => Rover::connect_tcp(target),
            #[cfg(feature = "sim")]
            Some((kind, _)) if kind == "sim" => {
                // The twin lives as long as its transport, so as long as
                // the `Rover`.
                let twin = roverhat::sim::SimHandle::new(roverhat::sim::TwinConfig::default())
                    .map_err(|e| Error::Usage(format!("cannot build the twin: {e}")))?;
                Ok(Rover::new(twin.transport()).with_config(twin.client_config()))
            }
            #[cfg(not(feature = "sim"))]
            Some((kind, _)) if kind == "sim" => Err(Error::Usage(
                "--sim needs the SDK's `sim` feature (on by default)".into(),
            )),
            Some((_, target)) => Rover::open_serial(target),
            None => Err(Error::Usage("no link given".into())),
        }
    }

    /// A numeric option, or `default`.
    pub fn number(&self, name: &str, default: f64) -> f64 {
        match self.options.get(name) {
            None => default,
            Some(v) => v.parse().unwrap_or_else(|_| {
                eprintln!("--{name} wants a number, not {v:?}");
                std::process::exit(2)
            }),
        }
    }
}

fn fail(usage: &str, why: &str) -> ! {
    eprintln!("{why}\n\n{usage}");
    std::process::exit(2)
}

/// Runs `body`, printing an error with its hint and exiting 1 (the
/// device refused), 2 (a bad value) or 3 (the link failed), as `rover` does.
pub fn run(body: impl FnOnce() -> Result<(), Error>) {
    if let Err(e) = body() {
        eprintln!("error: {e}");
        if let Some(hint) = e.hint() {
            eprintln!("hint: {hint}");
        }
        std::process::exit(match e.kind() {
            roverhat::ErrorKind::Device => 1,
            roverhat::ErrorKind::Usage => 2,
            roverhat::ErrorKind::Transport => 3,
        });
    }
}
