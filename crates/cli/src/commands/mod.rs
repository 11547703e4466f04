//! One module per subcommand; each has its clap `…Args` and a `run(&args, &Ctx) -> Result<Value>`
//! that prints human text (unless `--json`) and returns the JSON object of the command.

pub mod backup;
pub mod build;
pub mod cluster;
pub mod common;
pub mod copy;
pub mod edges;
pub mod evaluate;
pub mod export;
pub mod localize;
pub mod plan;
pub mod reduce;
pub mod relpose;
