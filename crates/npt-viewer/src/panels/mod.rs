//! The UI: a control panel on the left, the three viewports, a status bar.

pub mod controls;
pub mod drop;
pub mod status;
pub mod timeline;
pub mod viewports;
