//! A ring of `GL_TIME_ELAPSED` queries.
//!
//! Reading a query's result in the frame that issued it stalls the CPU until the GPU has drained
//! the pipeline, which both serialises CPU and GPU and distorts what is measured. The ring issues
//! one query per frame and reads a result only when its slot comes round again, `len` frames
//! later, by which time the GPU has normally finished it (the read still blocks if not, which
//! also keeps the CPU from running more than `len` frames ahead).

use glow::HasContext;

/// Default number of queries in flight.
pub const DEFAULT_RING: usize = 6;

/// Owns its query objects and deletes them on drop.
pub struct TimerRing<'gl> {
    gl: &'gl glow::Context,
    queries: Vec<glow::Query>,
    /// Slot the next frame's query goes into.
    head: usize,
    /// Queries issued and not yet read, oldest at `(head + len - pending) % len`.
    pending: usize,
    active: bool,
}

impl<'gl> TimerRing<'gl> {
    /// Creates `len` (≥ 2) timer queries. Fails when the implementation cannot make them; a
    /// ring that exists may still return zeros (no timer bits), which the caller's comparison
    /// with the CPU clock catches.
    pub fn new(gl: &'gl glow::Context, len: usize) -> Result<Self, String> {
        let len = len.max(2);
        let mut queries = Vec::with_capacity(len);
        for _ in 0..len {
            // SAFETY: the context is current on this thread (GlContext makes it current and is
            // not Send); the query is deleted in Drop.
            match unsafe { gl.create_query() } {
                Ok(q) => queries.push(q),
                Err(e) => {
                    for q in queries {
                        // SAFETY: as above; q was created by this context.
                        unsafe { gl.delete_query(q) };
                    }
                    return Err(e);
                }
            }
        }
        // SAFETY: plain state query.
        let error = unsafe { gl.get_error() };
        if error != glow::NO_ERROR {
            for q in queries {
                // SAFETY: as above.
                unsafe { gl.delete_query(q) };
            }
            return Err(format!(
                "creating timer queries raised GL error 0x{error:04x}"
            ));
        }
        Ok(Self {
            gl,
            queries,
            head: 0,
            pending: 0,
            active: false,
        })
    }

    pub fn len(&self) -> usize {
        self.queries.len()
    }

    /// True when no query is in flight.
    pub fn is_empty(&self) -> bool {
        self.pending == 0
    }

    /// Starts timing a frame. When the ring is full, first reads the oldest query (issued
    /// `len` frames ago) and returns its time in ms.
    pub fn begin(&mut self) -> Option<f64> {
        let n = self.queries.len();
        let done = if self.pending == n {
            Some(self.read_oldest())
        } else {
            None
        };
        // SAFETY: the slot's query is not active (it was read above or never issued).
        unsafe {
            self.gl
                .begin_query(glow::TIME_ELAPSED, self.queries[self.head])
        };
        self.active = true;
        done
    }

    /// Ends the frame started by [`TimerRing::begin`].
    pub fn end(&mut self) {
        if !self.active {
            return;
        }
        // SAFETY: a TIME_ELAPSED query is active (begin was called).
        unsafe { self.gl.end_query(glow::TIME_ELAPSED) };
        self.active = false;
        self.head = (self.head + 1) % self.queries.len();
        self.pending += 1;
    }

    /// Reads every query in flight, oldest first, passing each frame's time in ms to `out`.
    pub fn drain(&mut self, out: &mut dyn FnMut(f64)) {
        self.end();
        while self.pending > 0 {
            out(self.read_oldest());
        }
    }

    fn read_oldest(&mut self) -> f64 {
        let n = self.queries.len();
        let slot = (self.head + n - self.pending) % n;
        // SAFETY: the query in `slot` was issued and ended; QUERY_RESULT blocks until ready.
        let ns = unsafe {
            self.gl
                .get_query_parameter_u64(self.queries[slot], glow::QUERY_RESULT)
        };
        self.pending -= 1;
        ns as f64 / 1e6
    }
}

impl Drop for TimerRing<'_> {
    fn drop(&mut self) {
        self.end();
        for &q in &self.queries {
            // SAFETY: each query was created by this context, which outlives 'gl.
            unsafe { self.gl.delete_query(q) };
        }
    }
}
