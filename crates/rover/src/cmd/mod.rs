//! Subcommands that live in their own files: `record`, `replay` and `plot`
//! (runs to and from MCAP files), and the recording side of `rover sim`.

pub mod plot;
pub mod record;
pub mod replay;
pub mod sim_record;
