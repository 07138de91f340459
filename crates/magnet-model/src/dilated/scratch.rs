//! Reused f32 buffers for the backward's per-chunk work (the partial weight gradients, the
//! masked output gradient, the transposed input): a buffer given back here is taken again by
//! the next call, so its pages stay mapped. Freshly allocated, each of them would cost a page
//! fault per 4 KiB on its first writes, and glibc returns blocks of megabytes to the kernel
//! when they are freed (about a tenth of a MagNetXL backward on one thread went to the
//! kernel's page-fault and unmap paths; results.md §4c).
//!
//! A mutex-guarded free list: a handful of takes per layer and step, so contention is nil.

use std::sync::Mutex;

/// Buffers kept at most (more are freed): enough for every chunk of the largest layer.
const KEEP: usize = 48;

static FREE: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());

/// A buffer of `len` zeros, reusing a freed one when one is large enough.
pub(crate) fn zeroed(len: usize) -> Vec<f32> {
    let mut v = reused(len);
    v.fill(0.0);
    v
}

/// A buffer of `len` floats whose values are unspecified (a freed buffer's old values, or
/// zeros): for a caller that writes every element before it reads it, which saves the
/// pass over memory that [`zeroed`] makes.
pub(crate) fn reused(len: usize) -> Vec<f32> {
    let reused = FREE.lock().ok().and_then(|mut free| {
        // The smallest buffer that fits, so large ones stay for large requests.
        let best = free
            .iter()
            .enumerate()
            .filter(|(_, v)| v.capacity() >= len)
            .min_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i)?;
        Some(free.swap_remove(best))
    });
    match reused {
        Some(mut v) => {
            v.truncate(len);
            v.resize(len, 0.0);
            v
        }
        None => vec![0.0; len],
    }
}

/// Gives `v` back for a later [`zeroed`].
pub(crate) fn give(v: Vec<f32>) {
    if let Ok(mut free) = FREE.lock()
        && free.len() < KEEP
    {
        free.push(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_given_buffer_comes_back_zeroed_at_the_new_length() {
        let mut v = zeroed(1000);
        v.iter_mut().for_each(|x| *x = 7.0);
        give(v);
        // Other tests use the pool at the same time, so only the contract is checked.
        let w = zeroed(600);
        assert_eq!(w.len(), 600);
        assert!(w.iter().all(|&x| x == 0.0));
        give(w);
        // A reused buffer has the length asked for, whatever its old values.
        let mut r = reused(700);
        assert_eq!(r.len(), 700);
        r.iter_mut().for_each(|x| *x = 1.0);
        give(r);
        assert!(zeroed(700).iter().all(|&x| x == 0.0));
    }
}
