//! The pieces several pages are built from. Pages import these, never each other:
//!
//! - [`format`]: numbers, dates, ratios and their intervals.
//! - [`bars`]: summary cell → bar, and the linear/log axis switch.
//! - [`checks`], [`quality`]: the stability-check and image-quality sections.
//! - [`error_chart`]: error against run time.
//! - [`audit`]: "error bars hold for 9 of 10 runs".
//! - [`busy`]: the busy-machine warning of a run.
//! - [`changes`]: the table of changes between driver versions.
//! - [`frames`]: scene frames, their differences across drivers, a run's frames.
//! - [`facts`]: what each GPU is (clock, VRAM, max GL, PCI device, first seen); [`fact_chart`]:
//!   a scene's FPS against one of them.
//!
//! Quantiles are [`crate::stats::quantile`], the one definition server-wide.

pub mod audit;
pub mod bars;
pub mod busy;
pub mod changes;
pub mod checks;
pub mod error_chart;
pub mod fact_chart;
pub mod facts;
pub mod format;
pub mod frames;
pub mod quality;

pub use crate::stats::quantile;
