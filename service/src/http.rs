//! The HTTP/1 server loop of `crb serve`. `axum::serve` has no header-read timeout and no
//! connection limit, so idle sockets that never finish a request head stay open until the
//! process runs out of file descriptors; and it closes a connection whose request body was
//! refused unread (a 413 from `Content-Length`, a 503) while the client is still sending it,
//! which the client sees as a reset instead of the answer. This loop serves the same router
//! through hyper with the limit, the timeout, and a lingering close; and it gives the errors
//! hyper answers by itself, before the router sees a request, the API's JSON shape.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};

/// What a client may hold of the server.
#[derive(Clone, Copy, Debug)]
pub struct ConnectionLimits {
    /// Connections open at once; further ones wait in the listen backlog until one closes.
    pub max_connections: usize,
    /// A connection that has not sent a whole request head this long after it opened, or
    /// after its last answer, is closed.
    pub header_timeout: Duration,
}

/// After an answer sent before the client finished sending its request (an early error),
/// at most this many bytes more are read and dropped before the socket closes, and for at
/// most [`LINGER_TIME`]: closing with unread bytes makes the kernel send a reset, which can
/// reach the client before it has read the answer.
const LINGER_BYTES: u64 = 64 << 20;
/// See [`LINGER_BYTES`].
const LINGER_TIME: Duration = Duration::from_secs(5);
/// Pause after a failed accept that is not the client's doing (out of file descriptors):
/// retrying at once would spin.
const ACCEPT_RETRY: Duration = Duration::from_millis(100);

/// Serves `router` on `listener` until `shutdown` completes, then lets open connections
/// finish their requests and returns once all have closed.
pub async fn serve(listener: TcpListener, router: Router, limits: ConnectionLimits, shutdown: impl Future<Output = ()>) {
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    let (stop_tx, stop) = watch::channel(false);
    tokio::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            permit = Arc::clone(&permits).acquire_owned() => permit.expect("the semaphore is never closed"),
            () = &mut shutdown => break,
        };
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    accept_failed(e).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        tokio::spawn(connection(stream, permit, router.clone(), limits.header_timeout, stop.clone()));
    }
    let _ = stop_tx.send(true);
    // Each connection holds its permit until it has closed (lingering included).
    let all = u32::try_from(limits.max_connections).unwrap_or(u32::MAX);
    let _ = permits.acquire_many(all).await;
}

async fn accept_failed(e: io::Error) {
    // A client that gave up between connect and accept is no news.
    if !matches!(e.kind(), io::ErrorKind::ConnectionAborted | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionRefused) {
        eprintln!("crb serve: cannot accept a connection: {e}");
        tokio::time::sleep(ACCEPT_RETRY).await;
    }
}

async fn connection(stream: TcpStream, permit: OwnedSemaphorePermit, router: Router, header_timeout: Duration, mut stop: watch::Receiver<bool>) {
    let _ = stream.set_nodelay(true);
    let io = TokioIo::new(Lingering { stream: Some(stream), answered: false, permit: Some(permit), replacing: None });
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(header_timeout);
    let conn = http.serve_connection(io, TowerToHyperService::new(router));
    tokio::pin!(conn);
    tokio::select! {
        _ = conn.as_mut() => return,
        _ = stop.wait_for(|stopping| *stopping) => {}
    }
    // Finish the request in progress, take no other.
    conn.as_mut().graceful_shutdown();
    let _ = conn.await;
}

/// A connection's socket that, once something was answered on it, lingers when dropped:
/// shuts its sending side, reads what the client still sends (bounded), then closes. It holds
/// the connection's permit until then.
struct Lingering {
    stream: Option<TcpStream>,
    answered: bool,
    permit: Option<OwnedSemaphorePermit>,
    /// A JSON answer being written in place of hyper's own, and how much of it is written.
    replacing: Option<(Vec<u8>, usize)>,
}

impl Lingering {
    fn stream(&mut self) -> Pin<&mut TcpStream> {
        Pin::new(self.stream.as_mut().expect("only taken when dropped"))
    }

    /// Writes `buf`, or in its place the JSON answer that replaces it (see [`json_answer`]);
    /// either way reports `buf` as written once all is.
    fn write_answer(&mut self, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        self.answered = true;
        if self.replacing.is_none() {
            match json_answer(buf) {
                Some(json) => self.replacing = Some((json, 0)),
                None => return self.stream().poll_write(cx, buf),
            }
        }
        loop {
            let (json, done) = self.replacing.as_ref().expect("set above");
            if *done == json.len() {
                self.replacing = None;
                return Poll::Ready(Ok(buf.len()));
            }
            let rest = json[*done..].to_vec();
            let n = std::task::ready!(self.stream().poll_write(cx, &rest))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            self.replacing.as_mut().expect("set above").1 += n;
        }
    }
}

/// Messages of the answers hyper makes by itself to a request head it cannot parse (a
/// negative, overflowing or repeated Content-Length, a bad header or request line), by status.
const HEAD_ERRORS: [(&[u8], &str); 3] = [
    (b"400", "the request head is malformed: its request line or a header (such as Content-Length) cannot be parsed"),
    (b"414", "the request's URI is too long"),
    (b"431", "the request's headers are too large"),
];

/// The JSON answer in place of `head`, when `head` is one of hyper's own error answers: a
/// whole `HTTP/1.1 4xx` head with `content-length: 0` and no content type, which no answer of
/// the router is (every error of it has a JSON body, see `api::json_errors`).
fn json_answer(head: &[u8]) -> Option<Vec<u8>> {
    let status = head.strip_prefix(b"HTTP/1.1 ")?.get(..3)?;
    let (_, message) = HEAD_ERRORS.iter().find(|(code, _)| *code == status)?;
    let text = std::str::from_utf8(head).ok()?.strip_suffix("\r\n\r\n")?;
    let mut lines = text.split("\r\n");
    let status_line = lines.next()?;
    let fields: Vec<&str> = lines.collect();
    let named = |f: &str, name: &str| f.len() > name.len() && f[..name.len()].eq_ignore_ascii_case(name) && f.as_bytes()[name.len()] == b':';
    if fields.iter().any(|f| named(f, "content-type")) || !fields.iter().any(|f| named(f, "content-length") && f[15..].trim() == "0") {
        return None;
    }
    let body = serde_json::json!({ "error": message }).to_string();
    let mut out = format!("{status_line}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n", body.len());
    for f in fields.iter().filter(|f| !named(f, "content-length")) {
        out.push_str(f);
        out.push_str("\r\n");
    }
    out.push_str("\r\n");
    out.push_str(&body);
    Some(out.into_bytes())
}

impl AsyncRead for Lingering {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        self.stream().poll_read(cx, buf)
    }
}

impl AsyncWrite for Lingering {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        self.write_answer(cx, buf)
    }

    fn poll_write_vectored(mut self: Pin<&mut Self>, cx: &mut Context<'_>, bufs: &[io::IoSlice<'_>]) -> Poll<io::Result<usize>> {
        // hyper's own answers are a head alone: written as one slice, so they can be replaced.
        match bufs.iter().find(|b| !b.is_empty()) {
            Some(first) if self.replacing.is_some() || json_answer(first).is_some() => self.write_answer(cx, first),
            _ => {
                self.answered = true;
                self.stream().poll_write_vectored(cx, bufs)
            }
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.as_ref().is_some_and(TcpStream::is_write_vectored)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        self.stream().poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        self.stream().poll_shutdown(cx)
    }
}

impl Drop for Lingering {
    fn drop(&mut self) {
        let (Some(mut stream), permit) = (self.stream.take(), self.permit.take()) else { return };
        // A connection that never answered (an idle one timed out) has nothing to protect.
        if !self.answered {
            return;
        }
        let Ok(runtime) = tokio::runtime::Handle::try_current() else { return };
        runtime.spawn(async move {
            let _ = stream.shutdown().await;
            let drain = async {
                let mut buf = vec![0u8; 64 << 10];
                let mut left = LINGER_BYTES;
                while left > 0 {
                    match stream.read(&mut buf).await {
                        Ok(0) | Err(_) => break,
                        Ok(n) => left = left.saturating_sub(n as u64),
                    }
                }
            };
            let _ = tokio::time::timeout(LINGER_TIME, drain).await;
            drop(permit);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hypers_own_error_answers_become_json_and_others_stay() {
        let bare = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\ndate: Tue, 22 Dec 2026 06:00:00 GMT\r\n\r\n";
        let json = String::from_utf8(json_answer(bare).unwrap()).unwrap();
        let (head, body) = json.split_once("\r\n\r\n").unwrap();
        assert!(head.starts_with("HTTP/1.1 400 Bad Request\r\ncontent-type: application/json\r\n"), "{head}");
        assert!(head.contains(&format!("content-length: {}", body.len())) && head.contains("date: "), "{head}");
        assert!(body.starts_with("{\"error\":\"the request head is malformed"), "{body}");
        for other in [
            &b"HTTP/1.1 404 Not Found\r\ncontent-type: application/json\r\ncontent-length: 0\r\n\r\n"[..],
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 12\r\n\r\n",
            b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n",
        ] {
            assert_eq!(json_answer(other), None, "{}", String::from_utf8_lossy(other));
        }
    }
}
