//! Counts of the GL calls the wrappers of this module issue, by kind, per thread.
//!
//! Every wrapper method a frame can use (binds, uniform and buffer uploads, clears, draws,
//! state changes, finish and read-back) records its calls here right where it makes them, so a
//! [`snapshot`] before and after a piece of code says which GL calls that code issued (nothing
//! outside `gl/` may call GL). Creating objects (compiling, uploading textures and meshes) is
//! setup and not counted. The scene renderer keeps the difference of its last
//! frame ([`crate::scene::SceneRenderer::last_frame_calls`]) and `agent/tests/leave_out.rs`
//! holds every scene to its per-frame budget with it.
//!
//! Cost when nobody looks: one thread-local `Cell` increment per GL call, no allocation. GL
//! contexts are current on one thread, so per-thread counts are per-context counts. Debug
//! builds also call `glGetError` in [`crate::check_gl!`]; that diagnostic is not counted.

use std::cell::Cell;
use std::fmt;

/// The kinds of GL call that are counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    /// `glDrawElements`.
    Draw,
    /// `glUseProgram`.
    UseProgram,
    /// `glBindVertexArray`.
    BindVertexArray,
    /// `glActiveTexture` and `glBindTexture`.
    BindTexture,
    /// `glBindBuffer`, `glBindBufferBase`.
    BindBuffer,
    /// `glBindFramebuffer`.
    BindFramebuffer,
    /// `glUniform*`.
    Uniform,
    /// `glBufferSubData` (and the `glBufferData` of a new buffer).
    BufferUpload,
    /// `glClear`, `glClearBuffer*`.
    Clear,
    /// Fixed-function and context state: enable/disable, depth and cull modes, viewport, clear
    /// values, block bindings.
    State,
    /// `glFinish`, `glFlush`, `glReadPixels` (synchronisation and read-back).
    Sync,
}

/// Number of [`Call`] kinds.
pub const KINDS: usize = 11;

impl Call {
    /// Every kind, in the order of [`GlCalls`]'s fields when printed.
    pub const ALL: [Call; KINDS] = [
        Call::Draw,
        Call::UseProgram,
        Call::BindVertexArray,
        Call::BindTexture,
        Call::BindBuffer,
        Call::BindFramebuffer,
        Call::Uniform,
        Call::BufferUpload,
        Call::Clear,
        Call::State,
        Call::Sync,
    ];

    /// Short name for tables and messages.
    pub fn name(self) -> &'static str {
        match self {
            Call::Draw => "draw",
            Call::UseProgram => "use_program",
            Call::BindVertexArray => "bind_vao",
            Call::BindTexture => "bind_texture",
            Call::BindBuffer => "bind_buffer",
            Call::BindFramebuffer => "bind_fbo",
            Call::Uniform => "uniform",
            Call::BufferUpload => "buffer_upload",
            Call::Clear => "clear",
            Call::State => "state",
            Call::Sync => "sync",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

thread_local! {
    static COUNTS: [Cell<u64>; KINDS] = const { [const { Cell::new(0) }; KINDS] };
}

/// Records one call of `kind` (the wrappers call this next to each GL call).
#[inline]
pub fn record(kind: Call) {
    record_n(kind, 1);
}

/// Records `n` calls of `kind`.
#[inline]
pub fn record_n(kind: Call, n: u64) {
    COUNTS.with(|c| {
        let cell = &c[kind.index()];
        cell.set(cell.get().wrapping_add(n));
    });
}

/// Counts of GL calls by kind: running totals from [`snapshot`], or the calls between two
/// snapshots from [`GlCalls::since`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GlCalls([u64; KINDS]);

/// The running totals of this thread.
pub fn snapshot() -> GlCalls {
    COUNTS.with(|c| GlCalls(std::array::from_fn(|i| c[i].get())))
}

impl GlCalls {
    /// Nothing counted.
    pub const NONE: GlCalls = GlCalls([0; KINDS]);

    /// The calls made after `earlier` up to `self`.
    pub fn since(&self, earlier: &GlCalls) -> GlCalls {
        GlCalls(std::array::from_fn(|i| {
            self.0[i].wrapping_sub(earlier.0[i])
        }))
    }

    pub fn get(&self, kind: Call) -> u64 {
        self.0[kind.index()]
    }

    /// `self` with `kind` set to `n` (for writing expected budgets).
    pub fn with(mut self, kind: Call, n: u64) -> GlCalls {
        self.0[kind.index()] = n;
        self
    }

    /// All calls together.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }
}

impl fmt::Display for GlCalls {
    /// The non-zero kinds, e.g. `draw 1, uniform 2, buffer_upload 1, clear 1` (`none` if empty).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for kind in Call::ALL {
            let n = self.get(kind);
            if n == 0 {
                continue;
            }
            if !first {
                f.write_str(", ")?;
            }
            write!(f, "{} {n}", kind.name())?;
            first = false;
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_by_kind_between_snapshots() {
        let a = snapshot();
        record(Call::Draw);
        record(Call::Uniform);
        record_n(Call::Uniform, 2);
        let d = snapshot().since(&a);
        assert_eq!(d.get(Call::Draw), 1);
        assert_eq!(d.get(Call::Uniform), 3);
        assert_eq!(d.total(), 4);
        assert_eq!(d, GlCalls::NONE.with(Call::Draw, 1).with(Call::Uniform, 3));
        assert_eq!(d.to_string(), "draw 1, uniform 3");
        assert_eq!(GlCalls::NONE.to_string(), "none");
        // Every kind has its own slot.
        for (i, k) in Call::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
    }

    #[test]
    fn other_threads_do_not_count_here() {
        let a = snapshot();
        std::thread::spawn(|| record_n(Call::Draw, 5))
            .join()
            .unwrap();
        assert_eq!(snapshot().since(&a), GlCalls::NONE);
    }
}
