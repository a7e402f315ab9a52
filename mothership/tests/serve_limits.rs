//! The admin server's limits with long-lived streams: a stream that is read outlives the
//! connection deadline, one that is not read is cut and frees its place, and a client that never
//! finishes its request head is still dropped meanwhile.

use axum::Router;
use axum::body::Body;
use axum::extract::Extension;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use laei_mothership::admin_serve::{ServeLimits, Streaming, serve};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::Instant;

/// `/stream` sends `chunk` bytes every `period` for as long as it is read; `/slow` never answers.
fn app(chunk: usize, period: Duration) -> Router {
    Router::new()
        .route(
            "/stream",
            get(move |Extension(s): Extension<Streaming>| async move {
                let Some(ticket) = s.claim() else {
                    return (axum::http::StatusCode::SERVICE_UNAVAILABLE, "busy").into_response();
                };
                let items = futures_util::stream::unfold((), move |()| async move {
                    tokio::time::sleep(period).await;
                    Some((Ok::<_, std::convert::Infallible>(vec![b'x'; chunk]), ()))
                });
                Response::new(Body::from_stream(ticket.track(items)))
            }),
        )
        .route("/slow", get(std::future::pending::<&'static str>))
}

async fn listen(limits: ServeLimits, router: Router) -> String {
    let l = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = l.local_addr().expect("addr").to_string();
    tokio::spawn(serve(l, router, limits));
    addr
}

async fn request(addr: &str, path: &str) -> TcpStream {
    let mut s = TcpStream::connect(addr).await.expect("connect");
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes())
        .await
        .expect("write");
    s
}

/// Reads until the server closes (true) or the deadline (false).
async fn closed_by(s: &mut TcpStream, deadline: Instant) -> bool {
    let mut buf = vec![0u8; 1 << 16];
    loop {
        match tokio::time::timeout_at(deadline, s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return true,
            Ok(Ok(_)) => {}
            Err(_) => return false,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_stream_outlives_the_connection_deadline_while_slow_clients_are_still_dropped() {
    let limits = ServeLimits {
        max_connections: 8,
        header_timeout: Duration::from_millis(300),
        connection_timeout: Duration::from_millis(500),
        max_streams: 4,
        stream_stall: Duration::from_secs(2),
    };
    let addr = listen(limits, app(16, Duration::from_millis(50))).await;
    let mut stream = request(&addr, "/stream").await;
    let mut never_finishes = TcpStream::connect(&addr).await.expect("connect");
    never_finishes
        .write_all(b"GET /stream HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        .await
        .expect("write");
    let mut never_answered = request(&addr, "/slow").await;
    // Three times the connection deadline: the stream still flows.
    let started = Instant::now();
    let mut got = 0usize;
    let mut buf = vec![0u8; 4096];
    while started.elapsed() < Duration::from_millis(1500) {
        let n = tokio::time::timeout(Duration::from_secs(1), stream.read(&mut buf))
            .await
            .expect("the stream goes on")
            .expect("read");
        assert!(n > 0, "the stream was closed after {:?}", started.elapsed());
        got += n;
    }
    assert!(got > 100, "{got} bytes");
    // Meanwhile the others were cut at their deadlines.
    let deadline = started + Duration::from_secs(3);
    assert!(
        closed_by(&mut never_finishes, deadline).await,
        "head never sent"
    );
    assert!(
        closed_by(&mut never_answered, deadline).await,
        "never answered"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_nobody_reads_is_cut_and_frees_its_place() {
    let limits = ServeLimits {
        max_connections: 8,
        header_timeout: Duration::from_millis(300),
        connection_timeout: Duration::from_millis(500),
        max_streams: 1,
        stream_stall: Duration::from_secs(1),
    };
    // Big chunks, so that the socket buffers of a client that does not read fill at once.
    let addr = listen(limits, app(1 << 16, Duration::from_millis(1))).await;
    // It takes the only place (its answer has begun), then reads no more.
    let mut deaf = request(&addr, "/stream").await;
    let mut head = [0u8; 12];
    deaf.read_exact(&mut head).await.expect("head");
    assert!(head.starts_with(b"HTTP/1.1 200"));
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut busy = 0;
    loop {
        let mut s = request(&addr, "/stream").await;
        let mut head = [0u8; 12];
        let n = tokio::time::timeout_at(deadline, s.read_exact(&mut head))
            .await
            .expect("a place was freed in time")
            .expect("read");
        let line = String::from_utf8_lossy(&head[..n]).to_string();
        if line.starts_with("HTTP/1.1 200") {
            break;
        }
        assert!(line.starts_with("HTTP/1.1 503"), "{line}");
        busy += 1;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(
        busy >= 1,
        "refused while the deaf client held the only place"
    );
}
