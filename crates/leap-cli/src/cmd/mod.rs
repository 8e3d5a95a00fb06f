//! One module per subcommand; each turns parsed arguments into library calls,
//! files and printed summaries.

pub mod adapt;
pub mod bag;
pub mod diagnose;
pub mod eval;
pub mod predict;
pub mod ros2;
pub mod sim;
pub mod track;
pub mod train;
pub mod wrist;
pub mod wrist_sim;
