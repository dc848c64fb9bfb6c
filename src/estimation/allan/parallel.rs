//! The one place the engine may use threads: a fixed list of independent tasks run on up
//! to `threads` scoped threads (`std::thread::scope`), each thread taking the next task
//! from a shared counter. Every task's result depends only on the task, never on which
//! thread ran it or in what order, so results are bit-identical for any thread count.
//! `threads <= 1` runs the tasks in order on the caller's thread (no thread is spawned).

use std::sync::atomic::{AtomicUsize, Ordering};

/// Results of `f` over `tasks`, in task order.
pub(crate) fn run_tasks<T: Sync, R: Send>(
    tasks: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let threads = threads.min(tasks.len());
    if threads <= 1 {
        return tasks.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let worker = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(task) = tasks.get(i) else {
                return done;
            };
            done.push((i, f(task)));
        }
    };
    let mut slots: Vec<Option<R>> = std::iter::repeat_with(|| None).take(tasks.len()).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = (1..threads).map(|_| s.spawn(worker)).collect();
        let mut all = worker();
        for h in handles {
            // A panicking task re-raises its panic on the caller's thread.
            match h.join() {
                Ok(done) => all.extend(done),
                Err(p) => std::panic::resume_unwind(p),
            }
        }
        for (i, r) in all {
            slots[i] = Some(r);
        }
    });
    slots.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_in_task_order_for_any_thread_count() {
        let tasks: Vec<u64> = (0..100).collect();
        let want: Vec<u64> = tasks.iter().map(|t| t * t).collect();
        for threads in [0, 1, 2, 7] {
            assert_eq!(run_tasks(&tasks, threads, |t| t * t), want);
        }
    }
}
