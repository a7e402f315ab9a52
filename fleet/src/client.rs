//! The admin API's client: one request per connection (`Connection: close`), JSON both ways.

use crate::FleetError;
use laei_mothership::status::FleetStatus;
use std::time::Duration;
use tokio::net::TcpStream;

/// Seconds to connect, and to read the whole answer.
const CONNECT_S: u64 = 3;
const ANSWER_S: u64 = 5;

/// A client of one supervisor's admin API at `addr` (`HOST:PORT`), with its bearer token if the
/// fleet file names one.
#[derive(Debug, Clone)]
pub struct Client {
    addr: String,
    token: Option<String>,
}

impl Client {
    pub fn new(addr: String, token: Option<String>) -> Self {
        Self { addr, token }
    }

    /// The address this client asks.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// The supervisor's `GET /status`, parsed.
    pub async fn status(&self) -> Result<FleetStatus, FleetError> {
        serde_json::from_value(self.call("GET", "/status", None).await?).map_err(|source| {
            FleetError::Parse {
                what: "status",
                source,
            }
        })
    }

    /// One request; a 200 answer's JSON body (null if it has none), every other status as an
    /// error carrying the supervisor's `error` text.
    pub async fn call(
        &self,
        method: &str,
        path: &str,
        body: Option<serde_json::Value>,
    ) -> Result<serde_json::Value, FleetError> {
        let body = body.map(|b| b.to_string()).unwrap_or_default();
        let (code, value) = self.request(method, path, &body).await?;
        answer(code, value)
    }

    /// One request with `body` as it is (JSON or not, for tests of the API's refusals): the
    /// status code and the answer's JSON (null when it has none), whatever the status.
    pub async fn request(
        &self,
        method: &str,
        path: &str,
        body: &str,
    ) -> Result<(u16, serde_json::Value), FleetError> {
        let addr = || self.addr.clone();
        let connect = tokio::time::timeout(
            Duration::from_secs(CONNECT_S),
            TcpStream::connect(&self.addr),
        )
        .await;
        let s = match connect {
            Ok(Ok(s)) => s,
            Ok(Err(source)) => {
                return Err(FleetError::Unreachable {
                    addr: addr(),
                    source,
                });
            }
            Err(_) => {
                return Err(FleetError::Timeout {
                    addr: addr(),
                    seconds: CONNECT_S,
                });
            }
        };
        tokio::time::timeout(
            Duration::from_secs(ANSWER_S),
            self.exchange(s, method, path, body.to_string()),
        )
        .await
        .map_err(|_| FleetError::Timeout {
            addr: addr(),
            seconds: ANSWER_S,
        })?
    }

    /// One request on a fresh connection through hyper's HTTP/1.1 client: the status code and
    /// the body as JSON (null when it is not JSON).
    async fn exchange(
        &self,
        stream: TcpStream,
        method: &str,
        path: &str,
        body: String,
    ) -> Result<(u16, serde_json::Value), FleetError> {
        use http_body_util::BodyExt;
        let addr = || self.addr.clone();
        let malformed = |why: String| FleetError::Malformed { addr: addr(), why };
        let (mut sender, conn) =
            hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(stream))
                .await
                .map_err(|e| malformed(e.to_string()))?;
        // The connection is driven beside the request; it ends with the answer (`Connection:
        // close`) or when the request is dropped.
        tokio::spawn(async move {
            let _ = conn.await;
        });
        let method = hyper::Method::from_bytes(method.as_bytes())
            .map_err(|e| malformed(format!("method {method:?}: {e}")))?;
        let mut req = hyper::Request::builder()
            .method(method)
            .uri(path)
            .header(hyper::header::HOST, self.addr.as_str())
            .header(hyper::header::CONTENT_TYPE, "application/json")
            .header(hyper::header::CONNECTION, "close");
        if let Some(t) = &self.token {
            req = req.header(hyper::header::AUTHORIZATION, format!("Bearer {t}"));
        }
        let req = req
            .body(http_body_util::Full::new(bytes::Bytes::from(body)))
            .map_err(|e| malformed(e.to_string()))?;
        let resp = sender.send_request(req).await.map_err(|e| FleetError::Io {
            addr: addr(),
            source: std::io::Error::other(e),
        })?;
        let code = resp.status().as_u16();
        let bytes = resp
            .into_body()
            .collect()
            .await
            .map_err(|e| FleetError::Io {
                addr: addr(),
                source: std::io::Error::other(e),
            })?
            .to_bytes();
        let value = serde_json::from_slice(&bytes).unwrap_or_else(|_| {
            let text = String::from_utf8_lossy(&bytes).trim().to_string();
            if text.is_empty() {
                serde_json::Value::Null
            } else {
                serde_json::json!({ "error": text })
            }
        });
        Ok((code, value))
    }
}

/// A 200 answer's JSON, every other status an error with the supervisor's `error` text.
fn answer(code: u16, value: serde_json::Value) -> Result<serde_json::Value, FleetError> {
    match code {
        200 => Ok(value),
        401 => Err(FleetError::Unauthorized),
        _ => Err(FleetError::Refused {
            code,
            message: value["error"]
                .as_str()
                .map_or_else(|| value.to_string(), str::to_string),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::answer;
    use crate::FleetError;
    use serde_json::json;

    #[test]
    fn answers_are_read_as_status_and_json() {
        let ok = answer(200, json!({"term": 3})).ok();
        assert_eq!(ok.and_then(|v| v["term"].as_u64()), Some(3));
        assert!(matches!(
            answer(401, serde_json::Value::Null),
            Err(FleetError::Unauthorized)
        ));
        match answer(409, json!({"error": "not leader"})) {
            Err(FleetError::Refused { code, message }) => {
                assert_eq!((code, message.as_str()), (409, "not leader"));
            }
            other => panic!("{other:?}"),
        }
    }

    /// Against a real server on port 0: hyper's client talks to it, a refusal carries the
    /// server's text, a server that closes without answering is an error, not a hang.
    #[tokio::test]
    async fn a_request_goes_over_a_real_socket() {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr").to_string();
        tokio::spawn(async move {
            for answer in [
                "HTTP/1.1 200 OK\r\nContent-Length: 11\r\n\r\n{\"term\": 7}",
                "HTTP/1.1 409 Conflict\r\nContent-Length: 24\r\n\r\n{\"error\": \"not leading\"}",
                "",
            ] {
                let Ok((mut s, _)) = listener.accept().await else {
                    return;
                };
                let mut buf = [0u8; 4096];
                let n = s.read(&mut buf).await.unwrap_or(0);
                assert!(String::from_utf8_lossy(&buf[..n]).contains("authorization: Bearer t"));
                let _ = s.write_all(answer.as_bytes()).await;
            }
        });
        let c = super::Client::new(addr, Some("t".into()));
        let v = c.call("GET", "/status", None).await.expect("200");
        assert_eq!(v["term"], 7);
        match c.call("POST", "/launch", Some(json!({}))).await {
            Err(FleetError::Refused { code: 409, message }) => assert_eq!(message, "not leading"),
            other => panic!("{other:?}"),
        }
        assert!(c.call("GET", "/status", None).await.is_err());
    }
}
