#![allow(unsafe_code)] // GL is an unsafe C API; every unsafe call of the agent lives here.
//! Placeholder.
