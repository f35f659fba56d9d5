//! Connections: accepted on the caller's runtime, each then served whole by one of
//! `workers` threads, each running a single-threaded tokio runtime; a new connection goes
//! to the worker serving the fewest. Graceful shutdown tells every connection to finish
//! its request and close, and waits until all have (see [`Stop`]).
//!
//! Why not tokio's work-stealing runtime, which `axum::serve` uses: on two cores shared
//! with the load generator, 64 connections to it saw a wider spread of latencies. Side by
//! side at 64 connections (`bench/README.md`, "Connections pinned to workers", medians of
//! 5 runs), pinning took the p99 / mean of /collineation-path from 1.86 to 1.61 and its
//! p99 from 16.2 to 14.4 ms, at as many requests/s. A request too large to compute inline
//! is computed and its response written on the blocking pool (`api/handlers.rs`,
//! `compute`), so that it does not hold up the other connections of its worker.
//!
//! The price of pinning a connection to a worker: when another process crowds one core,
//! that worker's connections wait longer than the other's. While that lasts, the workers
//! take turns on the cores (`turns.rs`).
//!
//! Why not tokio-util's `LocalPoolHandle`, which places connections the same way: it
//! measured no better (p99 14.50 against 14.39 ms, in the same run), and it runs each
//! connection in a `LocalSet`, one more scheduler between the connection and the runtime.

use std::cell::Cell;
use std::convert::Infallible;
use std::future::{poll_fn, Future};
use std::io;
use std::pin::pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Weak};
use std::task::Context;
use std::time::{Duration, Instant};

use atomic_waker::AtomicWaker;
use axum::body::Body;
use axum::extract::Request;
use axum::response::Response;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tower::{Service, ServiceExt};

use super::turns::{self, Turns};

/// How connections are served.
#[derive(Debug, Clone, Copy)]
pub struct Serving {
    /// Worker threads (at least one is started).
    pub workers: usize,
    /// Longest wait for a request's head (its request line and headers): a connection
    /// that sends none complete for this long is closed. The wait starts whenever the
    /// connection is ready for its next request, so it is also how long a kept-alive
    /// connection may stay idle (hyper's `header_read_timeout`).
    pub header_timeout: Duration,
    /// Longest time data sent on a connection may stay unacknowledged, or the client's
    /// receive window closed: a client that stops reading (a hung process) or is no
    /// longer there (its host gone) for this long has its connection aborted by the
    /// kernel (`TCP_USER_TIMEOUT`, Linux only). Until then the connection keeps its
    /// response, and a large response its share of the work budget (`budget.rs`).
    pub send_timeout: Duration,
    /// Whether the workers may take turns on the cores while one is crowded
    /// (`turns.rs`; they do only when the process may use as many cores as there are
    /// workers).
    pub core_turns: bool,
}

/// The default header timeout (`--header-timeout-s`): longer than the 60 s for which
/// common reverse proxies (nginx's upstream keep-alive, AWS load balancers) keep an idle
/// connection to a backend, so that servopath does not close a connection such a proxy is
/// about to reuse (the proxy would answer 502); short enough that a client sending half a
/// head holds its socket for about a minute, not for ever.
pub const DEFAULT_HEADER_TIMEOUT: Duration = Duration::from_secs(75);

/// The default send timeout (`--send-timeout-s`), as long as the default request
/// timeout: a client reading its answer leaves it unread that long only if it has
/// stopped. (The kernel aborts at its next probe of the closed window after the timeout:
/// 10.3 s after the answer began, for a client on loopback that never read it.)
pub const DEFAULT_SEND_TIMEOUT: Duration = Duration::from_secs(10);

impl Serving {
    /// `workers` workers, the default header and send timeouts, and turns on the cores.
    pub fn with_workers(workers: usize) -> Self {
        Self {
            workers,
            header_timeout: DEFAULT_HEADER_TIMEOUT,
            send_timeout: DEFAULT_SEND_TIMEOUT,
            core_turns: true,
        }
    }
}

/// The number of connection workers when none is configured: one per core this process
/// may use (`available_parallelism` follows the container's CPU quota).
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A connection on its way to a worker: the socket (a std one: a tokio socket belongs to
/// the runtime that accepted it), and the worker's count to give back when the
/// connection ends.
struct Handover {
    tcp: std::net::TcpStream,
    open: Open,
}

/// What the acceptor sends a worker.
enum ToWorker {
    /// Serve this connection.
    Connection(Handover),
    /// Shutdown is requested: wake every connection, so that each sees it.
    Stop,
}

/// How a connection learns that shutdown is requested: a flag shared by every
/// connection, and a waker of its own that its worker wakes when the flag is raised.
///
/// Why not hyper-util's `GracefulShutdown`: each connection polls a `tokio::sync::watch`
/// receiver at every wakeup, and its `Notify` takes the waiters' mutex on each poll, a
/// mutex shared by the connections of every worker (2 polls per request, counted with a
/// uprobe on tokio's `poll_notified`: 8,018 for 4,000 requests). Here a poll is an atomic
/// load and an `AtomicWaker` registration (two compare-and-swaps, no lock); each worker
/// keeps its connections' wakers itself, so no list is shared either.
struct Stop {
    requested: Arc<AtomicBool>,
    waker: Arc<AtomicWaker>,
}

impl Stop {
    /// Whether shutdown is requested; until it is, `cx`'s task is woken when it is. (The
    /// waker is registered before the flag is read, and the flag is raised before the
    /// wakers are woken: a connection cannot miss it.)
    fn requested(&self, cx: &Context<'_>) -> bool {
        self.waker.register(cx.waker());
        self.requested.load(Ordering::Acquire)
    }
}

/// One open connection of a worker; dropping it takes it off the worker's count.
struct Open(Arc<AtomicUsize>);

impl Drop for Open {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// A worker thread as the acceptor sees it: where to send connections, and how many it
/// is serving.
struct Worker {
    connections: mpsc::UnboundedSender<ToWorker>,
    open: Arc<AtomicUsize>,
}

impl Worker {
    /// Start a thread with a single-threaded runtime that serves `service` to every
    /// connection it is handed, until the sending side is dropped. `stopping` is the
    /// shutdown flag, which the acceptor raises before it sends [`ToWorker::Stop`].
    fn start<S>(
        index: usize,
        service: S,
        header_timeout: Duration,
        stopping: Arc<AtomicBool>,
        turns: Option<Arc<Turns>>,
    ) -> io::Result<Self>
    where
        S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
        S::Future: Send,
    {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .on_thread_park(parked)
            .build()?;
        let (connections, handed) = mpsc::unbounded_channel::<ToWorker>();
        std::thread::Builder::new()
            .name(format!("servopath-worker-{index}"))
            .spawn(move || {
                if let Some(turns) = turns {
                    turns::sit(turns, index);
                }
                runtime.block_on(serve_handed(handed, service, header_timeout, stopping));
            })?;
        Ok(Self {
            connections,
            open: Arc::new(AtomicUsize::new(0)),
        })
    }
}

/// A worker's loop: serve each connection it is handed, and wake them all at
/// [`ToWorker::Stop`], until the acceptor drops its sender.
async fn serve_handed<S>(
    mut handed: mpsc::UnboundedReceiver<ToWorker>,
    service: S,
    header_timeout: Duration,
    stopping: Arc<AtomicBool>,
) where
    S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
    S::Future: Send,
{
    tokio::spawn(keep_timer_armed());
    // The wakers of this worker's connections; those of closed ones are pruned whenever
    // the list would grow.
    let mut wakers: Vec<Weak<AtomicWaker>> = Vec::new();
    while let Some(message) = handed.recv().await {
        match message {
            ToWorker::Connection(h) => {
                if wakers.len() == wakers.capacity() {
                    wakers.retain(|w| w.strong_count() > 0);
                }
                let waker = Arc::new(AtomicWaker::new());
                wakers.push(Arc::downgrade(&waker));
                let stop = Stop {
                    requested: stopping.clone(),
                    waker,
                };
                tokio::spawn(serve_one(h, service.clone(), header_timeout, stop));
            }
            ToWorker::Stop => wakers
                .iter()
                .filter_map(Weak::upgrade)
                .for_each(|w| w.wake()),
        }
    }
}

/// A timer that is always pending on this worker, a second ahead at most.
///
/// A request that has to wait (its body not all in yet, or computed on the blocking pool)
/// arms its timeout (`deadline.rs`), and disarms it when answered. Without another timer
/// the worker would then wait with none, and tokio wakes a waiting worker through its
/// eventfd whenever a timer is armed earlier than the worker's next wake: one `write`
/// system call per such request. When every request armed one (tower-http's timeout),
/// `strace -c` counted 4,019 for 4,000 requests; with this tick pending, 87. A request's
/// timeout (10 s ahead by default) is then never the earliest, and costs no system call.
/// (With `--request-timeout-s` under 1 s it would be: slower, not wrong.) Since
/// `deadline.rs`, which arms no timer for a request answered in its first poll: 29 for
/// 4,000 requests at 64 connections.
async fn keep_timer_armed() {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    loop {
        tick.tick().await;
    }
}

/// Serve `service` to every connection `listener` accepts, as `serving` says, until
/// `shutdown` resolves; then stop accepting and wait for the connections in flight to
/// finish their current request (the caller bounds that wait).
pub async fn serve_connections<S>(
    listener: TcpListener,
    service: S,
    serving: Serving,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()>
where
    S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
    S::Future: Send,
{
    let stopping = Arc::new(AtomicBool::new(false));
    let count = serving.workers.max(1);
    let turns = serving.core_turns.then(|| Turns::plan(count)).flatten();
    let workers = (0..count)
        .map(|i| {
            Worker::start(
                i,
                service.clone(),
                serving.header_timeout,
                stopping.clone(),
                turns.clone(),
            )
        })
        .collect::<io::Result<Vec<_>>>()?;
    let mut shutdown = pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((tcp, _)) => hand_over(&workers, tcp, serving.send_timeout),
                Err(e) => accept_failed(e).await,
            },
            () = &mut shutdown => break,
        }
    }
    drop(listener);
    stopping.store(true, Ordering::Release);
    for worker in &workers {
        // A worker that has stopped has no connection left to tell.
        let _ = worker.connections.send(ToWorker::Stop);
    }
    // Each connection now finishes its request in progress and closes; an idle one
    // closes at once. Wait until none is open (the caller bounds the wait).
    let mut tick = tokio::time::interval(SHUTDOWN_POLL);
    while workers.iter().any(|w| {
        let open = w.open.load(Ordering::Relaxed);
        open > 0 && open < STOPPED
    }) {
        tick.tick().await;
    }
    // Dropping the senders ends the workers' loops, and with them their threads.
    drop(workers);
    Ok(())
}

/// [`Serving::send_timeout`] on one connection. Without it a client that stops reading
/// keeps its connection for ever: its kernel answers the probes of its closed window.
/// (No hyper or tokio timeout sees this: hyper waits for the socket to become writable.)
#[cfg(target_os = "linux")]
fn set_send_timeout(tcp: &TcpStream, timeout: Duration) {
    // The option counts whole milliseconds, and 0 would mean the kernel's default.
    let timeout = timeout.max(Duration::from_millis(1));
    if let Err(e) = socket2::SockRef::from(tcp).set_tcp_user_timeout(Some(timeout)) {
        tracing::debug!("cannot set TCP_USER_TIMEOUT: {e}");
    }
}

/// Elsewhere the kernel's own timeouts apply (none for a closed window).
#[cfg(not(target_os = "linux"))]
fn set_send_timeout(_: &TcpStream, _: Duration) {}

/// How often shutdown looks whether every connection has closed.
const SHUTDOWN_POLL: Duration = Duration::from_millis(10);

/// Count a stopped worker's connections as this many, so that it is never chosen again.
const STOPPED: usize = usize::MAX / 2;

/// Send `tcp` to the worker with the fewest open connections (passing over a worker whose
/// thread has stopped, which should not happen: its loop only spawns tasks).
fn hand_over(workers: &[Worker], tcp: TcpStream, send_timeout: Duration) {
    // Responses are written whole; without TCP_NODELAY the tail segment of a large one
    // waits for the client's ACK of the first (Nagle).
    let _ = tcp.set_nodelay(true);
    set_send_timeout(&tcp, send_timeout);
    let tcp = match tcp.into_std() {
        Ok(tcp) => tcp,
        Err(e) => return tracing::debug!("cannot hand a connection over: {e}"),
    };
    let mut parcel = tcp;
    for _ in 0..workers.len() {
        let Some(worker) = workers
            .iter()
            .min_by_key(|w| w.open.load(Ordering::Relaxed))
            .filter(|w| w.open.load(Ordering::Relaxed) < STOPPED)
        else {
            break;
        };
        worker.open.fetch_add(1, Ordering::Relaxed);
        let open = Open(worker.open.clone());
        let handover = Handover { tcp: parcel, open };
        match worker.connections.send(ToWorker::Connection(handover)) {
            Ok(()) => return,
            Err(mpsc::error::SendError(back)) => {
                tracing::error!("a connection worker has stopped");
                let ToWorker::Connection(Handover { tcp, open }) = back else {
                    return;
                };
                drop(open);
                worker.open.store(STOPPED, Ordering::Relaxed);
                parcel = tcp;
            }
        }
    }
    tracing::error!("no connection worker is running: connection dropped");
}

/// Serve one connection on the current worker, HTTP/1.1 as `axum::serve` speaks it
/// without axum's `http2` feature, but for the header timeout (`axum::serve` has none).
async fn serve_one<S>(h: Handover, service: S, header_timeout: Duration, stop: Stop)
where
    S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
    S::Future: Send,
{
    let Handover { tcp, open } = h;
    let tcp = match TcpStream::from_std(tcp) {
        Ok(tcp) => tcp,
        Err(e) => return tracing::debug!("cannot take a connection over: {e}"),
    };
    let service = TowerToHyperService::new(service.map_request(|req: Request<Incoming>| {
        offer_core();
        req.map(Body::new)
    }));
    let connection = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout)
        .serve_connection(TokioIo::new(tcp), service);
    let mut connection = pin!(connection);
    let mut stopping = false;
    // Once shutdown is requested: finish the request in progress (or none), then close.
    let served = poll_fn(|cx| {
        if !stopping && stop.requested(cx) {
            stopping = true;
            connection.as_mut().graceful_shutdown();
        }
        connection.as_mut().poll(cx)
    });
    if let Err(e) = served.await {
        tracing::trace!("connection ended: {e}");
    }
    drop(open);
}

/// How long a connection worker may keep its core before it offers it to the other
/// threads waiting for it, between two requests ([`offer_core`]).
///
/// Under load a worker never runs out of ready connections, so it never parks, and the
/// kernel let it keep its core for up to 40 ms at a time (`perf sched timehist`, 64
/// connections on /collineation-path). A process waiting for that core meanwhile, such as
/// the load generator sharing the machine, or the vision software a robot cell runs
/// beside servopath, waited for it: the load generator woke and waited more than 2 ms for
/// a core 124 times in 2 s, up to 5.3 ms, and the answers it was reading meanwhile counted
/// that wait as latency: gaps of 2–6 ms without a single answer (`bench/README.md`,
/// "Offering the core"). With the core offered every 500 µs the load generator waited
/// more than 1 ms 3 times in 2 s (174 before), at most 1.2 ms, and the p99 at 64
/// connections fell by 1–2 ms, at as many requests/s.
/// (Every 100, 250 and 1,000 µs, or before every request, measured the same within the
/// noise.) When no other thread is waiting, the offer is a `sched_yield` that returns at
/// once, one per 500 µs of work.
const OFFER_CORE_AFTER: Duration = Duration::from_micros(500);

thread_local! {
    /// When this worker last gave up its core: parked (it had no work) or yielded.
    static GAVE_UP_CORE: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// The worker's runtime parks: it has run out of work, and gives its core up.
fn parked() {
    turns::parked();
    gave_up_core();
}

/// The worker has given its core up.
fn gave_up_core() {
    GAVE_UP_CORE.set(Some(Instant::now()));
}

/// Before a request: if this worker has kept its core for [`OFFER_CORE_AFTER`], let the
/// kernel run the threads waiting for it first (`sched_yield`).
fn offer_core() {
    let now = Instant::now();
    turns::tick(now);
    if GAVE_UP_CORE
        .get()
        .is_none_or(|at| now.duration_since(at) >= OFFER_CORE_AFTER)
    {
        std::thread::yield_now();
        gave_up_core();
    }
}

/// A failed accept: the client's problem (it reset before we accepted) is skipped; the
/// server's (out of file descriptors) is logged and waited out, as `axum::serve` does.
async fn accept_failed(e: io::Error) {
    use io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    if matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    ) {
        return;
    }
    tracing::error!("accept failed: {e}; retrying in 1 s");
    tokio::time::sleep(Duration::from_secs(1)).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn worker() -> (Worker, mpsc::UnboundedReceiver<ToWorker>) {
        let (connections, handed) = mpsc::unbounded_channel();
        let open = Arc::new(AtomicUsize::new(0));
        (Worker { connections, open }, handed)
    }

    /// A connected socket, as `accept` returns it.
    async fn accepted(listener: &TcpListener) -> TcpStream {
        let _client = std::net::TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        listener.accept().await.unwrap().0
    }

    #[tokio::test]
    async fn a_stopped_worker_is_passed_over() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let (stopped, gone) = worker();
        drop(gone);
        let (running, mut handed) = worker();
        let workers = [stopped, running];

        hand_over(&workers, accepted(&listener).await, DEFAULT_SEND_TIMEOUT);
        let first = handed.try_recv().expect("the running worker has it");
        assert_eq!(workers[0].open.load(Ordering::Relaxed), STOPPED);
        assert_eq!(workers[1].open.load(Ordering::Relaxed), 1);

        // The stopped worker is not tried again, though it counts no connection.
        hand_over(&workers, accepted(&listener).await, DEFAULT_SEND_TIMEOUT);
        let second = handed.try_recv().expect("the running worker has it too");
        assert_eq!(workers[1].open.load(Ordering::Relaxed), 2);
        // A connection's end (its hand-over dropped) takes it off the count.
        drop((first, second));
        assert_eq!(workers[1].open.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn the_core_is_offered_once_it_has_been_kept_long_enough() {
        let kept_since = |at: Instant| {
            GAVE_UP_CORE.set(Some(at));
            offer_core();
            GAVE_UP_CORE.get().unwrap()
        };
        let now = Instant::now();
        assert_eq!(kept_since(now), now, "not offered again so soon");
        let long_ago = now - OFFER_CORE_AFTER;
        assert!(
            kept_since(long_ago) >= now,
            "offered after OFFER_CORE_AFTER"
        );
        GAVE_UP_CORE.set(None);
        offer_core();
        assert!(
            GAVE_UP_CORE.get().is_some(),
            "offered before the first request"
        );
    }

    #[cfg(target_os = "linux")]
    #[tokio::test]
    async fn a_connection_is_handed_over_with_its_send_timeout() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let (running, mut handed) = worker();
        let timeout = Duration::from_millis(1500);
        hand_over(&[running], accepted(&listener).await, timeout);
        let ToWorker::Connection(h) = handed.try_recv().unwrap() else {
            panic!("a connection was handed over");
        };
        let socket = socket2::SockRef::from(&h.tcp);
        assert_eq!(socket.tcp_user_timeout().unwrap(), Some(timeout));
        assert!(socket.tcp_nodelay().unwrap());
    }
}
