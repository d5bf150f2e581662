//! Subcommands that live in their own files: `record`, `replay` and `plot`
//! (runs to and from MCAP files), `dashboard --replay`, and the recording
//! side of `rover sim`.

pub mod dashboard_replay;
pub mod plot;
pub mod record;
pub mod replay;
pub mod sim_record;
