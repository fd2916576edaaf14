//! Speculation: while the expert watches a demonstration, compute the learner after each possible
//! verdict on it, so that the verdict only installs a result that is already there.
//!
//! The work runs on one [`Speculator`] per server: a fixed pool of worker threads fed by a queue.
//! The pool bounds the CPU and the memory that speculation may take, whatever the number of
//! sessions. A job that has not started when its result stops being wanted (the verdict came and
//! took another branch, the session was undone, rebuilt, evicted or deleted) is cancelled and
//! never runs; one that has started finishes on its worker (a posterior update cannot be
//! interrupted half-way) and its result is dropped. When the verdict arrives before its job
//! started, the request computes it itself rather than wait in the queue.
//!
//! Speculation never changes what the session shows: [`ibps::Learner::tell`] and
//! [`ibps::Learner::ask`] are pure functions of the learner and the seed, so a speculated
//! result is exactly the result computed after the verdict.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use ibps::posterior::UpdateReport;
use ibps::{Learner, Verdict};

use crate::error::{AppError, AppResult};
use ibps::World;

use crate::render::{Next, render_next};

/// The learner after one verdict, and what it shows next.
#[derive(Debug)]
pub struct Ready {
    /// The learner told the verdict.
    pub learner: Learner,
    /// The demonstration it asks for next.
    pub next: Next,
    /// Time the posterior update took, ms.
    pub update_ms: f64,
    /// What the update did.
    pub report: Option<UpdateReport>,
}

/// Computes [`Ready`] for `verdict` on the features `u`.
pub fn compute(
    mut learner: Learner,
    u: &[f64],
    verdict: Verdict,
    seed: u64,
    world: &World,
) -> AppResult<Ready> {
    let clock = Instant::now();
    let report = learner.tell(u, Some(verdict))?;
    let update_ms = clock.elapsed().as_secs_f64() * 1e3;
    let next = render_next(&learner, seed, world)?;
    Ok(Ready {
        learner,
        next,
        update_ms,
        report,
    })
}

#[derive(Debug)]
enum JobState {
    /// Waiting in the queue, with what it needs.
    Queued(Box<Work>),
    /// A worker computes it.
    Running,
    /// Computed.
    Done(Box<AppResult<Ready>>),
    /// No longer wanted: skipped, or its result dropped.
    Cancelled,
}

#[derive(Debug)]
struct Work {
    learner: Learner,
    features: Arc<Vec<f64>>,
    verdict: Verdict,
    seed: u64,
    world: Arc<World>,
}

#[derive(Debug)]
struct Job {
    state: Mutex<JobState>,
    done: Condvar,
}

impl Job {
    fn cancel(&self) {
        if let Ok(mut s) = self.state.lock()
            && !matches!(*s, JobState::Running)
        {
            *s = JobState::Cancelled;
        }
    }
}

#[derive(Debug, Default)]
struct Queue {
    jobs: VecDeque<Arc<Job>>,
    closed: bool,
}

#[derive(Debug)]
struct Shared {
    queue: Mutex<Queue>,
    ready: Condvar,
}

/// The server's pool of speculation workers. Cheap to clone; the workers stop when the last clone
/// is dropped.
#[derive(Debug, Clone)]
pub struct Speculator {
    shared: Arc<Shared>,
    _workers: Arc<Workers>,
}

#[derive(Debug)]
struct Workers {
    shared: Arc<Shared>,
    threads: usize,
}

impl Drop for Workers {
    fn drop(&mut self) {
        if let Ok(mut q) = self.shared.queue.lock() {
            q.closed = true;
            for job in q.jobs.drain(..) {
                job.cancel();
            }
        }
        self.shared.ready.notify_all();
    }
}

fn worker(shared: &Shared) {
    loop {
        let job = {
            let Ok(mut q) = shared.queue.lock() else {
                return;
            };
            loop {
                if q.closed {
                    return;
                }
                if let Some(job) = q.jobs.pop_front() {
                    break job;
                }
                q = match shared.ready.wait(q) {
                    Ok(q) => q,
                    Err(_) => return,
                };
            }
        };
        let work = {
            let Ok(mut s) = job.state.lock() else {
                continue;
            };
            match std::mem::replace(&mut *s, JobState::Running) {
                JobState::Queued(work) => work,
                other => {
                    *s = other;
                    continue;
                }
            }
        };
        let Work {
            learner,
            features,
            verdict,
            seed,
            world,
        } = *work;
        let result = compute(learner, &features, verdict, seed, &world);
        if let Ok(mut s) = job.state.lock() {
            *s = JobState::Done(Box::new(result));
        }
        job.done.notify_all();
    }
}

impl Speculator {
    /// A pool of `threads` workers (at least one).
    ///
    /// # Errors
    /// [`AppError::Internal`] if a thread cannot be started.
    pub fn new(threads: usize) -> AppResult<Self> {
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue::default()),
            ready: Condvar::new(),
        });
        let threads = threads.max(1);
        for i in 0..threads {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name(format!("ibps-speculate-{i}"))
                .spawn(move || worker(&shared))
                .map_err(|e| AppError::Internal(format!("cannot start a worker thread: {e}")))?;
        }
        Ok(Speculator {
            _workers: Arc::new(Workers {
                shared: Arc::clone(&shared),
                threads,
            }),
            shared,
        })
    }

    /// The number of worker threads.
    pub fn threads(&self) -> usize {
        self._workers.threads
    }

    /// Jobs waiting for a worker.
    pub fn queued(&self) -> usize {
        self.shared.queue.lock().map_or(0, |q| q.jobs.len())
    }

    /// Queues the learner after each verdict (better, worse, can't tell) on `features`.
    pub fn start(
        &self,
        step: usize,
        learner: &Learner,
        features: Vec<f64>,
        seed: u64,
        world: &Arc<World>,
    ) -> Speculation {
        let features = Arc::new(features);
        let jobs: Vec<(Verdict, Arc<Job>)> = [Verdict::Better, Verdict::Worse, Verdict::CantTell]
            .into_iter()
            .map(|verdict| {
                let work = Work {
                    learner: learner.clone(),
                    features: Arc::clone(&features),
                    verdict,
                    seed,
                    world: Arc::clone(world),
                };
                let job = Arc::new(Job {
                    state: Mutex::new(JobState::Queued(Box::new(work))),
                    done: Condvar::new(),
                });
                (verdict, job)
            })
            .collect();
        if let Ok(mut q) = self.shared.queue.lock() {
            q.jobs.extend(jobs.iter().map(|(_, j)| Arc::clone(j)));
        }
        self.shared.ready.notify_all();
        Speculation {
            step,
            features,
            jobs,
        }
    }
}

/// The speculated results of one step; dropping it cancels what has not started.
#[derive(Debug)]
pub struct Speculation {
    step: usize,
    features: Arc<Vec<f64>>,
    jobs: Vec<(Verdict, Arc<Job>)>,
}

/// What became of the speculated result a verdict asked for.
#[derive(Debug)]
pub enum Outcome {
    /// The result, computed in the background.
    Ready(Box<Ready>),
    /// No result to use: another step or demonstration, not started yet, or it failed.
    Missing,
}

impl Speculation {
    /// The step it speculates on.
    pub fn step(&self) -> usize {
        self.step
    }

    /// The result for `verdict` on `features` at `step`, waiting for it if a worker is computing
    /// it; [`Outcome::Missing`] if it is for something else or has not started (it is cancelled,
    /// the caller computes it itself).
    pub fn take(self, step: usize, features: &[f64], verdict: Verdict) -> Outcome {
        if self.step != step || self.features.as_slice() != features {
            return Outcome::Missing;
        }
        let Some((_, job)) = self.jobs.iter().find(|(v, _)| *v == verdict) else {
            return Outcome::Missing;
        };
        let Ok(mut s) = job.state.lock() else {
            return Outcome::Missing;
        };
        loop {
            match std::mem::replace(&mut *s, JobState::Cancelled) {
                JobState::Running => {
                    *s = JobState::Running;
                    s = match job.done.wait(s) {
                        Ok(s) => s,
                        Err(_) => return Outcome::Missing,
                    };
                }
                JobState::Done(result) => {
                    return match *result {
                        Ok(ready) => Outcome::Ready(Box::new(ready)),
                        Err(_) => Outcome::Missing,
                    };
                }
                JobState::Queued(_) | JobState::Cancelled => return Outcome::Missing,
            }
        }
    }
}

impl Drop for Speculation {
    fn drop(&mut self) {
        for (_, job) in &self.jobs {
            job.cancel();
        }
    }
}
