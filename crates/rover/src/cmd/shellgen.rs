//! The commands about `rover` itself: `rover completions SHELL` (a
//! completion script, clap_complete), `rover man` (the man pages,
//! clap_mangen) and `rover link` (the link a command would use, and where
//! it came from: [`crate::config`]).
//!
//! ```
//! let r = roverhat_cli::run(["rover", "completions", "fish"]);
//! assert_eq!(r.exit.code(), 0);
//! assert!(r.stdout.contains("complete -c rover"));
//! ```

use std::path::PathBuf;

use clap::{Args, CommandFactory};
use clap_complete::Shell;
use serde_json::json;

use crate::config::{self, Origin};
use crate::link::{LinkArgs, LinkChoice};
use crate::{Cli, Console, Exit, Failure};

/// Arguments of `rover completions`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
Install, for example:
  bash  rover completions bash > ~/.local/share/bash-completion/completions/rover
  zsh   rover completions zsh > ~/.zfunc/_rover   (with fpath+=~/.zfunc before compinit)
  fish  rover completions fish > ~/.config/fish/completions/rover.fish")]
pub struct CompletionsArgs {
    /// The shell (case does not matter)
    #[arg(value_enum, ignore_case = true)]
    pub shell: Shell,
}

/// Arguments of `rover man`.
#[derive(Debug, Clone, Args)]
pub struct ManArgs {
    /// Write rover.1 and a page for each subcommand (rover-watch.1, ...) into this existing directory
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The words after `rover ble` in a build without the feature.
#[derive(Debug, Clone, Args)]
pub struct Unbuilt {
    /// Ignored: the subcommand is not built in.
    #[arg(num_args = 0.., allow_hyphen_values = true, trailing_var_arg = true)]
    pub args: Vec<String>,
}

/// `rover completions SHELL`.
pub fn completions(args: &CompletionsArgs, con: &mut Console<'_>) -> Exit {
    let mut cmd = Cli::command();
    let mut buf = Vec::new();
    clap_complete::generate(args.shell, &mut cmd, "rover", &mut buf);
    con.print(&String::from_utf8_lossy(&buf));
    Exit::Success
}

/// `rover man [--out DIR]`.
pub fn man(args: &ManArgs, con: &mut Console<'_>) -> Exit {
    let cmd = Cli::command();
    match &args.out {
        None => {
            let mut buf = Vec::new();
            if let Err(e) = clap_mangen::Man::new(cmd).render(&mut buf) {
                return con.fail(&Failure::Usage(format!("cannot render the man page: {e}")));
            }
            con.print(&String::from_utf8_lossy(&buf));
            Exit::Success
        }
        Some(dir) => {
            if !dir.is_dir() {
                return con.fail(&Failure::Usage(format!(
                    "--out {} is not a directory (rover man does not create one)",
                    dir.display()
                )));
            }
            match clap_mangen::generate_to(cmd, dir) {
                Ok(()) => {
                    con.note(&format!("man pages written to {}\n", dir.display()));
                    Exit::Success
                }
                Err(e) => con.fail(&Failure::Usage(format!(
                    "cannot write the man pages to {}: {e}",
                    dir.display()
                ))),
            }
        }
    }
}

/// `rover link`: the link, baud rate and timeout a device command would
/// use with these flags, each with where it came from.
pub fn link(link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let path = config::config_path();
    let file_state = match &path {
        Some(p) if p.is_file() => "read",
        Some(_) => "not found",
        None => "no configuration directory",
    };
    let path_text = path
        .as_ref()
        .map_or_else(|| String::from("(none)"), |p| p.display().to_string());
    let choice = if link.any() {
        match link.choice() {
            Ok(c) => Some(c),
            Err(f) => return con.fail(&f),
        }
    } else {
        None
    };
    let link_text = match &choice {
        None => None,
        Some(LinkChoice::Serial { path, .. }) => Some(format!("--port {path}")),
        Some(LinkChoice::Tcp(a)) => Some(format!("--tcp {a}")),
        Some(LinkChoice::Sim) => Some(String::from("--sim")),
        Some(LinkChoice::Server(u)) => Some(format!("--server {u}")),
        #[cfg(feature = "ble")]
        Some(LinkChoice::Ble(t)) => Some(format!("--ble={t}")),
    };
    let baud = match &choice {
        Some(LinkChoice::Serial { baud, .. }) => Some(*baud),
        _ => link.baud,
    };
    let timeout = match (link.timeout, &choice) {
        (Some(t), _) => format!("{} ms", t.as_millis()),
        (None, Some(LinkChoice::Tcp(_))) => {
            String::from("adaptive (follows the measured round trip)")
        }
        (None, _) => format!("{} ms", roverhat::Config::default().timeout.as_millis()),
    };
    let o = &link.origin;
    if json {
        let v = json!({
            "link": link_text,
            "link_from": link_text.as_ref().map(|_| o.link.to_string()),
            "baud": baud,
            "baud_from": baud.map(|_| o.baud.to_string()),
            "timeout": timeout,
            "timeout_from": o.timeout.to_string(),
            "config_file": path.as_ref().map(|p| p.display().to_string()),
            "config_file_state": file_state,
        });
        con.print(&format!("{v}\n"));
        return Exit::Success;
    }
    let mut text = String::new();
    match &link_text {
        Some(l) => text.push_str(&format!("link:     {l}  (from {})\n", o.link)),
        None => text.push_str(
            "link:     none: give --port, --tcp, --sim or --server, or set ROVER_PORT or \
             ROVER_TCP, or port or tcp in the configuration file\n",
        ),
    }
    if let Some(b) = baud {
        let from = if o.baud == Origin::Builtin && link.baud.is_none() {
            Origin::Builtin
        } else {
            o.baud.clone()
        };
        text.push_str(&format!("baud:     {b}  (from {from})\n"));
    }
    text.push_str(&format!("timeout:  {timeout}  (from {})\n", o.timeout));
    text.push_str(&format!("config:   {path_text} ({file_state})\n"));
    con.print(&text);
    Exit::Success
}
