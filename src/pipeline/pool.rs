//! A fixed pool of mask threads serving every camera in turn.
//!
//! One thread per camera put 40 runnable threads on 2 cores for 40
//! cameras: each frame's ~6 ms of work took tens to hundreds of ms of wall
//! time (docs/benchmarks.md). Here N threads (one per core by default) take
//! turns over the cameras instead, so a frame is masked in about its CPU
//! time and a camera waits at most one round of the others.
//!
//! ```text
//! Inbox::push ─► FrameQueue of camera i ─► ready list (FIFO of cameras) ─► N mask threads
//!   (ingest)      drop-oldest               a camera is in it at most once,   one frame of camera i,
//!                                           never while a thread masks it     then i goes to the back
//! ```
//!
//! A camera is never masked by two threads at once (its tracker is
//! sequential, paper 9.2), and its frames are masked in arrival order.
//! Cameras do not starve each other: a thread masks one frame of a camera
//! and puts the camera back at the end of the ready list, so a flooding
//! camera gets one frame per round like every other waiting camera.

use super::queue::FrameQueue;
use super::worker::{LoopState, Worker};
use crate::frame::Frame;
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// Most mask threads one pool runs.
pub const MAX_MASK_THREADS: usize = 256;

/// Where a camera is in the round-robin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Turn {
    /// No frame queued, or its frames were discarded at shutdown.
    Idle,
    /// In the ready list.
    Waiting,
    /// A thread is masking one of its frames.
    Busy,
}

#[derive(Debug)]
struct RunState {
    ready: VecDeque<usize>,
    turns: Vec<Turn>,
    closed: bool,
    /// Threads blocked in [`Scheduler::next`] (or woken and not yet back
    /// in it). A thread not counted here looks at the ready list before it
    /// waits, so a camera pushed while no thread is idle needs no wake-up.
    idle: usize,
}

/// Which camera a thread masks next. Lock order: the run state may be held
/// while a [`FrameQueue`] is locked, never the other way round.
#[derive(Debug)]
struct Scheduler {
    queues: Vec<Arc<FrameQueue>>,
    state: Mutex<RunState>,
    wake: Condvar,
}

impl Scheduler {
    fn lock(&self) -> MutexGuard<'_, RunState> {
        // Every update below leaves the state consistent before anything can panic.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Camera `i` got a frame: it joins the ready list unless it is already
    /// there or being masked (the thread masking it looks again when done).
    fn frame_queued(&self, i: usize) {
        let mut s = self.lock();
        if s.closed || s.turns[i] != Turn::Idle {
            return;
        }
        s.turns[i] = Turn::Waiting;
        s.ready.push_back(i);
        let idle = s.idle > 0;
        drop(s);
        // std's condvar makes a futex call on every notify, waiter or not:
        // under load (every thread busy) each frame would pay one for nothing.
        if idle {
            self.wake.notify_one();
        }
    }

    /// Blocks until a camera is ready and takes it; `None` once closed.
    fn next(&self) -> Option<usize> {
        let mut s = self.lock();
        loop {
            if s.closed {
                return None;
            }
            if let Some(i) = s.ready.pop_front() {
                debug_assert_eq!(s.turns[i], Turn::Waiting, "camera {i} taken twice");
                s.turns[i] = Turn::Busy;
                return Some(i);
            }
            s.idle += 1;
            s = self.wake.wait(s).unwrap_or_else(PoisonError::into_inner);
            s.idle -= 1;
        }
    }

    /// A thread is done with camera `i`: back of the ready list if more of
    /// its frames are queued, else idle until the next one arrives.
    fn finished(&self, i: usize) {
        let mut s = self.lock();
        debug_assert_eq!(s.turns[i], Turn::Busy);
        if !s.closed && !self.queues[i].is_empty() {
            s.turns[i] = Turn::Waiting;
            s.ready.push_back(i);
            // This thread takes it itself if no other is idle (it calls `next` now).
            let idle = s.idle > 0;
            drop(s);
            if idle {
                self.wake.notify_one();
            }
        } else {
            s.turns[i] = Turn::Idle;
        }
    }

    /// Closes every queue (discarding queued frames) and wakes every thread.
    fn close(&self) {
        for q in &self.queues {
            q.close();
        }
        self.lock().closed = true;
        self.wake.notify_all();
    }
}

/// A camera's mask state, touched by one thread at a time.
#[derive(Debug)]
struct Camera {
    worker: Worker,
    state: LoopState,
    /// The camera's span for its log lines, made once (not per frame).
    span: tracing::Span,
}

/// Ingest's handle on one camera's queue.
#[derive(Debug, Clone)]
pub struct Inbox {
    camera: usize,
    queue: Arc<FrameQueue>,
    scheduler: Arc<Scheduler>,
}

impl Inbox {
    /// Queues `frame` for masking without blocking. Returns true when an
    /// older frame was dropped to make room (count it as `queue_full`).
    pub fn push(&self, frame: Frame) -> bool {
        let dropped = self.queue.push(frame);
        self.scheduler.frame_queued(self.camera);
        dropped
    }

    /// The camera's frame queue (for its length and drop counter).
    pub fn queue(&self) -> &FrameQueue {
        &self.queue
    }
}

/// The running mask threads. Dropping the pool stops them (without
/// waiting); [`MaskPool::join`] waits.
#[derive(Debug)]
pub struct MaskPool {
    scheduler: Arc<Scheduler>,
    threads: Vec<JoinHandle<()>>,
}

impl MaskPool {
    /// Starts `threads` mask threads (clamped to 1..=[`MAX_MASK_THREADS`])
    /// for `workers`; camera `i` is `workers[i]`, fed through
    /// [`MaskPool::inboxes`]`()[i]`. Each gets a queue of
    /// `config.queue_frames`.
    pub fn start(threads: usize, workers: Vec<Worker>) -> std::io::Result<MaskPool> {
        let queues: Vec<_> = workers.iter().map(|w| Arc::new(FrameQueue::new(w.config.queue_frames))).collect();
        let scheduler = Arc::new(Scheduler {
            state: Mutex::new(RunState {
                ready: VecDeque::with_capacity(queues.len()),
                turns: vec![Turn::Idle; queues.len()],
                closed: false,
                idle: 0,
            }),
            queues,
            wake: Condvar::new(),
        });
        let cameras: Arc<[Mutex<Camera>]> = workers
            .into_iter()
            .map(|worker| {
                let span = tracing::info_span!("camera", camera = %worker.camera_id);
                Mutex::new(Camera { worker, state: LoopState::default(), span })
            })
            .collect();
        let mut pool = MaskPool { scheduler, threads: Vec::new() };
        let threads = threads.clamp(1, MAX_MASK_THREADS);
        // With several mask threads, frames of different cameras already run
        // in parallel: each thread then does its frame's data-parallel work
        // itself instead of handing it to rayon's pool and waiting, which
        // costs a wake-up and two context switches per parallel stage.
        let inline = threads > 1;
        for n in 0..threads {
            let (scheduler, cameras) = (Arc::clone(&pool.scheduler), Arc::clone(&cameras));
            let spawned = std::thread::Builder::new()
                .name(format!("mask-{n}"))
                .spawn(move || serve(&scheduler, &cameras, inline));
            // On error, dropping the pool stops the threads already started.
            pool.threads.push(spawned?);
        }
        Ok(pool)
    }

    /// One inbox per camera, in the order of the workers given to `start`.
    pub fn inboxes(&self) -> Vec<Inbox> {
        (self.scheduler.queues.iter().enumerate())
            .map(|(camera, queue)| Inbox { camera, queue: Arc::clone(queue), scheduler: Arc::clone(&self.scheduler) })
            .collect()
    }

    pub fn threads(&self) -> usize {
        self.threads.len()
    }

    /// Closes every camera's queue (queued frames are discarded, later
    /// pushes refused) and tells the threads to stop after the frame each is
    /// masking. Does not wait; see [`MaskPool::join`].
    pub fn close(&self) {
        self.scheduler.close();
    }

    /// Closes the pool and waits for every thread to finish its frame and
    /// exit. Blocks: call from a plain thread or `spawn_blocking`. When it
    /// returns, every camera's publisher is dropped, which ends the viewers'
    /// streams.
    pub fn join(mut self) {
        self.close();
        for handle in std::mem::take(&mut self.threads) {
            if handle.join().is_err() {
                tracing::error!("a mask thread panicked");
            }
        }
    }
}

impl Drop for MaskPool {
    fn drop(&mut self) {
        // Never block here (this may run on a tokio worker): the threads exit on their own.
        self.close();
    }
}

/// A mask thread: one frame of the next ready camera at a time. With
/// `inline`, the thread is a one-thread rayon pool of its own, so the
/// frame's parallel loops run on it without a hand-off.
fn serve(scheduler: &Scheduler, cameras: &[Mutex<Camera>], inline: bool) {
    let own_pool = match inline {
        true => rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .use_current_thread()
            .thread_name(|_| "mask-inline".into())
            .build()
            .map_err(|e| tracing::warn!(error = %e, "a mask thread uses rayon's shared pool"))
            .ok(),
        false => None,
    };
    while let Some(i) = scheduler.next() {
        if let Some(frame) = scheduler.queues[i].pop() {
            // Uncontended: only the thread holding camera i's turn locks it.
            let mut camera = cameras[i].lock().unwrap_or_else(PoisonError::into_inner);
            let Camera { worker, state, span } = &mut *camera;
            let _enter = span.enter();
            match &own_pool {
                Some(pool) => pool.install(|| worker.step(frame, state)),
                None => worker.step(frame, state),
            }
        }
        scheduler.finished(i);
    }
    tracing::debug!("mask thread stopped");
}

#[cfg(test)]
#[path = "pool_tests.rs"]
mod tests;
