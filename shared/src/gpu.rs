//! Canonical GPU identity from the GL strings. Placeholder until the GPU-identity work lands.
