//! The connection workers (`src/server/connections.rs`), driven over loopback: every
//! connection is served whole by one worker thread, a new connection goes to the worker
//! serving the fewest, and shutdown ends the server.

use std::time::Duration;

use axum::routing::get;
use axum::Router;
use servopath::server::connections::{serve_connections, Serving};

/// `app` served on a loopback port by `serve_connections`, until [`Running::shut_down`].
struct Running {
    addr: std::net::SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Running {
    async fn start(app: Router, serving: Serving) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(serve_connections(listener, app, serving, async {
            let _ = stopped.await;
        }));
        Self {
            addr,
            stop: Some(stop),
            task,
        }
    }

    /// Request shutdown.
    fn shut_down(&mut self) {
        if let Some(stop) = self.stop.take() {
            stop.send(()).unwrap();
        }
    }

    /// Shut down (if not yet asked to) and wait, at most `within`, for a clean stop.
    async fn join(mut self, within: Duration) {
        self.shut_down();
        let result = tokio::time::timeout(within, self.task)
            .await
            .unwrap_or_else(|_| panic!("the server stops within {within:?} of the signal"));
        result.expect("server task").expect("a clean stop");
    }
}

/// The name of the thread that answers: which worker serves the connection.
async fn worker_name() -> String {
    std::thread::current()
        .name()
        .unwrap_or("unnamed")
        .to_string()
}

async fn ask(client: &reqwest::Client, url: &str) -> String {
    client
        .get(url)
        .send()
        .await
        .expect("an answer")
        .text()
        .await
        .expect("a body")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_stay_on_one_worker_and_go_to_the_least_busy() {
    let app = Router::new().route("/", get(worker_name));
    let server = Running::start(app, Serving::with_workers(2)).await;
    let url = format!("http://{}/", server.addr);

    // Each client keeps its one connection open and reuses it. Opened one after another,
    // they go to the workers in turn: each then has two.
    let clients: Vec<reqwest::Client> = (0..4).map(|_| reqwest::Client::new()).collect();
    let mut first = Vec::new();
    for c in &clients {
        first.push(ask(c, &url).await);
    }
    let expected = ["0", "1", "0", "1"].map(|i| format!("servopath-worker-{i}"));
    assert_eq!(first, expected);
    // Every later request of a connection is served by the same worker.
    for _ in 0..3 {
        for (c, worker) in clients.iter().zip(&first) {
            assert_eq!(&ask(c, &url).await, worker);
        }
    }

    // Close both connections of worker 0: the next two new connections go there, since
    // worker 1 still serves two.
    let mut clients = clients.into_iter();
    let (a, b, c, d) = (
        clients.next().unwrap(),
        clients.next().unwrap(),
        clients.next().unwrap(),
        clients.next().unwrap(),
    );
    drop((a, c));
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (e, f) = (reqwest::Client::new(), reqwest::Client::new());
    assert_eq!(ask(&e, &url).await, expected[0]);
    assert_eq!(ask(&f, &url).await, expected[0]);
    assert_eq!(ask(&b, &url).await, expected[1]);
    assert_eq!(ask(&d, &url).await, expected[1]);

    drop((b, d, e, f));
    server.join(Duration::from_secs(10)).await;
}

/// Read what the server sends until it closes the connection (at most 10 s), and how
/// long that took.
async fn until_closed(tcp: &mut tokio::net::TcpStream) -> (String, Duration) {
    use tokio::io::AsyncReadExt;
    let start = std::time::Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => break,
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => panic!("the connection is still open after 10 s"),
        }
    }
    (String::from_utf8_lossy(&got).into_owned(), start.elapsed())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_without_a_complete_head_is_closed_after_the_header_timeout() {
    use tokio::io::AsyncWriteExt;
    let app = Router::new().route("/", get(worker_name));
    let serving = Serving {
        header_timeout: Duration::from_millis(600),
        ..Serving::with_workers(1)
    };
    let server = Running::start(app, serving).await;
    let addr = server.addr;
    let head = "GET / HTTP/1.1\r\nhost: servopath\r\n\r\n";

    // Half a head, then nothing: closed once the timeout has passed, without an answer.
    let mut stalled = tokio::net::TcpStream::connect(addr).await.unwrap();
    stalled.write_all(&head.as_bytes()[..20]).await.unwrap();
    let (answer, waited) = until_closed(&mut stalled).await;
    assert!(!answer.contains("200 OK"), "{answer}");
    assert!(
        waited >= Duration::from_millis(500),
        "closed after {waited:?}"
    );

    // A head sent slowly, but complete within the timeout, is answered.
    let mut slow = tokio::net::TcpStream::connect(addr).await.unwrap();
    for part in head.as_bytes().chunks(8) {
        slow.write_all(part).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Then the connection waits, idle, for a next request that does not come: it is
    // closed after the timeout too, its one answer given.
    let (answer, waited) = until_closed(&mut slow).await;
    assert!(answer.starts_with("HTTP/1.1 200 OK"), "{answer}");
    assert!(answer.ends_with("servopath-worker-0"), "{answer}");
    assert!(
        waited >= Duration::from_millis(500),
        "closed after {waited:?}"
    );

    server.join(Duration::from_secs(10)).await;
}

/// A handler that answers after 400 ms: a request in progress when shutdown comes.
async fn slow_answer() -> &'static str {
    tokio::time::sleep(Duration::from_millis(400)).await;
    "finished"
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_idle_connections_at_once_and_finishes_the_request_in_progress() {
    use tokio::io::AsyncWriteExt;
    let app = Router::new()
        .route("/", get(worker_name))
        .route("/slow", get(slow_answer));
    // The header timeout (75 s by default) would close idle connections only much later
    // than this test waits.
    let mut server = Running::start(app, Serving::with_workers(2)).await;
    let addr = server.addr;

    // Two kept-alive connections, one on each worker, idle after one answer each.
    let mut idle = Vec::new();
    for _ in 0..2 {
        let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        tcp.write_all(b"GET / HTTP/1.1\r\nhost: servopath\r\n\r\n")
            .await
            .unwrap();
        // The whole answer (its body is the worker's name), so that nothing of it is
        // left to read after shutdown.
        let mut got = String::new();
        let mut buf = [0u8; 1024];
        while !(got.contains("\r\n\r\nservopath-worker-")
            && got.ends_with(|c: char| c.is_ascii_digit()))
        {
            let n = tokio::io::AsyncReadExt::read(&mut tcp, &mut buf)
                .await
                .unwrap();
            assert!(n > 0, "closed before its answer: {got}");
            got.push_str(&String::from_utf8_lossy(&buf[..n]));
        }
        assert!(got.starts_with("HTTP/1.1 200 OK"), "{got}");
        idle.push(tcp);
    }
    // A third connection with a request in progress when shutdown is requested.
    let mut busy = tokio::net::TcpStream::connect(addr).await.unwrap();
    busy.write_all(b"GET /slow HTTP/1.1\r\nhost: servopath\r\n\r\n")
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;

    server.shut_down();
    for tcp in &mut idle {
        let (answer, waited) = until_closed(tcp).await;
        assert!(answer.is_empty(), "{answer}");
        assert!(waited < Duration::from_secs(2), "closed after {waited:?}");
    }
    let (answer, _) = until_closed(&mut busy).await;
    assert!(answer.starts_with("HTTP/1.1 200 OK"), "{answer}");
    assert!(answer.ends_with("finished"), "{answer}");
    // Once its connections have closed, the server stops.
    server.join(Duration::from_secs(5)).await;
}
