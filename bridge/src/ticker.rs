//! The setpoint clock. On Linux it is a periodic kernel timer (`timerfd`) that the reactor waits
//! on like a socket: one wake-up per period, at the period. tokio's own interval sits on a timer
//! wheel of 1 ms slots whose coarser levels fire early and re-arm, which at 50 Hz cost a quarter
//! more wake-ups than ticks; on a companion computer each wake-up is most of the bridge's CPU.
//! Elsewhere it is tokio's interval.
//!
//! Missed periods are skipped, not replayed: after a stall the next tick is the next period
//! boundary, and [`Ticker::tick`] returns the boundary it is for (the loop's latency is measured
//! from it).

use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug)]
pub struct Ticker {
    period: Duration,
    first: Instant,
    clock: Clock,
}

#[cfg(target_os = "linux")]
type Clock = linux::TimerClock;
#[cfg(not(target_os = "linux"))]
type Clock = tokio::time::Interval;

impl Ticker {
    /// A clock ticking every `period` (> 0), first one period from now. Must be called inside a
    /// tokio runtime with IO enabled.
    pub fn new(period: Duration) -> std::io::Result<Self> {
        let period = period.max(Duration::from_micros(100));
        let first = Instant::now() + period;
        #[cfg(target_os = "linux")]
        let clock = linux::TimerClock::new(period)?;
        #[cfg(not(target_os = "linux"))]
        let clock = {
            let mut i = tokio::time::interval_at(first, period);
            i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            i
        };
        Ok(Self {
            period,
            first,
            clock,
        })
    }

    /// Waits for the next period boundary; returns the boundary (the latest one passed, after a
    /// stall). A failing timer is an error, never a busy loop.
    pub async fn tick(&mut self) -> std::io::Result<Instant> {
        #[cfg(target_os = "linux")]
        self.clock.wait().await?;
        #[cfg(not(target_os = "linux"))]
        self.clock.tick().await;
        Ok(self.boundary(Instant::now()))
    }

    /// The latest period boundary at or before `now` (the first one if `now` is earlier).
    fn boundary(&self, now: Instant) -> Instant {
        let since = now.saturating_duration_since(self.first);
        let periods = since.as_nanos() / self.period.as_nanos().max(1);
        let periods = u32::try_from(periods).unwrap_or(u32::MAX);
        self.first + self.period.saturating_mul(periods)
    }
}

#[cfg(target_os = "linux")]
mod linux {
    use nix::sys::time::TimeSpec;
    use nix::sys::timerfd::{ClockId, Expiration, TimerFd, TimerFlags, TimerSetTimeFlags};
    use std::os::fd::{AsFd, AsRawFd, RawFd};
    use std::time::Duration;
    use tokio::io::unix::AsyncFd;

    #[derive(Debug)]
    struct Fd(TimerFd);

    impl AsRawFd for Fd {
        fn as_raw_fd(&self) -> RawFd {
            self.0.as_fd().as_raw_fd()
        }
    }

    #[derive(Debug)]
    pub struct TimerClock(AsyncFd<Fd>);

    impl TimerClock {
        pub fn new(period: Duration) -> std::io::Result<Self> {
            let fd = TimerFd::new(
                ClockId::CLOCK_MONOTONIC,
                TimerFlags::TFD_NONBLOCK | TimerFlags::TFD_CLOEXEC,
            )?;
            let every = TimeSpec::from_duration(period);
            fd.set(
                Expiration::IntervalDelayed(every, every),
                TimerSetTimeFlags::empty(),
            )?;
            // tokio deprecates its safe constructors in favour of an `unsafe fn register` (the
            // workspace forbids unsafe code). Its condition holds here: `Fd` owns the timer, and
            // its `as_raw_fd` names that one open descriptor for as long as the AsyncFd lives.
            #[allow(deprecated)]
            let fd = AsyncFd::new(Fd(fd))?;
            Ok(Self(fd))
        }

        /// Until the timer has expired at least once since the last wait (reading it re-arms the
        /// readiness; the number of expirations is not needed).
        pub async fn wait(&self) -> std::io::Result<()> {
            loop {
                let mut ready = self.0.readable().await?;
                match ready.try_io(|fd| fd.get_ref().0.wait().map_err(std::io::Error::from)) {
                    Ok(result) => {
                        // One read takes every expiration: the timer is not readable again until
                        // the next one, so the next wait need not find that out with a read.
                        ready.clear_ready();
                        return result;
                    }
                    Err(_would_block) => continue,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_boundary_is_the_latest_period_start_passed() {
        {
            let t = Ticker::new(Duration::from_millis(20)).expect("timer");
            let f = t.first;
            assert_eq!(t.boundary(f - Duration::from_millis(5)), f);
            assert_eq!(t.boundary(f), f);
            assert_eq!(t.boundary(f + Duration::from_millis(19)), f);
            assert_eq!(
                t.boundary(f + Duration::from_millis(45)),
                f + Duration::from_millis(40)
            );
        }
    }

    #[tokio::test]
    async fn it_ticks_once_per_period_and_skips_what_a_stall_missed() {
        {
            let period = Duration::from_millis(5);
            let mut t = Ticker::new(period).expect("timer");
            let a = t.tick().await.expect("tick");
            let b = t.tick().await.expect("tick");
            assert!(b > a, "each tick is a later boundary");
            assert_eq!((b - a).as_nanos() % period.as_nanos(), 0);
            // A stall of several periods: the next tick is at once and names the latest boundary.
            std::thread::sleep(period * 4);
            let c = t.tick().await.expect("tick");
            assert!(c - b >= period * 3, "{:?} after {:?}", c - b, period);
            assert_eq!((c - t.first).as_nanos() % period.as_nanos(), 0);
            // The missed expirations were consumed with that tick, not replayed one by one.
            let d = t.tick().await.expect("tick");
            assert!(d > c, "no burst of replayed ticks after the stall");
        }
    }
}
