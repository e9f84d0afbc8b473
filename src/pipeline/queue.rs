//! The bounded queue between ingest (async) and the mask pool (plain
//! threads). When masking falls behind, the oldest frame is dropped: viewers
//! want the newest picture, and the tracker copes with gaps because it uses
//! the real time between frames (paper eq. 13).
//!
//! The queue never blocks. Waking a mask thread is the pool's job
//! ([`super::pool::Inbox::push`]), so a camera with a frame waiting takes its
//! turn in the pool's round-robin.

use crate::frame::Frame;
use std::collections::VecDeque;
use std::sync::{Mutex, MutexGuard};

#[derive(Debug)]
struct State {
    frames: VecDeque<Frame>,
    closed: bool,
    dropped: u64,
}

/// A drop-oldest queue of camera frames.
#[derive(Debug)]
pub struct FrameQueue {
    capacity: usize,
    state: Mutex<State>,
}

impl FrameQueue {
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            capacity,
            state: Mutex::new(State { frames: VecDeque::with_capacity(capacity), closed: false, dropped: 0 }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding this lock cannot leave the deque inconsistent.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Adds a frame without blocking; returns true when an older frame had
    /// to be dropped to make room. Frames pushed after `close` are dropped.
    pub fn push(&self, frame: Frame) -> bool {
        let mut s = self.lock();
        if s.closed {
            return false;
        }
        let dropped = if s.frames.len() >= self.capacity {
            s.frames.pop_front();
            s.dropped += 1;
            true
        } else {
            false
        };
        s.frames.push_back(frame);
        dropped
    }

    /// The oldest frame, if any.
    pub fn pop(&self) -> Option<Frame> {
        self.lock().frames.pop_front()
    }

    /// Stops accepting frames. Frames already queued are discarded: during
    /// shutdown nobody will see them.
    pub fn close(&self) {
        let mut s = self.lock();
        s.closed = true;
        s.frames.clear();
    }

    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Frames dropped because the queue was full, since creation.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    pub fn len(&self) -> usize {
        self.lock().frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytes::Bytes;
    use std::time::Instant;

    fn frame(seq: u64) -> Frame {
        Frame { seq, captured_at: Instant::now(), connection: 0, jpeg: Bytes::new() }
    }

    #[test]
    fn drops_the_oldest_when_full() {
        let q = FrameQueue::new(2);
        assert!(!q.push(frame(1)));
        assert!(!q.push(frame(2)));
        assert!(q.push(frame(3)));
        assert_eq!(q.dropped(), 1);
        let seqs: Vec<u64> = std::iter::from_fn(|| q.pop()).map(|f| f.seq).collect();
        assert_eq!(seqs, vec![2, 3]);
        assert!(q.pop().is_none());
    }

    #[test]
    fn close_discards_and_refuses_frames() {
        let q = FrameQueue::new(4);
        q.push(frame(1));
        q.push(frame(2));
        q.close();
        assert!(q.is_closed() && q.is_empty());
        assert!(!q.push(frame(9)), "closed queue takes nothing");
        assert!(q.pop().is_none());
        assert_eq!(q.dropped(), 0, "discarding at close is not a queue_full drop");
    }
}
