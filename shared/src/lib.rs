//! The wire format of a glperf run, shared by `glperf-agent` (which produces it) and
//! `glperf-server` (which stores it), so there is exactly one definition of every field.
//!
//! - [`run`]: the serde types of a run as POSTed to `/api/v1/runs`.
//! - [`validate`]: every check the server applies before storing a run.
//! - [`gpu`]: canonical GPU name, slug, vendor and driver version from the GL strings.
//! - [`scenes`]: the scene catalogue, the one list of the suite's scenes.
//! - [`image`]: what `image.sha256` hashes, and the limits on uploaded frames.
//! - [`stats`]: the one quantile rule (type 7) of the agent, the server and the benches.

pub mod audit;
pub mod gpu;
pub mod image;
pub mod quality;
pub mod run;
pub mod scenes;
pub mod stats;
pub mod validate;

#[cfg(feature = "fixtures")]
pub mod fixture;

pub use run::*;

/// Version of the HTTP protocol between agent and server. The server sends it in the
/// [`PROTOCOL_HEADER`] header of every response, so an agent built for another version can say
/// so clearly instead of failing to parse a body.
pub const PROTOCOL_VERSION: u32 = 1;

/// Response header that carries [`PROTOCOL_VERSION`].
pub const PROTOCOL_HEADER: &str = "x-glperf-protocol";

/// The render size the thesis fixed so that results compare (and the agent's default). Runs at
/// any other size are compared only with runs at that same size.
pub const REFERENCE_SIZE: (u32, u32) = (700, 700);

/// Largest run body the server accepts, in bytes.
pub const MAX_BODY_BYTES: usize = 1024 * 1024;
