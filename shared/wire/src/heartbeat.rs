//! A stage's heartbeat: a thread with a node of its own notifies the run's heartbeat service every
//! [`HEARTBEAT_PERIOD`] while the main thread is alive, and stops when the main thread has been
//! inside a tick without using CPU time for [`HUNG_AFTER`] (see [`crate::stage`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::error::{Result, WireError};
use crate::payload::StageId;
use crate::service::{OpenMode, RunId, Svc, open_heartbeat, retry_open};

/// Period of a stage's heartbeat.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// A main thread inside a tick that has used no CPU time for this long is hung: no more beats.
pub const HUNG_AFTER: Duration = Duration::from_millis(150);

/// What the heartbeat thread knows of the main thread: whether it computes, and its CPU clock.
pub(crate) struct MainThread {
    busy: Arc<AtomicBool>,
    clock: Option<libc::clockid_t>,
}

impl MainThread {
    /// The calling thread.
    pub(crate) fn current(busy: Arc<AtomicBool>) -> Self {
        let mut clock: libc::clockid_t = 0;
        // SAFETY: pthread_self is always valid for the calling thread; the call writes `clock`.
        let ok = unsafe { libc::pthread_getcpuclockid(libc::pthread_self(), &mut clock) } == 0;
        Self {
            busy,
            clock: ok.then_some(clock),
        }
    }

    /// CPU time the thread has used (None: unknown; then it is never judged hung).
    fn cpu_time(&self) -> Option<Duration> {
        let clock = self.clock?;
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `clock` came from pthread_getcpuclockid for a thread that outlives this one
        // (the main thread joins the heartbeat before it ends); the call writes `ts`.
        (unsafe { libc::clock_gettime(clock, &mut ts) } == 0)
            .then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
    }
}

/// Tells a hung main thread from a working one, one heartbeat period at a time.
#[derive(Default)]
struct HangWatch {
    /// Since when the main thread has been busy without using CPU, and its CPU time then.
    idle_busy: Option<(Instant, Duration)>,
}

impl HangWatch {
    /// True when the main thread is busy and has used no CPU time for [`HUNG_AFTER`].
    fn hung(&mut self, main: &MainThread) -> bool {
        let (true, Some(cpu)) = (main.busy.load(Ordering::Relaxed), main.cpu_time()) else {
            self.idle_busy = None;
            return false;
        };
        match self.idle_busy {
            Some((since, at)) if at == cpu => since.elapsed() >= HUNG_AFTER,
            _ => {
                self.idle_busy = Some((Instant::now(), cpu));
                false
            }
        }
    }
}

pub(crate) fn spawn_heartbeat(
    run: RunId,
    stage: StageId,
    cfg: Config,
    stop: Arc<AtomicBool>,
    main: MainThread,
) -> Result<std::thread::JoinHandle<()>> {
    let (tx, rx) = std::sync::mpsc::channel::<Result<()>>();
    let handle = std::thread::Builder::new()
        .name("heartbeat".into())
        .spawn(move || {
            let setup = (|| -> Result<_> {
                let name = format!("{}-heartbeat", stage.name());
                let node_name = NodeName::new(&name).map_err(|e| WireError::Name {
                    name: name.clone(),
                    problem: format!("{e:?}"),
                })?;
                let node = NodeBuilder::new()
                    .name(&node_name)
                    .config(&cfg)
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<Svc>()
                    .map_err(|e| WireError::Node {
                        node: name,
                        problem: format!("{e:?}"),
                    })?;
                let hb = retry_open("heartbeat", || {
                    open_heartbeat(&node, run, OpenMode::OpenOnly)
                })?;
                let n = hb.notifier(stage)?;
                Ok((node, hb, n))
            })();
            let (_node, _hb, notifier) = match setup {
                Ok(v) => {
                    let _ = tx.send(Ok(()));
                    v
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
            };
            let mut watch = HangWatch::default();
            while !stop.load(Ordering::Relaxed) {
                if !watch.hung(&main) {
                    let _ = notifier.notify();
                }
                std::thread::sleep(HEARTBEAT_PERIOD);
            }
        })
        .map_err(|e| WireError::Node {
            node: "heartbeat".into(),
            problem: e.to_string(),
        })?;
    match rx.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(WireError::Node {
            node: "heartbeat".into(),
            problem: "thread ended during set-up".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `work` on a thread marked busy and asks a watch about it after `wait`.
    fn judged_hung(work: fn(Arc<AtomicBool>), wait: Duration) -> bool {
        let busy = Arc::new(AtomicBool::new(true));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (b, s) = (busy.clone(), stop.clone());
        let t = std::thread::spawn(move || {
            tx.send(MainThread::current(b.clone())).unwrap();
            while !s.load(Ordering::Relaxed) {
                work(b.clone());
            }
        });
        let main = rx.recv().unwrap();
        let mut watch = HangWatch::default();
        let start = Instant::now();
        let mut hung = false;
        while start.elapsed() < wait {
            hung = watch.hung(&main);
            std::thread::sleep(HEARTBEAT_PERIOD / 4);
        }
        stop.store(true, Ordering::Relaxed);
        t.join().unwrap();
        hung
    }

    #[test]
    fn a_busy_thread_that_uses_no_cpu_is_hung() {
        let blocked = |_| std::thread::sleep(HUNG_AFTER * 3);
        assert!(judged_hung(blocked, HUNG_AFTER * 2));
    }

    #[test]
    fn a_computing_thread_is_not_hung() {
        let spin = |_| {
            let t = Instant::now();
            while t.elapsed() < Duration::from_millis(5) {
                std::hint::black_box(t.elapsed());
            }
        };
        assert!(!judged_hung(spin, HUNG_AFTER * 2));
    }

    #[test]
    fn a_waiting_thread_is_not_hung() {
        let waiting = |b: Arc<AtomicBool>| {
            b.store(false, Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(!judged_hung(waiting, HUNG_AFTER * 2));
    }
}
