//! The live fleet map the admin server serves at `/`: one HTML page (inline CSS and JS, nothing
//! fetched from elsewhere) compiled into the binary, what it draws once ([`Arena`] at
//! `/map/arena`) and its live feed (`/events`, server-sent events).
//!
//! `/events` sends, in this order: one `status` event carrying `retry: 1000` (the browser
//! reconnects a second after losing the stream), the supervisor's recent events (`supervisor`,
//! a [`TimedEvent`] each, oldest first), then `status` ([`crate::status::FleetStatus`]) every
//! [`STATUS_PERIOD`] and every new `supervisor` event as it happens; a comment line when nothing
//! was sent for a second. The daemon loop owns the state: it answers [`AdminRequest::Watch`] with
//! the current status, its recent events and a receiver of [`LiveEvent`]s it publishes to.

use crate::admin::{self, AdminReply, AdminRequest, App};
use crate::admin_serve::Streaming;
use crate::daemon::TimedEvent;
use crate::status::FleetStatus;
use crate::supervisor::{Role, SupervisorConfig};
use axum::Router;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, Uri, header};
use axum::response::sse::{Event, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::broadcast;

/// The page, compiled in.
pub const INDEX_HTML: &str = include_str!("map/index.html");

/// How often `/events` sends the fleet's status (10 Hz).
pub const STATUS_PERIOD: Duration = Duration::from_millis(100);

/// How many of the supervisor's latest events a new stream starts with.
pub const RECENT_EVENTS: usize = 50;

/// What does not change during a run: what the map draws once (`GET /map/arena`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arena {
    /// `[mission] name`.
    pub name: String,
    /// The geofence `[x_min, y_min, x_max, y_max]` (VMAS units).
    pub bounds: [f64; 4],
    pub obstacles: Vec<laei_config::Obstacle>,
    /// Each UAV's goal in the fleet file, in fleet order.
    pub goals: Vec<FleetGoal>,
    pub uavs: Vec<u8>,
    /// Metres per VMAS unit.
    pub scale_m: f64,
    /// Compass bearing of VMAS `+y` (degrees clockwise from north).
    pub heading_deg: f64,
    /// UAV body radius (VMAS units).
    pub uav_radius: f64,
    pub goal_radius: f64,
    /// The fleet file's clearance from obstacle surfaces and neighbours (VMAS units).
    pub alpha_safe: f64,
    /// The supervisor serving the page: its system id and configured role.
    pub supervisor_id: u8,
    pub role: Role,
}

/// A fleet-file goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FleetGoal {
    pub uav: u8,
    pub pos: [f64; 2],
}

impl Arena {
    /// The arena of the fleet `cfg` was built from.
    pub fn of(cfg: &SupervisorConfig) -> Self {
        Self {
            name: cfg.mission_name.clone(),
            bounds: cfg.bounds,
            obstacles: cfg.obstacles.clone(),
            goals: cfg
                .uavs
                .iter()
                .map(|(uav, g)| FleetGoal {
                    uav: *uav,
                    pos: [g.x, g.y],
                })
                .collect(),
            uavs: cfg.uavs.iter().map(|(id, _)| *id).collect(),
            scale_m: cfg.frame.scale_m,
            heading_deg: cfg.frame.heading_deg,
            uav_radius: cfg.uav_radius,
            goal_radius: cfg.goal_radius,
            alpha_safe: cfg.base_eta.alpha_safe,
            supervisor_id: cfg.sysid,
            role: cfg.role,
        }
    }
}

/// What the daemon publishes to the map's streams (JSON, serialized once for all of them).
#[derive(Debug, Clone)]
pub enum LiveEvent {
    Status(Arc<str>),
    Supervisor(Arc<str>),
}

/// The daemon's answer to [`AdminRequest::Watch`].
#[derive(Debug)]
pub struct Watch {
    /// The fleet's status now (JSON).
    pub status: Arc<str>,
    /// The latest events (JSON), oldest first.
    pub recent: Vec<Arc<str>>,
    pub live: broadcast::Receiver<LiveEvent>,
}

/// The daemon's side of the feed: recent events and the channel to the streams.
#[derive(Debug)]
pub(crate) struct LiveFeed {
    tx: broadcast::Sender<LiveEvent>,
    recent: VecDeque<Arc<str>>,
    next_status: Duration,
}

impl LiveFeed {
    pub(crate) fn new() -> Self {
        Self {
            tx: broadcast::channel(64).0,
            recent: VecDeque::new(),
            next_status: Duration::ZERO,
        }
    }

    /// Keeps `e` and sends it to the open streams.
    pub(crate) fn event(&mut self, e: &TimedEvent) {
        let Ok(json) = serde_json::to_string(e) else {
            return;
        };
        let json: Arc<str> = json.into();
        if self.recent.len() == RECENT_EVENTS {
            self.recent.pop_front();
        }
        self.recent.push_back(json.clone());
        let _ = self.tx.send(LiveEvent::Supervisor(json));
    }

    /// Whether a status is to be sent at `now`: a stream is open and the period has passed.
    pub(crate) fn status_due(&self, now: Duration) -> bool {
        self.tx.receiver_count() > 0 && now >= self.next_status
    }

    pub(crate) fn status(&mut self, now: Duration, s: &FleetStatus) {
        self.next_status = now + STATUS_PERIOD;
        if let Ok(json) = serde_json::to_string(s) {
            let _ = self.tx.send(LiveEvent::Status(json.into()));
        }
    }

    pub(crate) fn watch(&self, s: &FleetStatus) -> Watch {
        Watch {
            status: serde_json::to_string(s).unwrap_or_default().into(),
            recent: self.recent.iter().cloned().collect(),
            live: self.tx.subscribe(),
        }
    }
}

/// The map's routes (merged into [`admin::router`]).
pub(crate) fn routes() -> Router<Arc<App>> {
    Router::new()
        .route("/", get(index))
        .route("/map/arena", get(arena))
        .route("/events", get(events))
}

async fn index() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            // The page loads nothing from anywhere; it talks to this supervisor and its peer.
            (
                header::CONTENT_SECURITY_POLICY,
                "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
                 img-src data:; connect-src 'self' http: https:; base-uri 'none'; \
                 form-action 'none'; frame-ancestors 'none'",
            ),
        ],
        INDEX_HTML,
    )
        .into_response()
}

async fn arena(State(a): State<Arc<App>>, h: HeaderMap, uri: Uri) -> Response {
    if !admin::authorized(&a, &h, Some(&uri)) {
        return admin::unauthorized();
    }
    match admin::forward(&a, AdminRequest::Arena).await {
        Ok(r) => admin::reply(r),
        Err(r) => r,
    }
}

async fn events(
    State(a): State<Arc<App>>,
    h: HeaderMap,
    uri: Uri,
    streaming: Option<Extension<Streaming>>,
) -> Response {
    if !admin::authorized(&a, &h, Some(&uri)) {
        return cors(&a, &h, admin::unauthorized());
    }
    // Served by admin_serve: the stream lives past the connection deadline while it is read.
    let ticket = match streaming {
        Some(Extension(s)) => match s.claim() {
            Some(t) => Some(t),
            None => {
                return cors(
                    &a,
                    &h,
                    admin::error(StatusCode::SERVICE_UNAVAILABLE, "too many event streams"),
                );
            }
        },
        None => None,
    };
    let w = match admin::forward(&a, AdminRequest::Watch).await {
        Ok(AdminReply::Watch(w)) => *w,
        Ok(AdminReply::Err(code, msg)) => {
            return cors(&a, &h, admin::reply(AdminReply::Err(code, msg)));
        }
        Ok(_) => {
            return cors(
                &a,
                &h,
                admin::error(StatusCode::SERVICE_UNAVAILABLE, "no live feed"),
            );
        }
        Err(r) => return cors(&a, &h, r),
    };
    let stream = event_stream(w).map(Ok::<_, Infallible>);
    let stream = match ticket {
        Some(t) => t.track(stream).boxed(),
        None => stream.boxed(),
    };
    cors(&a, &h, Sse::new(stream).into_response())
}

fn event_stream(w: Watch) -> impl futures_util::Stream<Item = Event> + Send + 'static {
    let first = Event::default()
        .retry(Duration::from_millis(1000))
        .event("status")
        .data(&*w.status);
    let recent = w
        .recent
        .into_iter()
        .map(|e| Event::default().event("supervisor").data(&*e));
    let live = futures_util::stream::unfold(w.live, |mut rx| async move {
        loop {
            match tokio::time::timeout(Duration::from_secs(1), rx.recv()).await {
                Ok(Ok(LiveEvent::Status(s))) => {
                    return Some((Event::default().event("status").data(&*s), rx));
                }
                Ok(Ok(LiveEvent::Supervisor(s))) => {
                    return Some((Event::default().event("supervisor").data(&*s), rx));
                }
                // A slow reader missed some: it gets the next status, which says it all.
                Ok(Err(broadcast::error::RecvError::Lagged(_))) => continue,
                // The daemon stopped: the stream ends and the browser reconnects (to the peer).
                Ok(Err(broadcast::error::RecvError::Closed)) => return None,
                Err(_) => return Some((Event::default().comment("idle"), rx)),
            }
        }
    });
    futures_util::stream::iter(std::iter::once(first).chain(recent)).chain(live)
}

/// Lets another origin read `r` (`/status` and `/events`, so the page served by one supervisor
/// can follow its peer): any origin when the API has a token (which it must then send), only a
/// loopback one (`http://127.0.0.1:…`, `http://localhost:…`, `http://[::1]:…`) when it has none,
/// so that no web site a browser visits can read the fleet from a tokenless loopback API.
pub(crate) fn cors(app: &App, h: &HeaderMap, mut r: Response) -> Response {
    let origin = h
        .get(header::ORIGIN)
        .filter(|o| app.token.is_some() || o.to_str().is_ok_and(loopback_origin));
    if let Some(o) = origin {
        r.headers_mut()
            .insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, o.clone());
    }
    r.headers_mut()
        .append(header::VARY, HeaderValue::from_static("origin"));
    r
}

fn loopback_origin(o: &str) -> bool {
    let Some(rest) = o.strip_prefix("http://") else {
        return false;
    };
    let host = match rest.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or(""),
        None => rest.split(':').next().unwrap_or(""),
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// An [`Arena`] as JSON (the daemon's answer to [`AdminRequest::Arena`]).
pub(crate) fn arena_json(cfg: &SupervisorConfig) -> serde_json::Value {
    serde_json::to_value(Arena::of(cfg)).unwrap_or(serde_json::Value::Null)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_origins_are_loopback() {
        for o in [
            "http://127.0.0.1:8751",
            "http://localhost:8750",
            "http://[::1]:8750",
            "http://127.0.0.1",
        ] {
            assert!(loopback_origin(o), "{o}");
        }
        for o in [
            "http://evil.example",
            "https://127.0.0.1:8750",
            "http://127.0.0.1.evil.example:80",
            "http://10.0.0.5:8750",
            "null",
        ] {
            assert!(!loopback_origin(o), "{o}");
        }
    }

    #[test]
    fn the_page_is_self_contained() {
        assert!(INDEX_HTML.contains("id=\"fleet-map\""));
        assert!(!INDEX_HTML.contains("http://") && !INDEX_HTML.contains("https://"));
        assert!(!INDEX_HTML.contains("<script src") && !INDEX_HTML.contains("<link rel=\"style"));
    }
}
