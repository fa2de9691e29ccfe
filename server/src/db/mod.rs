//! Database access: ingest of runs and the read queries behind API and pages.

pub mod pages;
