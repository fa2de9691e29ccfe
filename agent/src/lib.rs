//! glperf-agent: renders the five scenes headless, measures them and submits the run.
//!
//! - [`gl`]: every unsafe GL call: context, programs, textures, meshes, render targets, timers.
//! - [`gpu_facts`]: what the GPU is (PCI ids, memory, clock, highest GL version), `machine.gpu`.
//! - [`scene`]: the five scene declarations ([`scene::REGISTRY`]) and their geometry and lights.
//! - [`measure`]: the frame loop, the stopping rule and the statistics.
//! - [`assets`]: the procedural textures, their generator and the embedded PNGs.
//! - [`submit`]: sending a run (and its frames, [`frame`]) to the server, retries and the spool.
//! - [`stability`]: `glperf-agent check`, extreme cases rendered into float targets.
//! - [`quality`]: `glperf-agent quality`, image error of each technique against its cost.
//! - [`reference`]: f64 CPU reference of the parallax and shadow functions.
//! - [`run`]: the main run ([`run::run_suite`]): measurement, history, check, quality, the run.

pub mod assets;
pub mod frame;
pub mod gl;
pub mod gpu_facts;
pub mod measure;
pub mod quality;
pub mod reference;
pub mod report;
pub mod run;
pub mod scene;
pub mod stability;
pub mod submit;
pub mod sysinfo;
