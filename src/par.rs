//! Parallel work shared by the calling thread and rayon's pool.
//!
//! A rayon parallel iterator called from a thread outside the pool (Python's) parks that
//! thread and waits until a pool thread wakes; on a small VM the wake-up costs tens to
//! hundreds of microseconds, as much as a whole estimate of a few MB. Here the caller starts
//! on the tasks at once and every pool thread joins when it wakes, so parallel is never
//! much slower than serial. Every pool thread is asked, not `threads - 1`: a single woken
//! helper is often placed on the caller's core and the two share it for milliseconds
//! (measured on this 2-core VM: 160 MB summed in 11 ms or, one call in two, 18 ms); with
//! one thread more than cores, both cores stay busy wherever the threads land (11-12 ms).

use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `work(task, out_chunk)` for every `chunk_len`-long chunk of `out` (task = chunk
/// index), on the calling thread and on up to `rayon::current_num_threads()` pool threads,
/// each taking the next task from a shared counter.
pub fn for_each_chunk<T, F>(out: &mut [T], chunk_len: usize, work: F)
where
    T: Send,
    F: Fn(usize, &mut [T]) + Sync,
{
    let chunk_len = chunk_len.max(1);
    let chunks: Vec<std::sync::Mutex<&mut [T]>> = out
        .chunks_mut(chunk_len)
        .map(std::sync::Mutex::new)
        .collect();
    let next = AtomicUsize::new(0);
    let drain = || loop {
        let task = next.fetch_add(1, Ordering::Relaxed);
        let Some(chunk) = chunks.get(task) else { break };
        // each task index is taken once, so the lock is never contended
        let mut guard = chunk
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        work(task, &mut guard);
    };
    let helpers = rayon::current_num_threads().min(chunks.len().saturating_sub(1));
    rayon::in_place_scope(|scope| {
        for _ in 0..helpers {
            scope.spawn(|_| drain());
        }
        drain();
    });
}

/// `f(i)` for every `i < count`, in parallel as `for_each_chunk` (the calling thread
/// included), the results in order of `i`.
pub fn map<R, F>(count: usize, f: F) -> Vec<R>
where
    R: Send,
    F: Fn(usize) -> R + Sync,
{
    let mut out: Vec<Option<R>> = (0..count).map(|_| None).collect();
    for_each_chunk(&mut out, 1, |i, slot| slot[0] = Some(f(i)));
    // every slot was written (a panic in `f` would have reached the caller)
    out.into_iter().flatten().collect()
}

/// `(a(), b())`, in parallel as `for_each_chunk` (the calling thread starts on `a` at once,
/// and takes `b` too when no pool thread has by then): `rayon::join` called from outside
/// the pool parks the caller until a pool thread wakes.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    fn take<F>(m: &std::sync::Mutex<Option<F>>) -> Option<F> {
        m.lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .take()
    }
    let (a, b) = (
        std::sync::Mutex::new(Some(a)),
        std::sync::Mutex::new(Some(b)),
    );
    let mut out: [(Option<RA>, Option<RB>); 2] = [(None, None), (None, None)];
    for_each_chunk(&mut out, 1, |task, slot| {
        if task == 0 {
            slot[0].0 = take(&a).map(|f| f());
        } else {
            slot[0].1 = take(&b).map(|f| f());
        }
    });
    let [(ra, _), (_, rb)] = out;
    // each task ran once (a panic in either would have reached the caller)
    match (ra, rb) {
        (Some(ra), Some(rb)) => (ra, rb),
        _ => unreachable!("for_each_chunk runs every task"),
    }
}

/// `f()` on a pool of one thread: the tests' check that results do not depend on the
/// thread count.
#[cfg(test)]
pub(crate) fn on_one_thread<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap_or_else(|e| panic!("a one-thread pool: {e}"))
        .install(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chunk_once() {
        for (len, chunk) in [
            (0usize, 3usize),
            (1, 1),
            (10, 3),
            (1000, 7),
            (64, 64),
            (5, 100),
        ] {
            let mut out = vec![0usize; len];
            for_each_chunk(&mut out, chunk, |task, c| {
                for (k, v) in c.iter_mut().enumerate() {
                    *v += task * chunk + k + 1;
                }
            });
            assert_eq!(out, (1..=len).collect::<Vec<_>>());
        }
        // both sides of a join, each once, on any number of threads
        for threads in [1usize, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap_or_else(|e| panic!("a pool: {e}"));
            let (a, b) = pool.install(|| join(|| (0..1000u64).sum::<u64>(), || vec![threads; 3]));
            assert_eq!((a, b), (499_500, vec![threads; 3]));
            assert_eq!(join(|| 1, || "two"), (1, "two"));
        }
        for count in [0usize, 1, 2, 100] {
            let squares = map(count, |i| i * i);
            assert_eq!(squares, (0..count).map(|i| i * i).collect::<Vec<_>>());
        }
    }
}
