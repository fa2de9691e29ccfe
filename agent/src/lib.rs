//! glperf-agent: renders the five scenes headless, measures them and submits the run.
