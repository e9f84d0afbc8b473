//! Per-thread scratch buffers for the row loops that run on rayon.
//!
//! rayon's `for_each_init` makes its buffers once per piece of work it
//! splits a loop into, which is a dozen or more times per loop and frame
//! (counted with `dhat`: 40 allocations per frame in the blur alone, about
//! 120 in the libjpeg-turbo build's plane conversions). The loops of the
//! mask step take their buffers from the thread they run on instead, kept
//! from row to row and from frame to frame, so a frame of a size the
//! thread has seen allocates nothing in them. Each buffer is a row or two
//! of the widest frame the thread has worked on: at most about 70 KiB a
//! buffer, at the codec's 8192-pixel limit with the largest blur.

use std::cell::RefCell;
use std::thread::LocalKey;

/// Runs `f` with this thread's value of `key`.
///
/// A loop whose body re-entered itself on the same thread (none does: the
/// bodies make no rayon calls, so a thread cannot pick up another row
/// while it is inside one) would find the buffer borrowed; it then gets a
/// fresh one, which is what `for_each_init` would have given it.
pub(crate) fn with<T: Default + 'static, R>(key: &'static LocalKey<RefCell<T>>, f: impl FnOnce(&mut T) -> R) -> R {
    key.with(|cell| match cell.try_borrow_mut() {
        Ok(mut scratch) => f(&mut scratch),
        Err(_) => f(&mut T::default()),
    })
}

/// `buf` made exactly `len` long, and filled with the default value when
/// its length changes. So it holds what a buffer made for this length and
/// already used for earlier rows holds, which is what `for_each_init`'s
/// buffers held after their first row: every loop here writes what it
/// reads, whatever a row before it left.
pub(crate) fn fit<T: Clone + Default>(buf: &mut Vec<T>, len: usize) -> &mut [T] {
    if buf.len() != len {
        buf.clear();
        buf.resize(len, T::default());
    }
    buf
}

#[cfg(test)]
mod tests {
    use super::*;

    thread_local! {
        static BUF: RefCell<Vec<u16>> = RefCell::default();
    }

    #[test]
    fn a_buffer_is_kept_at_its_length_and_cleared_when_that_changes() {
        let addr = with(&BUF, |b| {
            let s = fit(b, 8);
            s[3] = 7;
            s.as_ptr() as usize
        });
        // The same length: the same memory, with what the last row left.
        with(&BUF, |b| {
            let s = fit(b, 8);
            assert_eq!((s.as_ptr() as usize, s[3]), (addr, 7));
        });
        // Another length: all defaults, exactly that long.
        with(&BUF, |b| assert_eq!(fit(b, 5), &[0; 5]));
        with(&BUF, |b| assert_eq!(fit(b, 9), &[0; 9]));
    }

    #[test]
    fn a_nested_use_gets_a_fresh_buffer() {
        with(&BUF, |outer| {
            fit(outer, 4).fill(1);
            with(&BUF, |inner| assert!(inner.is_empty()));
            assert_eq!(outer.as_slice(), &[1; 4]);
        });
    }
}
