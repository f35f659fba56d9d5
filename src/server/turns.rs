//! Taking turns on the cores, while one core is crowded.
//!
//! Each connection is served by one worker for its whole life (`connections.rs`), so a
//! connection waits as long as its worker takes to go round its connections. When another
//! process crowds one core — the load generator's two threads both on the same core, at
//! the start of most load-test runs — the worker there gets a little over half of it and
//! the other a whole one, and half the connections wait twice as long as the other half:
//! 9.8–10.2 ms against 5.3–5.5 ms, for half a second, until the kernel moved one of the
//! load generator's threads (`bench/README.md`, "The rest of the tail").
//!
//! So each busy worker measures the share of the wall time it gets to run (its CPU time
//! over [`WINDOW`]). When one gets at most [`CROWDED`] of its core while another gets at
//! least [`ALONE`] of its own, for two windows running, the workers take turns for
//! [`TURNS_FOR`]: each is pinned to one core, and every turn (the time of
//! [`TURN_REQUESTS`] requests) all move on to the next, so that the crowded core is
//! shared by all of them and every connection waits the mean.
//! Then they are unpinned and measure again. The first worker to see a new turn moves
//! them all at once (by thread id), so that two never share a core while one finishes a
//! long request. Moving costs: each move leaves the worker's cache behind (about 80 µs of
//! CPU per move, measured with turns taken all the time), so they move only while a core
//! is crowded. A worker that runs out of work (its runtime parks) stops the turns and is
//! unpinned, so that a wakeup at light load runs on whichever core is free.
//!
//! Measured (`bench/README.md`, "Taking turns while a core is crowded"), `bench/compare.sh`
//! against `--core-turns off` at 64 connections, two runs of 5 rounds per endpoint:
//!
//! | | p99 on / off | requests at or over the p99 while uneven, on / off |
//! |---|---|---|
//! | /collineation-path | 8.59 / 9.95 ms, 8.74 / 8.74 ms | 7 / 92 %, 5 / 70 % |
//! | /feature-trajectories | 38.22 / 39.92 ms, 33.89 / 33.30 ms | 3 / 83 %, 23 / 28 % |
//!
//! at as many requests a second within 1.3 %.
//!
//! Only when the process may use exactly as many cores as there are workers, at least
//! two: then each core has one worker at every moment. With more cores than workers (a
//! container's CPU quota on a larger machine) pinning would keep a worker off an idle
//! core, and the kernel's placement is left alone. Linux only.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long a share of the core is measured over, while no turns are taken.
pub const WINDOW: Duration = Duration::from_millis(5);
/// How long the workers stay on their cores while turns are taken: the time of
/// [`TURN_REQUESTS`] requests of the worker that starts them, within [`SHORTEST_TURN`]
/// and [`LONGEST_TURN`]. A move costs a cache, so a turn has to hold many requests; and
/// it has to be short against a connection's wait, which is a request's time for each
/// connection of the worker (32 at 64 connections here), so that each wait spans turns
/// on every core.
pub const TURN_REQUESTS: u32 = 16;
pub const SHORTEST_TURN: Duration = Duration::from_millis(3);
pub const LONGEST_TURN: Duration = Duration::from_millis(25);
/// How long turns are taken before the workers are unpinned and measure again.
pub const TURNS_FOR: Duration = Duration::from_millis(200);
/// At most this share of its core (per mille), a worker is on a crowded core...
pub const CROWDED: u32 = 700;
/// ...when another worker has at least this share of its own.
pub const ALONE: u32 = 900;

/// A share not measured (yet, or since the worker parked or the turns stopped).
const UNKNOWN: u32 = u32::MAX;

/// The workers' common state: the cores, the clock that says whose turn it is (one for
/// every worker, so that they move in step), and the turns being taken.
#[derive(Debug)]
pub struct Turns {
    cores: Vec<usize>,
    since: Instant,
    taking: AtomicBool,
    /// Counts the times turns were started: a worker unpins itself once after each.
    generation: AtomicU64,
    /// When the turns being taken started (nanoseconds after `since`).
    started_at: AtomicU64,
    /// Their length, in nanoseconds.
    turn_length: AtomicU64,
    /// The start of the last turn whose moves were made, plus one (nanoseconds after
    /// `since`; later for every turn, whichever turns they belong to).
    moved: AtomicU64,
    /// Per worker: its share of its core in its last window while no turns were taken.
    worker_share: Vec<AtomicU32>,
    /// Per worker: its thread id (0 until it has sat down).
    thread: Vec<AtomicI32>,
}

impl Turns {
    /// Turns on `cores`, for as many workers; `None` for fewer than two cores.
    pub fn on(cores: Vec<usize>) -> Option<Arc<Self>> {
        (cores.len() >= 2).then(|| {
            let n = cores.len();
            Arc::new(Self {
                worker_share: (0..n).map(|_| AtomicU32::new(UNKNOWN)).collect(),
                thread: (0..n).map(|_| AtomicI32::new(0)).collect(),
                cores,
                since: Instant::now(),
                taking: AtomicBool::new(false),
                generation: AtomicU64::new(0),
                started_at: AtomicU64::new(0),
                turn_length: AtomicU64::new(1),
                moved: AtomicU64::new(0),
            })
        })
    }

    /// Turns for `workers` workers on the cores this process may use, when they are as
    /// many as the workers.
    pub fn plan(workers: usize) -> Option<Arc<Self>> {
        let cores = affinity::allowed()?;
        if cores.len() != workers {
            return None;
        }
        Self::on(cores)
    }

    fn nanos(&self, now: Instant) -> u64 {
        u64::try_from(now.duration_since(self.since).as_nanos()).unwrap_or(u64::MAX)
    }

    /// The number of the turn at `now` (counted from the start of the turns), and when
    /// it began (nanoseconds after `since`).
    fn turn(&self, now: Instant) -> (u64, u64) {
        let started = self.started_at.load(Ordering::Acquire);
        let length = self.turn_length.load(Ordering::Acquire).max(1);
        let turn = self.nanos(now).saturating_sub(started) / length;
        (turn, started + turn * length)
    }

    /// The place in `cores` of `worker`'s core in `turn`: distinct for every worker in
    /// every turn, and the next one in the next turn.
    fn place(&self, worker: usize, turn: u64) -> usize {
        let n = self.cores.len();
        // `turn % n` is below `n`, so it fits in a usize.
        (worker + usize::try_from(turn % n as u64).unwrap_or(0)) % n
    }

    /// Whether `share` (this worker's) and the others' say a core is crowded.
    fn crowded(&self, worker: usize, share: u32) -> bool {
        let others = self
            .worker_share
            .iter()
            .enumerate()
            .filter(|&(w, _)| w != worker)
            .map(|(_, s)| s.load(Ordering::Relaxed))
            .filter(|&s| s != UNKNOWN);
        let (mut low, mut high) = (share, share);
        for s in others {
            low = low.min(s);
            high = high.max(s);
        }
        low <= CROWDED && high >= ALONE
    }

    fn start(&self, now: Instant, length: Duration) {
        let length = u64::try_from(length.as_nanos()).unwrap_or(u64::MAX).max(1);
        self.turn_length.store(length, Ordering::Release);
        self.started_at.store(self.nanos(now), Ordering::Release);
        self.generation.fetch_add(1, Ordering::AcqRel);
        self.taking.store(true, Ordering::Release);
    }

    fn stop(&self) {
        self.taking.store(false, Ordering::Release);
        self.worker_share
            .iter()
            .for_each(|s| s.store(UNKNOWN, Ordering::Relaxed));
    }

    /// Move every busy worker (its share known) that has sat down to its core in `turn`.
    fn move_all(&self, turn: u64) {
        for (w, thread) in self.thread.iter().enumerate() {
            let tid = thread.load(Ordering::Relaxed);
            if tid == 0 || self.worker_share[w].load(Ordering::Relaxed) == UNKNOWN {
                continue;
            }
            let core = self.cores[self.place(w, turn)];
            if let Err(e) = affinity::pin(tid, core) {
                tracing::debug!("cannot pin worker {w} to core {core}: {e}");
            }
        }
    }
}

/// A worker thread's place in the turns, and its measuring window.
struct Seat {
    turns: Arc<Turns>,
    worker: usize,
    /// The generation of turns after which this worker last unpinned itself.
    unpinned: u64,
    /// Its windows running in which a core was crowded.
    crowded: u32,
    /// Its requests since the window started.
    requests: u32,
    window_start: Instant,
    cpu_at_start: Duration,
}

impl Seat {
    fn new(turns: Arc<Turns>, worker: usize, now: Instant) -> Self {
        turns.thread[worker].store(affinity::thread_id(), Ordering::Relaxed);
        Self {
            unpinned: turns.generation.load(Ordering::Acquire),
            turns,
            worker,
            crowded: 0,
            requests: 0,
            window_start: now,
            cpu_at_start: affinity::thread_cpu_time(),
        }
    }

    /// This thread's share of the wall time since the window started, per mille, and a
    /// new window from `now`.
    fn measure(&mut self, now: Instant) -> u32 {
        let cpu = affinity::thread_cpu_time();
        let wall = now.duration_since(self.window_start).as_secs_f64();
        let ran = cpu.saturating_sub(self.cpu_at_start).as_secs_f64();
        self.window_start = now;
        self.cpu_at_start = cpu;
        self.requests = 0;
        if wall <= 0.0 {
            return UNKNOWN;
        }
        // At most 1,000: the share of one thread on one core.
        (1000.0 * (ran / wall)).min(1000.0) as u32
    }

    /// Unpin this thread if turns were started since it last did.
    fn unpin_after_turns(&mut self) {
        let generation = self.turns.generation.load(Ordering::Acquire);
        if generation == self.unpinned {
            return;
        }
        self.unpinned = generation;
        if let Err(e) = affinity::unpin(&self.turns.cores) {
            tracing::debug!("cannot unpin worker {}: {e}", self.worker);
        }
    }

    /// A new window from `now`, its requests counted from none.
    fn restart_window(&mut self, now: Instant) {
        self.window_start = now;
        self.cpu_at_start = affinity::thread_cpu_time();
        self.requests = 0;
    }

    /// Out of work at `now`: no more turns, unpinned, and a new window.
    fn stand_up(&mut self, now: Instant) {
        if self.turns.taking.load(Ordering::Acquire) {
            self.turns.stop();
        }
        self.turns.worker_share[self.worker].store(UNKNOWN, Ordering::Relaxed);
        self.unpin_after_turns();
        self.crowded = 0;
        self.restart_window(now);
    }
}

thread_local! {
    static SEAT: RefCell<Option<Seat>> = const { RefCell::new(None) };
}

/// This thread is `worker` of `turns` (called once, on the worker's thread).
pub fn sit(turns: Arc<Turns>, worker: usize) {
    SEAT.set(Some(Seat::new(turns, worker, Instant::now())));
}

/// Before a request of a busy worker: measure, start or stop the turns, and move the
/// workers at a new turn.
pub fn tick(now: Instant) {
    SEAT.with_borrow_mut(|seat| {
        if let Some(s) = seat {
            step(s, now, Seat::measure);
        }
    });
}

/// [`tick`] on `s`, with its shares of the core from `measure`.
fn step(s: &mut Seat, now: Instant, mut measure: impl FnMut(&mut Seat, Instant) -> u32) {
    let turns = s.turns.clone();
    s.requests = s.requests.saturating_add(1);
    if !turns.taking.load(Ordering::Acquire) {
        s.unpin_after_turns();
        let window = now.duration_since(s.window_start);
        if window < WINDOW {
            return;
        }
        let per_request = window / s.requests.max(1);
        let share = measure(s, now);
        turns.worker_share[s.worker].store(share, Ordering::Relaxed);
        s.crowded = if turns.crowded(s.worker, share) {
            s.crowded + 1
        } else {
            0
        };
        if s.crowded < 2 {
            return;
        }
        s.crowded = 0;
        let length = (per_request * TURN_REQUESTS).clamp(SHORTEST_TURN, LONGEST_TURN);
        turns.start(now, length);
    }
    let started = turns.started_at.load(Ordering::Relaxed);
    if turns.nanos(now).saturating_sub(started) >= u64::try_from(TURNS_FOR.as_nanos()).unwrap_or(0)
    {
        turns.stop();
        s.unpin_after_turns();
        s.restart_window(now);
        return;
    }
    let (turn, began) = turns.turn(now);
    if turns.moved.fetch_max(began + 1, Ordering::AcqRel) < began + 1 {
        turns.move_all(turn);
    }
}

/// The worker has run out of work: no more turns, and unpin it.
pub fn parked() {
    SEAT.with_borrow_mut(|seat| {
        if let Some(s) = seat {
            s.stand_up(Instant::now());
        }
    });
}

#[cfg(target_os = "linux")]
mod affinity {
    use std::time::Duration;

    use rustix::thread::{gettid, sched_getaffinity, sched_setaffinity, CpuSet, Pid};
    use rustix::time::{clock_gettime, ClockId};

    /// The cores the current thread may run on.
    pub fn allowed() -> Option<Vec<usize>> {
        cores_of(0)
    }

    /// The cores thread `tid` may run on (0: the current thread).
    pub fn cores_of(tid: i32) -> Option<Vec<usize>> {
        let set = sched_getaffinity(Pid::from_raw(tid)).ok()?;
        Some((0..CpuSet::MAX_CPU).filter(|&c| set.is_set(c)).collect())
    }

    /// Pin thread `tid` to `core`.
    pub fn pin(tid: i32, core: usize) -> std::io::Result<()> {
        let mut set = CpuSet::new();
        set.set(core);
        Ok(sched_setaffinity(Pid::from_raw(tid), &set)?)
    }

    /// Let the current thread run on any of `cores`.
    pub fn unpin(cores: &[usize]) -> std::io::Result<()> {
        let mut set = CpuSet::new();
        cores.iter().for_each(|&c| set.set(c));
        Ok(sched_setaffinity(None, &set)?)
    }

    pub fn thread_id() -> i32 {
        gettid().as_raw_nonzero().get()
    }

    /// The CPU time the current thread has used.
    pub fn thread_cpu_time() -> Duration {
        let t = clock_gettime(ClockId::ThreadCPUTime);
        Duration::new(
            u64::try_from(t.tv_sec).unwrap_or(0),
            u32::try_from(t.tv_nsec).unwrap_or(0),
        )
    }
}

/// Elsewhere the kernel places the workers ([`Turns::plan`] gives none).
#[cfg(not(target_os = "linux"))]
mod affinity {
    use std::time::Duration;

    pub fn allowed() -> Option<Vec<usize>> {
        None
    }

    pub fn pin(_: i32, _: usize) -> std::io::Result<()> {
        Err(std::io::ErrorKind::Unsupported.into())
    }

    pub fn unpin(_: &[usize]) -> std::io::Result<()> {
        Err(std::io::ErrorKind::Unsupported.into())
    }

    pub fn thread_id() -> i32 {
        0
    }

    pub fn thread_cpu_time() -> Duration {
        Duration::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workers_are_on_distinct_cores_and_each_visits_every_core() {
        let turns = Turns::on(vec![3, 5, 7]).unwrap();
        let mut visited = vec![Vec::new(); 3];
        for turn in 0..3 {
            let places: Vec<usize> = (0..3).map(|w| turns.place(w, turn)).collect();
            let mut distinct = places.clone();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(distinct.len(), 3, "turn {turn}: {places:?}");
            for (w, p) in places.into_iter().enumerate() {
                visited[w].push(turns.cores[p]);
            }
        }
        for mut v in visited {
            v.sort_unstable();
            assert_eq!(v, [3, 5, 7]);
        }
        let start = turns.since + Duration::from_millis(7);
        turns.start(start, SHORTEST_TURN);
        assert_eq!(turns.turn(start).0, 0);
        assert_eq!(turns.turn(start + SHORTEST_TURN / 2).0, 0);
        assert_eq!(turns.turn(start + SHORTEST_TURN).0, 1);
        assert!(Turns::on(vec![0]).is_none(), "no turns on one core");
    }

    #[test]
    fn a_core_is_crowded_when_one_worker_gets_little_of_it_and_another_all_of_its_own() {
        let turns = Turns::on(vec![0, 1]).unwrap();
        // Nothing known of the other worker: nothing to compare with.
        assert!(!turns.crowded(0, 550));
        turns.worker_share[1].store(1000, Ordering::Relaxed);
        assert!(turns.crowded(0, 550));
        assert!(turns.crowded(0, CROWDED));
        assert!(!turns.crowded(0, CROWDED + 1));
        // Both with about three quarters of their cores: the load spread evenly.
        turns.worker_share[1].store(770, Ordering::Relaxed);
        assert!(!turns.crowded(0, 760));
        // Either way round.
        turns.worker_share[1].store(500, Ordering::Relaxed);
        assert!(turns.crowded(0, ALONE));
        assert!(!turns.crowded(0, ALONE - 1));
    }

    /// The whole cycle with a real second worker thread (parked on a channel), the shares
    /// given rather than measured: the turns start after two crowded windows, both
    /// workers are pinned at once and move every turn, the turns stop after
    /// [`TURNS_FOR`], and parking unpins.
    #[cfg(target_os = "linux")]
    #[test]
    fn turns_start_on_a_crowded_core_move_both_workers_and_stop() {
        let allowed = affinity::allowed().unwrap();
        // On a one-core machine both places are that core; the cycle is the same.
        let cores = if allowed.len() >= 2 {
            allowed[..2].to_vec()
        } else {
            vec![allowed[0], allowed[0]]
        };
        let turns = Turns::on(cores.clone()).unwrap();
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let other = {
            let turns = turns.clone();
            std::thread::spawn(move || {
                let _seat = Seat::new(turns, 1, Instant::now());
                let _ = rx.recv();
            })
        };
        let test = std::thread::spawn(move || {
            while turns.thread[1].load(Ordering::Relaxed) == 0 {
                std::thread::yield_now();
            }
            let other_tid = turns.thread[1].load(Ordering::Relaxed);
            let t0 = turns.since;
            let mut seat = Seat::new(turns.clone(), 0, t0);
            let mut measure = |_: &mut Seat, _: Instant| 1000;
            let mut all = cores.clone();
            all.dedup();

            // The other worker has had half its core, this one all of its own.
            turns.worker_share[1].store(500, Ordering::Relaxed);
            step(&mut seat, t0 + WINDOW / 2, &mut measure);
            step(&mut seat, t0 + WINDOW, &mut measure);
            assert!(
                !turns.taking.load(Ordering::Relaxed),
                "one crowded window is not enough"
            );
            let at = t0 + WINDOW * 2;
            step(&mut seat, at, &mut measure);
            assert!(turns.taking.load(Ordering::Relaxed));
            let (turn, _) = turns.turn(at);
            assert_eq!(turn, 0);
            // Three requests in 10 ms: turns as long as allowed.
            let length = Duration::from_nanos(turns.turn_length.load(Ordering::Relaxed));
            assert_eq!(length, LONGEST_TURN);
            assert_eq!(affinity::allowed().unwrap(), [cores[turns.place(0, turn)]]);
            assert_eq!(
                affinity::cores_of(other_tid).unwrap(),
                [cores[turns.place(1, turn)]]
            );

            // The next turn: both on their next cores.
            step(&mut seat, at + length, &mut measure);
            assert_eq!(
                affinity::allowed().unwrap(),
                [cores[turns.place(0, turn + 1)]]
            );
            assert_eq!(
                affinity::cores_of(other_tid).unwrap(),
                [cores[turns.place(1, turn + 1)]]
            );

            // After TURNS_FOR: no more turns, and this worker unpinned.
            step(&mut seat, at + TURNS_FOR, &mut measure);
            assert!(!turns.taking.load(Ordering::Relaxed), "the turns stopped");
            assert_eq!(affinity::allowed().unwrap(), all, "unpinned");

            // Crowded again, then this worker runs out of work: unpinned, turns stopped.
            turns.worker_share[1].store(500, Ordering::Relaxed);
            let mut now = at + TURNS_FOR;
            for _ in 0..3 {
                now += WINDOW;
                step(&mut seat, now, &mut measure);
            }
            assert!(turns.taking.load(Ordering::Relaxed));
            assert_eq!(affinity::allowed().unwrap().len(), 1, "pinned");
            seat.stand_up(now);
            assert!(!turns.taking.load(Ordering::Relaxed));
            assert_eq!(affinity::allowed().unwrap(), all, "unpinned");
        });
        let result = test.join();
        let _ = tx.send(());
        other.join().unwrap();
        result.unwrap();
    }
}
