//! Regenerates the procedural textures in `assets/textures/` (see `glperf_agent::assets`).
//!
//! ```text
//! cargo run -p glperf-agent --bin glperf-gen-assets [DIR]
//! ```
//!
//! `DIR` defaults to the repository's `assets/textures/`, found from this crate's manifest so the
//! command works from any working directory.

use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/textures"));
    glperf_agent::assets::write_all(&dir)?;
    for name in glperf_agent::assets::FILE_NAMES {
        let path = dir.join(name);
        let bytes = std::fs::metadata(&path)?.len();
        println!("wrote {} ({bytes} bytes)", path.display());
    }
    Ok(())
}
