//! `AsyncBatchEnv`: EnvPool-style asynchronous stepping. `send(actions, env_ids)` hands some
//! envs their actions and returns at once; `recv()` blocks until `batch_size` envs have
//! finished and returns their results, identified by env id, in the order they finished. With
//! `batch_size < num_envs` the learner computes the next actions of one group while worker
//! threads step the others (EnvPool's async mode, Weng et al. 2022, §3).
//!
//! * Each env is the [`Env`] the synchronous [`BatchEnv`] builds from the same configuration,
//!   stepped by the same per-env function (`batch::step_row`: action, autoreset, output rows),
//!   on its own random stream: its results depend only on its seed and its own action
//!   sequence, never on the arrival order, the thread count or which other envs were sent
//!   (`tests/async_batch.rs` checks the bits against `BatchEnv`).
//! * Protocol (checked; a refused call changes nothing): [`AsyncBatchEnv::async_reset`] resets
//!   every env (none may be in flight) and puts all of them in flight; [`AsyncBatchEnv::recv`]
//!   needs at least `batch_size` envs in flight; [`AsyncBatchEnv::send`] takes env ids that
//!   exist, appear once, and are not in flight (their last result was received).
//! * Threads: `threads` workers (at least one: even `threads == 1` steps off the calling
//!   thread, so the caller overlaps its own work). Workers take jobs from one bounded queue;
//!   a finished env's id goes into a bounded completion queue. Both are `std::sync::mpsc`
//!   `sync_channel`s sized at construction (N jobs can be queued at most, since an env is in
//!   flight at most once), so a step allocates nothing of aifm's; the std channels' waiter
//!   lists may now and then grow when several threads block at once (0-3 allocations in 36
//!   send/recv rounds under load, `tests/no_alloc.rs`).
//! * Each env's state and its one-row output live behind its own mutex; a worker holds it
//!   only while stepping that env, `recv` only while copying its row, so there is no
//!   contention between envs.

use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

use crate::rl::batch::{
    step_row, step_rows, AutoresetMode, BatchBuffers, BatchEnv, BatchOut, Slot,
};
use crate::rl::env::{EnvConfig, EnvError, ResetOptions, ACTION_DIM};
use crate::rl::task::{MAX_METRICS, MAX_TERMS};

/// A refused call or a failed step of an [`AsyncBatchEnv`].
#[derive(Debug, thiserror::Error)]
pub enum AsyncError {
    /// An env's own error (configuration, action, reset needed, buffer size).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// An env id that is not in `0..num_envs`.
    #[error("env_id {id} is not an env of this batch (0..{n})")]
    UnknownId {
        /// The id given.
        id: usize,
        /// Number of envs.
        n: usize,
    },
    /// The same env id twice in one `send`.
    #[error("env_id {0} appears more than once in one send()")]
    DuplicateId(usize),
    /// Env `env_id`'s job failed on its worker (a reset's error, or a panic while stepping,
    /// reported as [`EnvError::NeedsReset`]; `send` refuses the actions a step could refuse):
    /// returned by `recv` after the whole batch is collected; the other rows are valid, that
    /// env's row is zero and the env is idle again.
    #[error("env {env_id}: {source}")]
    Step {
        /// The env whose step failed.
        env_id: usize,
        /// Its error.
        source: EnvError,
    },
    /// The protocol was not followed: `send` to an env whose last result `recv` has not
    /// returned yet, `async_reset` with envs in flight, or `recv` with fewer than `batch_size`
    /// envs in flight (it would wait forever).
    #[error("{0}")]
    Order(String),
}

/// What a worker does next.
#[derive(Debug, Clone, Copy)]
enum Job {
    /// Step env `id` with the action stored in its cell.
    Step(usize),
    /// Reset env `id` with this seed (None: continue its stream).
    Reset(usize, Option<u64>),
    /// Leave the loop (the batch is being dropped).
    Stop,
}

/// One env, its next action and its one-row output.
struct Cell {
    slot: Slot,
    action: [f32; ACTION_DIM],
    out: BatchBuffers,
    /// The error of the last job, if it failed (the row is then unspecified).
    err: Option<EnvError>,
}

/// Where an env is in the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Its last result was received (or it was never reset); `send` may take it.
    Idle,
    /// Sent (or reset), its result not yet received.
    InFlight,
}

/// N environments stepped asynchronously by worker threads (see the module docs).
pub struct AsyncBatchEnv {
    cells: Arc<Vec<Mutex<Cell>>>,
    jobs: SyncSender<Job>,
    /// Completed env ids (behind a lock only to make the batch `Sync`; `recv` is `&mut`).
    done: Mutex<Receiver<usize>>,
    workers: Vec<JoinHandle<()>>,
    phase: Vec<Phase>,
    in_flight: usize,
    batch_size: usize,
    obs_dim: usize,
    mode: AutoresetMode,
    initialized: bool,
    /// Scratch for `send`'s duplicate check (one flag per env; allocated once).
    seen: Vec<bool>,
}

impl std::fmt::Debug for AsyncBatchEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AsyncBatchEnv")
            .field("n", &self.cells.len())
            .field("batch_size", &self.batch_size)
            .field("threads", &self.workers.len())
            .field("mode", &self.mode)
            .field("in_flight", &self.in_flight)
            .finish()
    }
}

/// Lock a cell; a poisoned lock (a worker panicked while stepping) still holds a valid row,
/// whose error the worker recorded.
fn lock(c: &Mutex<Cell>) -> MutexGuard<'_, Cell> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

/// Run one job on its cell.
fn run(cell: &mut Cell, job: Job, mode: AutoresetMode, d: usize) {
    let Cell { slot, action, out, err } = cell;
    *err = None;
    out.metrics.fill(0.0);
    let res = match job {
        Job::Step(_) => {
            let o = out.out();
            let a: &[f32] = &action[..];
            let opts = ResetOptions::default();
            let mut rows =
                step_rows!(std::slice::from_mut(slot), a, o, d, iter_mut, chunks, chunks_mut);
            match rows.next() {
                Some(row) => step_row(mode, &opts, row),
                None => Ok(()),
            }
        }
        Job::Reset(_, seed) => {
            out.rewards[0] = 0.0;
            for f in out.flags.iter_mut() {
                f[0] = false;
            }
            out.terms.fill(0.0);
            let r = slot.env.reset(seed, &ResetOptions::default(), &mut out.obs);
            if r.is_ok() {
                slot.pending_reset = false;
            }
            r
        }
        Job::Stop => Ok(()),
    };
    *err = res.err();
}

fn worker(
    cells: Arc<Vec<Mutex<Cell>>>,
    jobs: Arc<Mutex<Receiver<Job>>>,
    done: SyncSender<usize>,
    mode: AutoresetMode,
    d: usize,
) {
    loop {
        // one worker waits in recv while holding the queue's lock, the others on the lock
        let job = match jobs.lock().unwrap_or_else(|p| p.into_inner()).recv() {
            Ok(j) => j,
            Err(_) => return,
        };
        let id = match job {
            Job::Step(i) | Job::Reset(i, _) => i,
            Job::Stop => return,
        };
        {
            let mut c = lock(&cells[id]);
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                run(&mut c, job, mode, d)
            }));
            if r.is_err() {
                c.err = Some(EnvError::NeedsReset("the env panicked while stepping"));
            }
        }
        if done.send(id).is_err() {
            return;
        }
    }
}

impl AsyncBatchEnv {
    /// One env per configuration (all of the same task, built as [`BatchEnv::new`] builds
    /// them), `threads` worker threads (0 = [`crate::rl::batch::auto_threads`]), `recv`
    /// returning `batch_size` envs (1..=N).
    pub fn new(
        configs: Vec<EnvConfig>,
        threads: usize,
        mode: AutoresetMode,
        batch_size: usize,
    ) -> Result<Self, AsyncError> {
        let n = configs.len();
        if batch_size == 0 || batch_size > n.max(1) {
            return Err(EnvError::Config(crate::error::ConfigError::Invalid {
                field: "batch_size".into(),
                message: format!("batch_size = {batch_size} must be in 1..={}", n.max(1)),
            })
            .into());
        }
        let batch = BatchEnv::new(configs, threads, mode)?;
        let threads = batch.threads();
        let obs_dim = batch.obs_dim();
        let cells: Vec<Mutex<Cell>> = batch
            .into_slots()
            .into_iter()
            .map(|slot| {
                Mutex::new(Cell {
                    slot,
                    action: [0.0; ACTION_DIM],
                    out: BatchBuffers::new(1, obs_dim),
                    err: None,
                })
            })
            .collect();
        let cells = Arc::new(cells);
        // at most N envs are in flight, plus one Stop per worker at drop
        let (jobs, job_rx) = sync_channel::<Job>(n + threads);
        let (done_tx, done) = sync_channel::<usize>(n);
        let job_rx = Arc::new(Mutex::new(job_rx));
        let mut workers = Vec::with_capacity(threads);
        for i in 0..threads {
            let (c, j, t) = (Arc::clone(&cells), Arc::clone(&job_rx), done_tx.clone());
            let h = std::thread::Builder::new()
                .name(format!("aifm-async-{i}"))
                .spawn(move || worker(c, j, t, mode, obs_dim))
                .map_err(|e| {
                    EnvError::Config(crate::error::ConfigError::Invalid {
                        field: "num_threads".into(),
                        message: e.to_string(),
                    })
                })?;
            workers.push(h);
        }
        Ok(Self {
            cells,
            jobs,
            done: Mutex::new(done),
            workers,
            phase: vec![Phase::Idle; n],
            in_flight: 0,
            batch_size,
            obs_dim,
            mode,
            initialized: false,
            seen: vec![false; n],
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Always false (a batch has at least one env).
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Envs per `recv`.
    pub fn batch_size(&self) -> usize {
        self.batch_size
    }

    /// Observation length of each env.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.workers.len()
    }

    /// Autoreset mode.
    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    /// Envs sent (or reset) whose results have not been received.
    pub fn in_flight(&self) -> usize {
        self.in_flight
    }

    /// Run `f` on env `i` (e.g. to read its snapshot). Blocks while a worker steps it.
    pub fn with_env<R>(&self, i: usize, f: impl FnOnce(&crate::rl::env::Env) -> R) -> R {
        f(&lock(&self.cells[i]).slot.env)
    }

    /// Reset every env (`seeds[i]` for env i; None continues its stream) and put all of them
    /// in flight: the next `recv`s return their reset observations (reward 0, no flags).
    /// Refused while any env is in flight.
    pub fn async_reset(&mut self, seeds: &[Option<u64>]) -> Result<(), AsyncError> {
        let n = self.len();
        if seeds.len() != n {
            return Err(EnvError::Action(format!(
                "seeds has {} entries, expected {n}",
                seeds.len()
            ))
            .into());
        }
        if self.in_flight > 0 {
            return Err(AsyncError::Order(format!(
                "async_reset() with {} envs in flight: recv() their results first",
                self.in_flight
            )));
        }
        for (i, s) in seeds.iter().enumerate() {
            self.enqueue(Job::Reset(i, *s));
        }
        self.initialized = true;
        Ok(())
    }

    /// Hand env `env_ids[k]` the action `actions[2k..2k+2]` and return at once. Checked
    /// before any env moves: ids in range, each once, none in flight, actions finite, and (with
    /// autoreset disabled) no env waiting for a reset.
    pub fn send(&mut self, actions: &[f32], env_ids: &[usize]) -> Result<(), AsyncError> {
        let n = self.len();
        if !self.initialized {
            return Err(EnvError::NeedsReset("async_reset() the batch before send()").into());
        }
        if actions.len() != env_ids.len() * ACTION_DIM {
            return Err(EnvError::Action(format!(
                "actions have {} values, expected {} env ids × {ACTION_DIM} = {}",
                actions.len(),
                env_ids.len(),
                env_ids.len() * ACTION_DIM
            ))
            .into());
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::Action(format!(
                "action of env_id {} (entry {}) = {} is not finite",
                env_ids[k / ACTION_DIM],
                k % ACTION_DIM,
                actions[k]
            ))
            .into());
        }
        let checked = self.check_ids(env_ids);
        for &i in env_ids {
            if i < n {
                self.seen[i] = false;
            }
        }
        checked?;
        if self.mode == AutoresetMode::Disabled {
            for &i in env_ids {
                if lock(&self.cells[i]).slot.pending_reset {
                    return Err(EnvError::NeedsReset(
                        "an env of the send() has ended its episode and autoreset is disabled",
                    )
                    .into());
                }
            }
        }
        for (&i, a) in env_ids.iter().zip(actions.chunks_exact(ACTION_DIM)) {
            lock(&self.cells[i]).action.copy_from_slice(a);
            self.enqueue(Job::Step(i));
        }
        Ok(())
    }

    /// Ids in range, unique, idle; marks them in `seen` (the caller clears it).
    fn check_ids(&mut self, env_ids: &[usize]) -> Result<(), AsyncError> {
        let n = self.len();
        for &i in env_ids {
            if i >= n {
                return Err(AsyncError::UnknownId { id: i, n });
            }
            if self.seen[i] {
                return Err(AsyncError::DuplicateId(i));
            }
            self.seen[i] = true;
            if self.phase[i] == Phase::InFlight {
                return Err(AsyncError::Order(format!(
                    "send() to env_id {i}, whose last result recv() has not returned yet"
                )));
            }
        }
        Ok(())
    }

    fn enqueue(&mut self, job: Job) {
        if let Job::Step(i) | Job::Reset(i, _) = job {
            self.phase[i] = Phase::InFlight;
            self.in_flight += 1;
        }
        // the queue holds N + threads jobs and at most N are ever queued: never blocks; the
        // workers only leave when dropped, so the receiver lives as long as `self`
        let _ = self.jobs.send(job);
    }

    /// Wait for the next `batch_size` envs to finish and write their results into rows
    /// `0..batch_size` of `out` (sized for `batch_size` envs, as [`BatchEnv::step`]'s for N),
    /// their ids into `env_ids`. `final_obs` and `metrics` rows hold data only where `done`
    /// (zero elsewhere). Refused when fewer than `batch_size` envs are in flight. If an env's
    /// step failed, the first such error is returned as [`AsyncError::Step`] after the batch is
    /// collected: `env_ids` and the other rows are valid, the failed env's row is zero and it
    /// is idle again.
    pub fn recv(
        &mut self,
        env_ids: &mut [usize],
        out: &mut BatchOut<'_>,
    ) -> Result<(), AsyncError> {
        let (b, d) = (self.batch_size, self.obs_dim);
        if env_ids.len() != b {
            return Err(EnvError::Buffer { got: env_ids.len(), expected: b }.into());
        }
        let lens = [
            (out.obs.len(), b * d),
            (out.final_obs.len(), b * d),
            (out.rewards.len(), b),
            (out.terminated.len(), b),
            (out.truncated.len(), b),
            (out.diverged.len(), b),
            (out.done.len(), b),
            (out.is_success.len(), b),
            (out.was_reset.len(), b),
            (out.terms.len(), b * MAX_TERMS),
            (out.metrics.len(), b * MAX_METRICS),
        ];
        if let Some(&(got, expected)) = lens.iter().find(|(g, e)| g != e) {
            return Err(EnvError::Buffer { got, expected }.into());
        }
        if self.in_flight < b {
            return Err(AsyncError::Order(format!(
                "recv() waits for batch_size = {b} envs but only {} are in flight: send() more first",
                self.in_flight
            )));
        }
        let mut first_err = None;
        let done = self.done.lock().unwrap_or_else(|p| p.into_inner());
        for k in 0..b {
            // workers hold the completion sender as long as `self` lives
            let Ok(i) = done.recv() else {
                return Err(AsyncError::Order("the worker threads have stopped".into()));
            };
            self.phase[i] = Phase::Idle;
            self.in_flight -= 1;
            env_ids[k] = i;
            let mut c = lock(&self.cells[i]);
            if let Some(source) = c.err.take() {
                // its row is not a result: the step wrote nothing
                out.clear_row(k, d);
                first_err.get_or_insert(AsyncError::Step { env_id: i, source });
                continue;
            }
            let src = &c.out;
            let ended = src.flags[3][0];
            out.obs[k * d..(k + 1) * d].copy_from_slice(&src.obs);
            out.rewards[k] = src.rewards[0];
            out.terms[k * MAX_TERMS..(k + 1) * MAX_TERMS].copy_from_slice(&src.terms);
            let fo = &mut out.final_obs[k * d..(k + 1) * d];
            let me = &mut out.metrics[k * MAX_METRICS..(k + 1) * MAX_METRICS];
            if ended {
                fo.copy_from_slice(&src.final_obs);
                me.copy_from_slice(&src.metrics);
            } else {
                fo.fill(0.0);
                me.fill(0.0);
            }
            let [tm, tr, dv, dn, su, wr] = &src.flags;
            out.terminated[k] = tm[0];
            out.truncated[k] = tr[0];
            out.diverged[k] = dv[0];
            out.done[k] = dn[0];
            out.is_success[k] = su[0];
            out.was_reset[k] = wr[0];
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

impl Drop for AsyncBatchEnv {
    fn drop(&mut self) {
        for _ in 0..self.workers.len() {
            let _ = self.jobs.send(Job::Stop);
        }
        for h in self.workers.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::task::TaskKind;

    #[test]
    fn a_failed_step_names_its_env_and_keeps_the_other_rows() {
        // envs 0..3 reset, then env 1 replaced by a fresh env that was never reset: its
        // worker's step fails (the API refuses such a send, so the failure is made here)
        let cfg = EnvConfig::for_task(TaskKind::Tethered);
        let mut a =
            AsyncBatchEnv::new(vec![cfg.clone(); 3], 1, AutoresetMode::NextStep, 3).expect("batch");
        let d = a.obs_dim();
        let mut buf = BatchBuffers::new(3, d);
        let mut ids = vec![0; 3];
        a.async_reset(&[Some(1), Some(2), Some(3)]).unwrap();
        a.recv(&mut ids, &mut buf.out()).unwrap();
        lock(&a.cells[1]).slot.env = crate::rl::env::Env::new(cfg).unwrap();
        a.send(&[0.1, 0.2, 0.1, 0.2, 0.1, 0.2], &[0, 1, 2]).unwrap();
        match a.recv(&mut ids, &mut buf.out()) {
            Err(AsyncError::Step { env_id: 1, source: EnvError::NeedsReset(_) }) => {}
            other => panic!("expected env 1's step error, got {other:?}"),
        }
        let mut got = ids.clone();
        got.sort_unstable();
        assert_eq!(got, vec![0, 1, 2], "every env of the batch comes back");
        for (k, &i) in ids.iter().enumerate() {
            let row = &buf.obs[k * d..(k + 1) * d];
            if i == 1 {
                assert!(row.iter().all(|x| *x == 0.0) && buf.rewards[k] == 0.0);
            } else {
                assert!(row.iter().any(|x| *x != 0.0) && buf.rewards[k] != 0.0, "env {i}");
            }
        }
        // nothing is left in flight: the next send of the two good envs works
        assert_eq!(a.in_flight, 0);
        a.send(&[0.0, 0.0, 0.0, 0.0], &[0, 2]).unwrap();
    }
}
