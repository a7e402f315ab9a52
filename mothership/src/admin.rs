//! The admin API (HTTP + JSON) the `laei fleet` console talks to. Loopback by default; bound
//! anywhere else it requires a bearer token. Requests go to the daemon loop over a channel and
//! are answered from the supervisor core, so the API never races the core.
//!
//! | method | path | body | answer |
//! | --- | --- | --- | --- |
//! | GET | `/status` | | [`FleetStatus`] |
//! | GET | `/goals` | | `{ "goals": { id: Goal } }` |
//! | POST | `/assign` | `{ "uav": 3, "x": 1.0, "y": 0.5 }` | `{ "ok": true, "epoch": n }` |
//! | POST | `/goals` | `{ "goals": [[x, y], …] }` | idem |
//! | POST | `/fail` | `{ "uav": 3 }` | idem |
//! | POST | `/reinstate` | `{ "uav": 3 }` | idem (400 unless it is failed and reports healthy) |
//! | POST | `/params` | `{ "uav": 3 (or omitted: all), "eta": { "v_max": 0.25, … } }` | idem |
//! | POST | `/command` | `{ "uav": 3 (or omitted), "command": "start" \| "hold" \| "land" \| "rtl" }` | idem |
//! | POST | `/launch` | `{ "uavs": [1, 3] (or omitted: all), "force": false }` | `{ "ok": true, "sent": [ids], "seq": { id: n }, "held": { id: "why" } }` |
//! | GET | `/` | | the fleet map page ([`crate::map`]) |
//! | GET | `/map/arena` | | [`crate::map::Arena`] |
//! | GET | `/events` | | server-sent events: `status` ([`FleetStatus`]) at 10 Hz, `supervisor` (a [`crate::daemon::TimedEvent`]) |
//!
//! Errors: 400 with `{ "error": "…" }` naming the bad field or value; 401 without the token;
//! 409 from a supervisor in standby (it names the active one's term).
//!
//! The token goes in `Authorization: Bearer …`; the GET endpoints `/status`, `/map/arena` and
//! `/events` also take it as `?token=…` (a browser's `EventSource` cannot send headers). `/` needs
//! none: the page asks for the token itself. `/status` and `/events` answer other origins (CORS)
//! so a map served by one supervisor can follow its peer: any origin when a token is set, only
//! loopback origins when none is.

use crate::status::FleetStatus;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use std::sync::Arc;
use tokio::sync::{mpsc, oneshot};

/// A request for the daemon loop.
#[derive(Debug)]
pub enum AdminRequest {
    Status,
    Goals,
    Assign {
        uav: u8,
        x: f64,
        y: f64,
    },
    SetGoals {
        goals: Vec<[f64; 2]>,
    },
    Fail {
        uav: u8,
    },
    Reinstate {
        uav: u8,
    },
    Params {
        uav: Option<u8>,
        eta: EtaPatch,
    },
    Command {
        uav: Option<u8>,
        command: String,
    },
    Launch {
        uavs: Option<Vec<u8>>,
        force: bool,
    },
    /// What the map draws once: [`crate::map::Arena`].
    Arena,
    /// A live feed for the map: answered with [`AdminReply::Watch`].
    Watch,
}

/// Some or all η entries.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EtaPatch {
    pub alpha_safe: Option<f64>,
    pub alpha_avoid: Option<f64>,
    pub v_max: Option<f64>,
    pub tau_comm: Option<f64>,
    pub tau_reassign: Option<f64>,
    pub rho_recover: Option<f64>,
}

/// The daemon's answer: a JSON body or an error with its HTTP status.
#[derive(Debug)]
pub enum AdminReply {
    Ok(serde_json::Value),
    Err(u16, String),
    /// The answer to [`AdminRequest::Watch`].
    Watch(Box<crate::map::Watch>),
}

type Tx = mpsc::Sender<(AdminRequest, oneshot::Sender<AdminReply>)>;

#[derive(Debug)]
pub(crate) struct App {
    tx: Tx,
    pub(crate) token: Option<String>,
}

pub(crate) fn error(code: StatusCode, msg: impl Into<String>) -> Response {
    (code, Json(serde_json::json!({ "error": msg.into() }))).into_response()
}

/// Whether the request carries the token (when one is set): as a bearer header, or as
/// `?token=` in `uri` when that is allowed (`None`: not).
pub(crate) fn authorized(app: &App, headers: &HeaderMap, uri: Option<&Uri>) -> bool {
    let Some(token) = &app.token else {
        return true;
    };
    let header = headers
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .is_some_and(|t| constant_time_eq(t.as_bytes(), token.as_bytes()));
    header
        || uri
            .and_then(|u| query_param(u.query()?, "token"))
            .is_some_and(|t| constant_time_eq(t.as_bytes(), token.as_bytes()))
}

pub(crate) fn unauthorized() -> Response {
    error(StatusCode::UNAUTHORIZED, "missing or wrong bearer token")
}

/// Sends `req` to the daemon loop and waits for its answer.
pub(crate) async fn forward(app: &App, req: AdminRequest) -> Result<AdminReply, Response> {
    let (tx, rx) = oneshot::channel();
    if app.tx.send((req, tx)).await.is_err() {
        return Err(error(
            StatusCode::SERVICE_UNAVAILABLE,
            "the supervisor is shutting down",
        ));
    }
    rx.await.map_err(|_| {
        error(
            StatusCode::SERVICE_UNAVAILABLE,
            "no answer from the supervisor",
        )
    })
}

/// The HTTP answer for a daemon's reply.
pub(crate) fn reply(r: AdminReply) -> Response {
    match r {
        AdminReply::Ok(v) => Json(v).into_response(),
        AdminReply::Err(code, msg) => error(
            StatusCode::from_u16(code).unwrap_or(StatusCode::BAD_REQUEST),
            msg,
        ),
        AdminReply::Watch(_) => error(StatusCode::INTERNAL_SERVER_ERROR, "unexpected answer"),
    }
}

async fn ask(app: &App, headers: &HeaderMap, req: AdminRequest) -> Response {
    if !authorized(app, headers, None) {
        return unauthorized();
    }
    match forward(app, req).await {
        Ok(r) => reply(r),
        Err(r) => r,
    }
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The value of `name` in a query string, percent-decoded (`+` is a space).
pub(crate) fn query_param(query: &str, name: &str) -> Option<String> {
    let raw = query
        .split('&')
        .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('='))?;
    let b = raw.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                let hex = std::str::from_utf8(&b[i + 1..i + 3]).ok()?;
                out.push(u8::from_str_radix(hex, 16).ok()?);
                i += 2;
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8(out).ok()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AssignBody {
    uav: u8,
    x: f64,
    y: f64,
}
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalsBody {
    goals: Vec<[f64; 2]>,
}
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct UavBody {
    uav: u8,
}
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamsBody {
    uav: Option<u8>,
    eta: EtaPatch,
}
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CommandBody {
    uav: Option<u8>,
    command: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LaunchBody {
    #[serde(default)]
    uavs: Option<Vec<u8>>,
    #[serde(default)]
    force: bool,
}

type Body<T> = Result<Json<T>, axum::extract::rejection::JsonRejection>;

fn bad<T>(b: Body<T>) -> Result<T, Response> {
    b.map(|Json(v)| v)
        .map_err(|e| error(StatusCode::BAD_REQUEST, e.body_text()))
}

/// The router; requests are forwarded over `tx`.
pub fn router(tx: Tx, token: Option<String>) -> Router {
    let app = Arc::new(App { tx, token });
    Router::new()
        .route(
            "/status",
            get(
                |State(a): State<Arc<App>>, h: HeaderMap, uri: Uri| async move {
                    let r = if authorized(&a, &h, Some(&uri)) {
                        match forward(&a, AdminRequest::Status).await {
                            Ok(r) => reply(r),
                            Err(r) => r,
                        }
                    } else {
                        unauthorized()
                    };
                    crate::map::cors(&a, &h, r)
                },
            ),
        )
        .route(
            "/goals",
            get(|State(a): State<Arc<App>>, h: HeaderMap| async move {
                ask(&a, &h, AdminRequest::Goals).await
            })
            .post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<GoalsBody>| async move {
                    match bad(b) {
                        Ok(b) => ask(&a, &h, AdminRequest::SetGoals { goals: b.goals }).await,
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/assign",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<AssignBody>| async move {
                    match bad(b) {
                        Ok(b) => {
                            ask(
                                &a,
                                &h,
                                AdminRequest::Assign {
                                    uav: b.uav,
                                    x: b.x,
                                    y: b.y,
                                },
                            )
                            .await
                        }
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/fail",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<UavBody>| async move {
                    match bad(b) {
                        Ok(b) => ask(&a, &h, AdminRequest::Fail { uav: b.uav }).await,
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/reinstate",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<UavBody>| async move {
                    match bad(b) {
                        Ok(b) => ask(&a, &h, AdminRequest::Reinstate { uav: b.uav }).await,
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/params",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<ParamsBody>| async move {
                    match bad(b) {
                        Ok(b) => {
                            ask(
                                &a,
                                &h,
                                AdminRequest::Params {
                                    uav: b.uav,
                                    eta: b.eta,
                                },
                            )
                            .await
                        }
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/command",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<CommandBody>| async move {
                    match bad(b) {
                        Ok(b) => {
                            ask(
                                &a,
                                &h,
                                AdminRequest::Command {
                                    uav: b.uav,
                                    command: b.command,
                                },
                            )
                            .await
                        }
                        Err(r) => r,
                    }
                },
            ),
        )
        .route(
            "/launch",
            post(
                |State(a): State<Arc<App>>, h: HeaderMap, b: Body<LaunchBody>| async move {
                    match bad(b) {
                        Ok(b) => {
                            ask(
                                &a,
                                &h,
                                AdminRequest::Launch {
                                    uavs: b.uavs,
                                    force: b.force,
                                },
                            )
                            .await
                        }
                        Err(r) => r,
                    }
                },
            ),
        )
        .merge(crate::map::routes())
        .with_state(app)
}

/// Shown by `status` so a script can tell what it talks to.
pub fn status_json(s: &FleetStatus) -> serde_json::Value {
    serde_json::to_value(s).unwrap_or(serde_json::Value::Null)
}
