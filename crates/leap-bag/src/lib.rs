//! ROS 2 bags (MCAP storage, CDR messages) in and out of the LEAP dataset schema.
//!
//! People who record HSAs record them in ROS 2: OptiTrack or apriltag poses on tf, a six-axis
//! F/T sensor as WrenchStamped, servo feedback as JointState. This crate turns such a bag into
//! LEAP dataset rows ([`import_to_file`], mapped by a TOPICS.toml, see [`config`]) and a dataset
//! (recordings, predictions) back into a bag that Foxglove and `ros2 bag play` open
//! ([`export_bag`]), without a ROS installation: CDR is decoded by hand ([`cdr`]) and MCAP read
//! and written with the `mcap` crate.
//!
//! Modules follow the data: [`mcap_read`] (records, with recovery of damaged files) ->
//! [`cdr`] (message payloads) -> [`import`] (topics to streams, tf chains) -> [`align`]
//! (common time grid, gaps) -> leap-data rows; and [`export`] for the way back.

pub mod align;
pub mod cdr;
pub mod config;
pub mod error;
pub mod export;
pub mod import;
pub mod mcap_read;

pub use align::{AlignConfig, Gap, NonMonotonic, StreamStats};
pub use config::{StampSource, TopicsConfig};
pub use error::BagError;

pub use export::{export_bag, export_dataset_file, ExportConfig, ExportReport};
pub use import::{
    import_bag, import_bag_bytes, import_to_file, import_to_sink, ImportReport, ImportedBag,
};
