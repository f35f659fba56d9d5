//! HTTP helpers of the tests: requests over reqwest or a raw socket, problem+json
//! checks, and requests to the app in process, without a socket (`tower::oneshot`).

use std::net::SocketAddr;

use axum::body::Body;
use axum::http::Request;
use serde_json::Value;
use servopath::config::Config;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tower::ServiceExt;

/// The status and body of a problem+json answer, checked for its required members.
pub async fn problem(r: reqwest::Response) -> (u16, Value) {
    let status = r.status().as_u16();
    assert_eq!(
        r.headers()["content-type"],
        "application/problem+json",
        "status {status}"
    );
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["status"], status);
    assert!(v["type"].is_string() && v["title"].is_string() && v["detail"].is_string());
    (status, v)
}

/// The first field a problem names.
pub fn field(v: &Value) -> String {
    v["errors"][0]["field"].as_str().unwrap_or("").to_string()
}

pub async fn post_raw(client: &reqwest::Client, url: String, body: &str) -> reqwest::Response {
    post_with(
        client,
        url,
        ("content-type", "application/json"),
        body.to_string(),
    )
    .await
}

/// What the tests accept when the answer is JSON.
pub const JSON: &str = "application/json";

/// POST a JSON body with one more header (`Content-Encoding`, `Accept`).
pub async fn post_with(
    client: &reqwest::Client,
    url: String,
    (name, value): (&str, &str),
    body: impl Into<reqwest::Body>,
) -> reqwest::Response {
    client
        .post(url)
        .header("content-type", "application/json")
        .header(name, value)
        .body(body)
        .send()
        .await
        .unwrap()
}

/// Open a request on a raw connection and send only part of its body.
pub async fn half_sent_request(addr: SocketAddr, path: &str, body: &str) -> (TcpStream, String) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let head = format!("POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n", body.len());
    s.write_all(head.as_bytes()).await.unwrap();
    let (first, rest) = body.split_at(body.len() / 2);
    s.write_all(first.as_bytes()).await.unwrap();
    s.flush().await.unwrap();
    (s, rest.to_string())
}

/// Send the rest of a half-sent request and read its whole answer.
pub async fn finish(mut s: TcpStream, rest: &str) -> String {
    s.write_all(rest.as_bytes()).await.unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).await.unwrap();
    out
}

/// `raw` sent on a new connection, and everything the server answers until it closes.
pub async fn raw_exchange(addr: SocketAddr, raw: &[u8]) -> String {
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(raw).await.unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out).await;
    String::from_utf8_lossy(&out).into_owned()
}

/// Where a test sends its request.
pub enum Via<'a> {
    /// The app of this configuration, in process (`tower::oneshot`).
    App(&'a Config),
    /// A server over loopback: the client and the server's base URL.
    Socket(&'a reqwest::Client, &'a str),
}

/// POST `body` as JSON to `path`, with `Accept: accept`: the suite's one request helper.
pub async fn post(via: Via<'_>, path: &str, accept: &str, body: &Value) -> Answer {
    match via {
        Via::App(config) => {
            let request = Request::post(path)
                .header("content-type", "application/json")
                .header("accept", accept)
                .body(Body::from(body.to_string()))
                .unwrap();
            oneshot(config, request).await
        }
        Via::Socket(client, base) => {
            let r = client
                .post(format!("{base}{path}"))
                .header("accept", accept)
                .json(body)
                .send()
                .await
                .expect("request");
            let status = r.status().as_u16();
            let headers = r.headers().clone();
            let body = r.bytes().await.expect("body").to_vec();
            Answer {
                status,
                headers,
                body,
            }
        }
    }
}

/// An answer of the app, in process or over a socket.
pub struct Answer {
    pub status: u16,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).expect("a JSON body")
    }

    pub fn content_type(&self) -> String {
        self.headers
            .get("content-type")
            .map(|v| v.to_str().unwrap().to_string())
            .unwrap_or_default()
    }

    pub fn text(&self) -> String {
        String::from_utf8(self.body.clone()).expect("a UTF-8 body")
    }

    /// The status and JSON body, checked to be problem+json on errors and JSON otherwise.
    pub fn status_and_json(&self) -> (u16, Value) {
        let expected = if self.status >= 400 {
            "application/problem+json"
        } else {
            "application/json"
        };
        assert_eq!(self.content_type(), expected);
        (self.status, self.json())
    }

    /// The status, content type and text body.
    pub fn parts(&self) -> (u16, String, String) {
        (self.status, self.content_type(), self.text())
    }

    /// The problem+json body, checked as [`problem`] checks it.
    pub fn problem(&self) -> Value {
        assert_eq!(
            self.headers["content-type"], "application/problem+json",
            "status {}",
            self.status
        );
        let v = self.json();
        assert_eq!(v["status"], self.status);
        v
    }
}

/// `request` answered by the app of `config`, in process: no socket, no server task.
pub async fn oneshot(config: &Config, request: Request<Body>) -> Answer {
    let (app, _) = servopath::server::app(config);
    let response = app.oneshot(request).await.expect("infallible");
    let status = response.status().as_u16();
    let headers = response.headers().clone();
    let body = axum::body::to_bytes(response.into_body(), usize::MAX)
        .await
        .unwrap()
        .to_vec();
    Answer {
        status,
        headers,
        body,
    }
}

/// A JSON POST of `body` to `path`.
pub fn json_post(path: &str, body: &str) -> Request<Body> {
    Request::post(path)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .unwrap()
}
