//! A small pool of worker threads: N jobs on W workers, each worker with its own state (its
//! copy of the body, say), the results in job order.
//!
//! The first error stops the rest: once a job (or a worker's state) fails, no worker takes
//! another job, and that error is the pool's. A stop request (Ctrl-C or SIGTERM, see
//! [`crate::interrupt`]) stops it the same way, at a job boundary, with [`Interrupted`]. Jobs
//! that already run finish.

use anyhow::{Result, anyhow};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The pool stopped before running every job because a stop was requested.
#[derive(Debug)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("interrupted (SIGINT or SIGTERM)")
    }
}

impl std::error::Error for Interrupted {}

/// Worker threads when a command's `--jobs` is not given: every core this process may use.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Workers and their stack.
#[derive(Clone, Copy, Debug)]
pub struct Pool {
    /// Worker threads (at least 1 runs; never more than there are jobs).
    pub workers: usize,
    /// Stack of each worker, bytes (`None`: the standard library's default, 2 MiB).
    pub stack_bytes: Option<usize>,
}

impl Pool {
    /// Runs `work` on every job, each worker with the state `state` makes for it once;
    /// returns the results in job order, or the first error ([`Interrupted`] when a stop was
    /// requested before every job ran).
    pub fn run<J, R, S>(
        &self,
        jobs: &[J],
        state: impl Fn() -> Result<S> + Sync,
        work: impl Fn(&mut S, &J) -> Result<R> + Sync,
    ) -> Result<Vec<R>>
    where
        J: Sync,
        R: Send,
    {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let next = AtomicUsize::new(0);
        let stop = AtomicBool::new(false);
        let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
        let fail = |e: anyhow::Error| {
            stop.store(true, Ordering::SeqCst);
            if let Ok(mut slot) = first_error.lock() {
                slot.get_or_insert(e);
            }
        };
        // Each worker's (job index, result) pairs.
        let worker = || -> Vec<(usize, R)> {
            let mut done = Vec::new();
            let mut s = match state() {
                Ok(s) => s,
                Err(e) => {
                    fail(e);
                    return done;
                }
            };
            while !stop.load(Ordering::SeqCst) && !crate::interrupt::requested() {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(job) = jobs.get(i) else { break };
                match work(&mut s, job) {
                    Ok(r) => done.push((i, r)),
                    Err(e) => fail(e),
                }
            }
            done
        };
        let mut slots: Vec<Option<R>> = (0..jobs.len()).map(|_| None).collect();
        std::thread::scope(|scope| {
            let mut handles = Vec::new();
            for _ in 0..self.workers.clamp(1, jobs.len()) {
                let mut builder = std::thread::Builder::new();
                if let Some(bytes) = self.stack_bytes {
                    builder = builder.stack_size(bytes);
                }
                match builder.spawn_scoped(scope, worker) {
                    Ok(h) => handles.push(h),
                    Err(e) => {
                        fail(anyhow!("cannot start a worker thread: {e}"));
                        break;
                    }
                }
            }
            for h in handles {
                match h.join() {
                    Ok(done) => {
                        for (i, r) in done {
                            slots[i] = Some(r);
                        }
                    }
                    Err(_) => fail(anyhow!("a worker thread panicked")),
                }
            }
        });
        if let Some(e) = first_error.into_inner().map_err(|_| anyhow!("a worker panicked"))? {
            return Err(e);
        }
        slots.into_iter().map(|r| r.ok_or_else(|| anyhow::Error::new(Interrupted))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_job_order_whatever_worker_ran_them() {
        let jobs: Vec<u64> = (0..200).collect();
        for workers in [1, 2, 7, 500] {
            let pool = Pool { workers, stack_bytes: None };
            let made = AtomicUsize::new(0);
            let r = pool
                .run(
                    &jobs,
                    || Ok(made.fetch_add(1, Ordering::SeqCst)),
                    |_, &j| {
                        // Uneven work, so that workers finish out of order.
                        std::thread::sleep(std::time::Duration::from_micros(j % 7 * 50));
                        Ok(j * j)
                    },
                )
                .unwrap();
            assert_eq!(r, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
            assert!(made.load(Ordering::SeqCst) <= workers.min(jobs.len()));
        }
        let none: Vec<u64> = Pool { workers: 2, stack_bytes: None }
            .run(&[] as &[u64], || Ok(()), |_, &j| Ok(j))
            .unwrap();
        assert!(none.is_empty());
    }

    #[test]
    fn the_first_error_stops_the_rest() {
        let jobs: Vec<u32> = (0..1000).collect();
        let work = |ran: &AtomicUsize, j: u32| {
            ran.fetch_add(1, Ordering::SeqCst);
            if j == 10 { Err(anyhow!("job {j} failed")) } else { Ok(j) }
        };
        // One worker takes jobs in order: exactly jobs 0 to 10 run.
        let ran = AtomicUsize::new(0);
        let one = Pool { workers: 1, stack_bytes: None };
        let e = one.run(&jobs, || Ok(()), |_, &j| work(&ran, j)).unwrap_err();
        assert_eq!(e.to_string(), "job 10 failed");
        assert_eq!(ran.load(Ordering::SeqCst), 11);
        // With two, how many jobs the other worker runs while job 10 fails depends on the
        // scheduler (all of them, if the failing worker is descheduled long enough), so only
        // the error is certain.
        let ran = AtomicUsize::new(0);
        let pool = Pool { workers: 2, stack_bytes: Some(1 << 20) };
        let e = pool.run(&jobs, || Ok(()), |_, &j| work(&ran, j)).unwrap_err();
        assert_eq!(e.to_string(), "job 10 failed");
        // A worker whose state cannot be made is an error too.
        let e = pool.run(&jobs, || -> Result<()> { Err(anyhow!("no body")) }, |_, &j| Ok(j));
        assert_eq!(e.unwrap_err().to_string(), "no body");
    }
}
