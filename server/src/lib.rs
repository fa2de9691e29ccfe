//! glperf-server: stores runs submitted by agents and serves the results.
