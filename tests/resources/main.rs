//! What a hostile client must not be able to do: hold the async workers with heavy work
//! (D1), the memory of answers it does not read (D2, R2), of huge heads (D3), or the body
//! budget with bodies it declares and never sends (D4); work on past its deadline and
//! its permit (R1) or hold memory with many heavy requests (R3); and what shutdown must
//! still do for a load balancer (D5, R4). Real sockets, real processes where memory is
//! measured.

#[path = "../support/mod.rs"]
mod support;

use std::time::{Duration, Instant};

use servopath::config::Config;
use support::http::{post_raw, problem, raw_exchange};
use support::json::{mat_json, points_json};
use support::server::{spawn, spawn_binary};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

/// These tests measure time and memory: one at a time, so that none measures another.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

const K: &str = "[[800.0,0.0,320.0],[0.0,800.0,240.0],[0.0,0.0,1.0]]";
const G0: &str = "[[0.4603,0.4145,-597.3284],[-0.2476,0.6107,-376.0835],[-0.0001,0.0006,-1.5281]]";

/// D1: heavy /validate requests (1 MB, 19,000 references each) run off the async
/// workers, end with the request timeout, and stop computing then.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heavy_validations_keep_health_answering_and_stop_at_their_timeout() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let timeout = 1.0;
    let server = spawn(Config {
        request_timeout_s: timeout,
        max_references: 100_000,
        ..Config::default()
    })
    .await;
    let references = vec![K; 19_000].join(",");
    let body =
        format!(r#"{{"g0": {G0}, "k_hat": {K}, "samples": 1000, "references": [{references}]}}"#);
    assert!(
        body.len() > 980_000 && body.len() < 1 << 20,
        "{}",
        body.len()
    );
    let c = reqwest::Client::new();
    let started = Instant::now();
    let heavy: Vec<_> = (0..4)
        .map(|_| {
            let (c, url, body) = (c.clone(), server.url("/validate"), body.clone());
            tokio::spawn(async move {
                let r = post_raw(&c, url, &body).await;
                let status = r.status().as_u16();
                let _ = r.bytes().await;
                (status, started.elapsed())
            })
        })
        .collect();
    let mut slowest = Duration::ZERO;
    while started.elapsed() < Duration::from_secs_f64(timeout) {
        let asked = Instant::now();
        let r = c.get(server.url("/healthz")).send().await.unwrap();
        assert_eq!(r.status(), 200);
        slowest = slowest.max(asked.elapsed());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(
        slowest < Duration::from_millis(100),
        "/healthz took {slowest:?}"
    );
    for task in heavy {
        let (status, at) = task.await.unwrap();
        assert!(matches!(status, 503 | 422), "{status}");
        assert!(
            at < Duration::from_secs_f64(timeout + 1.0),
            "answered at {at:?}"
        );
    }
    // The computations stopped with their requests: the process is idle again.
    #[cfg(target_os = "linux")]
    {
        tokio::time::sleep(Duration::from_millis(200)).await;
        let before = cpu_seconds("self");
        tokio::time::sleep(Duration::from_secs(1)).await;
        let burnt = cpu_seconds("self") - before;
        assert!(
            burnt < 0.2,
            "{burnt} s of CPU in the second after the answers"
        );
    }
    server.stop().await;
}

/// The CPU time (user + system) a process has used, in seconds.
#[cfg(target_os = "linux")]
fn cpu_seconds(pid: &str) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // The fields after the command name, which is in parentheses.
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .unwrap()
        .1
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / 100.0
}

/// A line of /proc/<pid>/status, in MiB.
#[cfg(target_os = "linux")]
fn status_mib(pid: u32, key: &str) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with(key)).unwrap();
    let kib: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kib / 1024.0
}

/// D2: 200 clients that ask for a 10,000-sample answer (about 7 MB) and never read it
/// hold one piece of it each, not the answer.
#[cfg(target_os = "linux")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_that_never_read_hold_a_piece_of_their_answer_not_all_of_it() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (guard, addr) = spawn_binary(&["--send-timeout-s", "60"]);
    let pid = guard.0.id();
    let body = format!(r#"{{"g0": {G0}, "k": {K}, "samples": 10000}}"#);
    let c = reqwest::Client::new();
    let one = post_raw(&c, format!("http://{addr}/collineation-path"), &body).await;
    assert_eq!(one.status(), 200);
    let size = one.bytes().await.unwrap().len();
    assert!(size > 6_000_000, "{size} bytes");
    let request = format!(
        "POST /collineation-path HTTP/1.1\r\nhost: servopath\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    );
    let mut stalled = Vec::new();
    for _ in 0..200 {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(request.as_bytes()).await.unwrap();
        stalled.push(s);
    }
    // Every answer has begun and filled its socket's buffers.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let r = c
        .get(format!("http://{addr}/healthz"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let peak = status_mib(pid, "VmHWM:");
    assert!(peak < 256.0, "peak RSS {peak:.1} MiB");
    drop(stalled);
    tokio::time::sleep(Duration::from_secs(2)).await;
    let now = status_mib(pid, "VmRSS:");
    assert!(
        now < 64.0,
        "RSS {now:.1} MiB once they are gone (peak {peak:.1})"
    );
    println!("200 stalled clients: peak RSS {peak:.1} MiB, {now:.1} MiB once they are gone");
}

/// D3: a head over 16 KiB gets a problem+json 431; the connection's buffer is bounded.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_head_over_16_kib_is_refused_with_431() {
    let server = spawn(Config::default()).await;
    let big = "a".repeat(20 * 1024);
    let c = reqwest::Client::new();
    let r = c
        .get(server.url("/healthz"))
        .header("x-padding", &big)
        .send()
        .await
        .unwrap();
    let (status, v) = problem(r).await;
    assert_eq!(status, 431, "{v}");
    assert_eq!(v["type"], "urn:servopath:problem:head-too-large");
    // Up to hyper's buffer of 32 KiB, the 431 is ours (beyond, it depends on its reads).
    let r = c
        .get(server.url("/healthz"))
        .header("x-padding", "a".repeat(31 * 1024))
        .send()
        .await
        .unwrap();
    assert_eq!(problem(r).await.0, 431);
    // A head far beyond the limit is cut off by hyper's own buffer (431, no body).
    let huge = format!(
        "GET /healthz HTTP/1.1\r\nhost: x\r\nx-padding: {}\r\n\r\n",
        "a".repeat(420 * 1024)
    );
    let answer = raw_exchange(server.addr, huge.as_bytes()).await;
    assert!(answer.starts_with("HTTP/1.1 431"), "{answer}");
    // A head just under the limit is served.
    let r = c
        .get(server.url("/healthz"))
        .header("x-padding", "a".repeat(15 * 1024))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}

/// D4: bodies hold the body budget for the bytes they have sent, not for the length they
/// declare: 70 connections that declare 1 MB and send a byte do not delay a 200 KB body.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn declared_but_unsent_bodies_do_not_delay_real_ones() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let server = spawn(Config {
        body_budget_bytes: 64 << 20,
        ..Config::default()
    })
    .await;
    let small = format!(r#"{{"g0": {G0}, "k": {K}}}"#);
    // The same request padded with JSON whitespace to 200 KB.
    let padded = format!(
        "{}{}}}",
        &small[..small.len() - 1],
        " ".repeat(200_000 - small.len())
    );
    let c = reqwest::Client::new();
    let url = server.url("/collineation-path");
    let time_one = || {
        let (c, url, padded) = (c.clone(), url.clone(), padded.clone());
        async move {
            let started = Instant::now();
            let r = post_raw(&c, url, &padded).await;
            assert_eq!(r.status(), 200);
            started.elapsed()
        }
    };
    let mut alone = Duration::MAX;
    for _ in 0..3 {
        alone = alone.min(time_one().await);
    }
    let mut stalled = Vec::new();
    for _ in 0..70 {
        let mut s = TcpStream::connect(server.addr).await.unwrap();
        s.write_all(
            b"POST /collineation-path HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\ncontent-length: 1000000\r\n\r\n{",
        )
        .await
        .unwrap();
        stalled.push(s);
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut beside = Duration::MAX;
    for _ in 0..3 {
        beside = beside.min(time_one().await);
    }
    assert!(
        beside < alone + Duration::from_millis(100),
        "{beside:?} beside the stalled bodies, {alone:?} alone"
    );
    drop(stalled);
    server.stop().await;
}

/// The body budget, spent, answers 503 at once rather than queueing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_spent_body_budget_answers_503_with_retry_after() {
    let server = spawn(Config {
        max_body_bytes: 300_000,
        body_budget_bytes: 300_000,
        ..Config::default()
    })
    .await;
    let mut holder = TcpStream::connect(server.addr).await.unwrap();
    let head = "POST /collineation-path HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\ncontent-length: 290000\r\n\r\n";
    holder.write_all(head.as_bytes()).await.unwrap();
    holder.write_all(&[b' '; 250_000]).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let body = format!("{{\"g0\": {G0}, \"k\": {K}}}{}", " ".repeat(100_000));
    let r = post_raw(
        &reqwest::Client::new(),
        server.url("/collineation-path"),
        &body,
    )
    .await;
    assert_eq!(r.headers()["retry-after"], "1");
    assert_eq!(problem(r).await.0, 503);
    drop(holder);
    server.stop().await;
}

/// D5: after SIGTERM, for `--shutdown-delay-s`, /readyz answers 503 and every request is
/// still served, new connections included; then the server drains and exits 0.
#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_sigterm_readiness_fails_while_requests_are_still_served() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (mut guard, addr) = spawn_binary(&["--shutdown-delay-s", "1.5"]);
    let c = reqwest::Client::new();
    let url = |p: &str| format!("http://{addr}{p}");
    assert_eq!(c.get(url("/readyz")).send().await.unwrap().status(), 200);
    let child = &mut guard.0;
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    tokio::time::sleep(Duration::from_millis(300)).await;
    let fresh = reqwest::Client::new();
    let r = fresh.get(url("/readyz")).send().await.unwrap();
    assert_eq!(problem(r).await.0, 503);
    let body = format!(r#"{{"g0": {G0}, "k": {K}}}"#);
    let r = post_raw(&reqwest::Client::new(), url("/collineation-path"), &body).await;
    assert_eq!(r.status(), 200);
    let deadline = Instant::now() + Duration::from_secs(10);
    let exit = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "no exit within 10 s of SIGTERM");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(exit.success(), "{exit:?}");
    assert!(TcpStream::connect(addr).await.is_err());
}

/// A /feature-trajectories body: `n` coplanar points of a scene whose optimal path leaves
/// the image, with `extra` fields.
fn leaving_view_body(n: usize, extra: serde_json::Value) -> String {
    let mut rng = support::scene::Rng::new(5);
    let (scene, xs) = support::scene::leaving_view(&mut rng, 10.0, n, true);
    let mut body = serde_json::json!({
        "points": points_json(&scene, &xs),
        "k": mat_json(&scene.k),
        "motion": "general",
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z],
        "image_size": [scene.width, scene.height],
    });
    for (key, value) in extra.as_object().unwrap() {
        body[key] = value.clone();
    }
    body.to_string()
}

/// R1: a timed-out `keep_in_view` request (5,000 points, 200 samples) stops computing at
/// its deadline, and holds its concurrency permit until it has: with
/// `--concurrency-limit 1` a second request is refused while the first works, and one
/// admitted after the 503 finds the process idle.
#[cfg(target_os = "linux")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_timed_out_keep_in_view_stops_and_holds_its_permit_until_it_has() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (guard, addr) = spawn_binary(&["--request-timeout-s", "1", "--concurrency-limit", "1"]);
    let pid = guard.0.id().to_string();
    let heavy = leaving_view_body(
        5000,
        serde_json::json!({"samples": 200, "keep_in_view": {"margin_px": 10.0}}),
    );
    assert!(heavy.len() > 400_000, "{} bytes", heavy.len());
    let c = reqwest::Client::new();
    let url = format!("http://{addr}/feature-trajectories");
    let started = Instant::now();
    let first = {
        let (c, url, heavy) = (c.clone(), url.clone(), heavy.clone());
        tokio::spawn(async move { post_raw(&c, url, &heavy).await })
    };
    tokio::time::sleep(Duration::from_millis(400)).await;
    let second = post_raw(&c, url.clone(), &heavy).await;
    assert_eq!(second.headers()["retry-after"], "1");
    let (status, v) = problem(second).await;
    assert_eq!(
        (status, v["type"].as_str()),
        (503, Some("urn:servopath:problem:overloaded"))
    );
    let first = first.await.unwrap();
    let (status, v) = problem(first).await;
    assert_eq!(
        (status, v["type"].as_str()),
        (503, Some("urn:servopath:problem:timeout"))
    );
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "{:?}",
        started.elapsed()
    );
    // A cheap request right after the 503: refused while the work goes on, or, once it has
    // stopped, served by an idle process.
    let cheap = format!(r#"{{"g0": {G0}, "k": {K}}}"#);
    let at = cpu_seconds(&pid);
    let r = post_raw(&c, format!("http://{addr}/collineation-path"), &cheap).await;
    let status = r.status().as_u16();
    assert!(matches!(status, 200 | 503), "{status}");
    tokio::time::sleep(Duration::from_millis(100)).await;
    let before = cpu_seconds(&pid);
    tokio::time::sleep(Duration::from_secs(1)).await;
    let burnt = cpu_seconds(&pid) - before;
    assert!(
        burnt < 0.3,
        "{burnt} CPU-s in the second after the 503 ({status} answered)"
    );
    assert!(
        before - at < 0.35,
        "{} CPU-s in the 0.1 s after the 503",
        before - at
    );
    let r = post_raw(&c, format!("http://{addr}/collineation-path"), &cheap).await;
    assert_eq!(r.status(), 200, "the permit came back");
}

/// R2: 10 clients that ask for a 121 MB CSV (100 points × 10,000 samples) and never read
/// it hold a piece each: the table is written row by row as the socket takes it.
#[cfg(target_os = "linux")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_that_never_read_a_large_table_hold_a_piece_of_it() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (guard, addr) = spawn_binary(&["--send-timeout-s", "60"]);
    let pid = guard.0.id();
    let mut rng = support::scene::Rng::new(11);
    let scene = support::scene::Scene::visible(&mut rng, support::scene::Class::General);
    let xs = scene.points(&mut rng, 100, 0);
    let body = serde_json::json!({
        "points": points_json(&scene, &xs),
        "k": mat_json(&scene.k),
        "motion": "general",
        "samples": 10_000,
    })
    .to_string();
    let request = format!(
        "POST /feature-trajectories HTTP/1.1\r\nhost: servopath\r\naccept: text/csv\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    );
    // One client reads the table (and has the connection closed after it): it is the
    // size the issue measured, and chunked.
    let mut reader = TcpStream::connect(addr).await.unwrap();
    let closing = request.replacen(
        "host: servopath\r\n",
        "host: servopath\r\nconnection: close\r\n",
        1,
    );
    reader.write_all(closing.as_bytes()).await.unwrap();
    let mut all = Vec::new();
    tokio::io::AsyncReadExt::read_to_end(
        &mut tokio::io::AsyncReadExt::take(&mut reader, 200 << 20),
        &mut all,
    )
    .await
    .ok();
    let text = String::from_utf8_lossy(&all);
    assert!(
        text.starts_with("HTTP/1.1 200"),
        "{}",
        &text[..200.min(text.len())]
    );
    assert!(text.contains("transfer-encoding: chunked"));
    assert!(all.len() > 100_000_000, "{} bytes", all.len());
    let mut stalled = Vec::new();
    for _ in 0..10 {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(request.as_bytes()).await.unwrap();
        stalled.push(s);
    }
    tokio::time::sleep(Duration::from_secs(3)).await;
    let peak = status_mib(pid, "VmHWM:");
    assert!(peak < 256.0, "peak RSS {peak:.1} MiB");
    println!("10 stalled CSV clients: peak RSS {peak:.1} MiB");
}

/// R3: 16 heavy /validate requests at once (1,000 references × 100,001 samples each)
/// keep the peak RSS under 1 GiB: the plans are compared one time at a time.
#[cfg(target_os = "linux")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heavy_validations_at_once_stay_within_a_gibibyte() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (guard, addr) = spawn_binary(&["--request-timeout-s", "3"]);
    let pid = guard.0.id();
    let references = vec![K; 1000].join(",");
    let body =
        format!(r#"{{"g0": {G0}, "k_hat": {K}, "samples": 100001, "references": [{references}]}}"#);
    let c = reqwest::Client::new();
    let tasks: Vec<_> = (0..16)
        .map(|_| {
            let (c, url, body) = (c.clone(), format!("http://{addr}/validate"), body.clone());
            tokio::spawn(async move { post_raw(&c, url, &body).await.status().as_u16() })
        })
        .collect();
    for task in tasks {
        let status = task.await.unwrap();
        assert!(matches!(status, 200 | 503), "{status}");
    }
    let peak = status_mib(pid, "VmHWM:");
    assert!(peak < 1024.0, "peak RSS {peak:.1} MiB");
    println!("16 heavy validations: peak RSS {peak:.1} MiB");
}

/// R4: no request fails while the server drains under keep-alive load: during
/// `--shutdown-delay-s` every answer says `Connection: close`, and each client, told so,
/// moves on (to another instance, in a deployment) before the listener closes.
#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drain_under_keep_alive_load_fails_no_request() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let (mut guard, addr) = spawn_binary(&["--shutdown-delay-s", "2"]);
    let c = reqwest::Client::new();
    let body = format!(r#"{{"g0": {G0}, "k": {K}}}"#);
    let started = Instant::now();
    let clients: Vec<_> = (0..16)
        .map(|_| {
            let (c, url, body) = (
                c.clone(),
                format!("http://{addr}/collineation-path"),
                body.clone(),
            );
            tokio::spawn(async move {
                let (mut served, mut failed, mut told) = (0, Vec::new(), false);
                while started.elapsed() < Duration::from_secs(8) {
                    let sent = c
                        .post(url.clone())
                        .header("content-type", "application/json")
                        .body(body.clone())
                        .send()
                        .await;
                    match sent {
                        Ok(r) => {
                            served += 1;
                            let close = r.headers().get("connection").is_some_and(|v| v == "close");
                            if r.status() != 200 {
                                failed.push(format!("status {}", r.status()));
                            }
                            let _ = r.bytes().await;
                            if close {
                                told = true;
                                break;
                            }
                        }
                        Err(e) => failed.push(e.to_string()),
                    }
                }
                (served, failed, told)
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &guard.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    for client in clients {
        let (served, failed, told) = client.await.unwrap();
        assert!(failed.is_empty(), "{failed:?} after {served} served");
        assert!(told, "never told to close, {served} served");
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while guard.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "no exit within 10 s of SIGTERM");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// R5: an HTTP/1.1 request without `Host`, or with two, is a 400 (RFC 9112 §3.2).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_or_repeated_host_is_a_400() {
    let server = spawn(Config::default()).await;
    for (head, status) in [
        ("GET /healthz HTTP/1.1\r\nconnection: close\r\n\r\n", "400"),
        (
            "GET /healthz HTTP/1.1\r\nhost: a\r\nhost: b\r\nconnection: close\r\n\r\n",
            "400",
        ),
        (
            "GET /healthz HTTP/1.1\r\nhost: a\r\nconnection: close\r\n\r\n",
            "200",
        ),
        ("GET /healthz HTTP/1.0\r\n\r\n", "200"),
    ] {
        let answer = raw_exchange(server.addr, head.as_bytes()).await;
        let line = answer.lines().next().unwrap_or("");
        assert!(line.contains(status), "{head:?}: {line}");
        if status == "400" {
            assert!(
                answer.contains("urn:servopath:problem:bad-host"),
                "{answer}"
            );
        }
    }
    server.stop().await;
}
