//! Event-driven wait loops: block on a WaitSet until a subscriber's producer notifies, a
//! deadline passes without a sample (silent producer), an interval ticks, or a termination
//! signal arrives. No busy spinning unless asked for: `poll_after_wake` polls for a bounded
//! time after each wake-up, trading CPU for the next sample's wake-up latency.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use knead_blocks::Block;

use crate::error::WaitError;
use crate::subscriber::Subscriber;

/// Something a [`WaitLoop`] can wait on.
pub trait Wakeable {
    /// The event listener to attach.
    fn wake_listener(&self) -> &Listener<ipc::Service>;
    /// True when data is waiting.
    fn pending(&self) -> bool;
}

impl<B: Block> Wakeable for Subscriber<B> {
    fn wake_listener(&self) -> &Listener<ipc::Service> {
        self.listener()
    }
    fn pending(&self) -> bool {
        self.has_samples()
    }
}

/// Why the loop's callback was called.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Subscriber `i` (in attach order) has data (its notifications are already drained).
    Data(usize),
    /// Subscriber `i` produced nothing within its deadline.
    Deadline(usize),
    /// The interval ticked.
    Tick,
}

/// What the callback wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep waiting.
    Continue,
    /// Leave the loop.
    Stop,
}

/// Why [`WaitLoop::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitExit {
    /// SIGTERM.
    Terminated,
    /// SIGINT.
    Interrupted,
    /// The callback returned [`Flow::Stop`].
    Stopped,
}

/// A wait loop over a set of subscribers.
///
/// ```no_run
/// use knead_bus::{BusNode, Flow, Wake, WaitLoop};
/// use knead_blocks::RobotState;
/// use core::time::Duration;
/// let node = BusNode::create("example").unwrap();
/// let states = node.subscriber::<RobotState>().create().unwrap();
/// let mut wait = WaitLoop::new();
/// let s = wait.attach_with_deadline(&states, Duration::from_millis(20));
/// wait.run(|wake| {
///     match wake {
///         Wake::Data(i) if i == s => { let _ = states.latest(); }
///         Wake::Deadline(_) => eprintln!("robot/state is silent"),
///         _ => {}
///     }
///     Flow::Continue
/// }).unwrap();
/// ```
#[derive(Default)]
pub struct WaitLoop<'a> {
    sources: Vec<(&'a dyn Wakeable, Option<Duration>)>,
    interval: Option<Duration>,
    poll_after_wake: Option<Duration>,
}

impl<'a> WaitLoop<'a> {
    /// An empty loop.
    pub fn new() -> Self {
        Self::default()
    }

    /// Waits on `source`; returns its index for [`Wake::Data`].
    pub fn attach(&mut self, source: &'a dyn Wakeable) -> usize {
        self.sources.push((source, None));
        self.sources.len() - 1
    }

    /// Waits on `source` and reports [`Wake::Deadline`] when it is silent for `deadline`.
    pub fn attach_with_deadline(&mut self, source: &'a dyn Wakeable, deadline: Duration) -> usize {
        self.sources.push((source, Some(deadline)));
        self.sources.len() - 1
    }

    /// Also wakes every `period` with [`Wake::Tick`].
    pub fn interval(mut self, period: Duration) -> Self {
        self.interval = Some(period);
        self
    }

    /// After each wake-up, keeps polling the sources for up to `budget` before blocking again.
    pub fn poll_after_wake(mut self, budget: Duration) -> Self {
        self.poll_after_wake = Some(budget);
        self
    }

    /// Runs until the callback stops or a termination signal arrives.
    pub fn run(&self, mut on_wake: impl FnMut(Wake) -> Flow) -> Result<WaitExit, WaitError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| WaitError::Setup(format!("{e:?}")))?;
        let mut guards = Vec::with_capacity(self.sources.len());
        for (source, deadline) in &self.sources {
            let guard = match deadline {
                Some(d) => waitset.attach_deadline(source.wake_listener(), *d),
                None => waitset.attach_notification(source.wake_listener()),
            }
            .map_err(|e| WaitError::Setup(format!("{e:?}")))?;
            guards.push(guard);
        }
        let tick = match self.interval {
            Some(p) => Some(
                waitset
                    .attach_interval(p)
                    .map_err(|e| WaitError::Setup(format!("{e:?}")))?,
            ),
            None => None,
        };
        let mut stopped = false;
        loop {
            let result = waitset
                .wait_and_process(|id| {
                    let mut flow = Flow::Continue;
                    if tick.as_ref().is_some_and(|t| id.has_event_from(t)) {
                        flow = on_wake(Wake::Tick);
                    }
                    for (i, guard) in guards.iter().enumerate() {
                        if flow == Flow::Stop {
                            break;
                        }
                        if id.has_event_from(guard) {
                            let _ = self.sources[i].0.wake_listener().try_wait(|_| {});
                            flow = on_wake(Wake::Data(i));
                        } else if id.has_missed_deadline(guard) {
                            flow = on_wake(Wake::Deadline(i));
                        }
                    }
                    if flow == Flow::Continue
                        && let Some(budget) = self.poll_after_wake
                    {
                        flow = self.poll(budget, &mut on_wake);
                    }
                    if flow == Flow::Stop {
                        stopped = true;
                        CallbackProgression::Stop
                    } else {
                        CallbackProgression::Continue
                    }
                })
                .map_err(|e| WaitError::Wait(format!("{e:?}")))?;
            return Ok(match result {
                WaitSetRunResult::TerminationRequest => WaitExit::Terminated,
                // Any signal interrupts the wait (SIGSTOP/SIGCONT, SIGCHLD, …): only SIGINT and
                // SIGTERM end it; for the others, wait again.
                WaitSetRunResult::Interrupt
                    if !stopped
                        && !iceoryx2_bb_posix::signal::SignalHandler::termination_requested() =>
                {
                    continue;
                }
                WaitSetRunResult::Interrupt => WaitExit::Interrupted,
                _ => WaitExit::Stopped,
            });
        }
    }

    fn poll(&self, budget: Duration, on_wake: &mut impl FnMut(Wake) -> Flow) -> Flow {
        let mut since = Instant::now();
        while since.elapsed() < budget {
            let mut any = false;
            for (i, (source, _)) in self.sources.iter().enumerate() {
                if source.pending() {
                    any = true;
                    let _ = source.wake_listener().try_wait(|_| {});
                    if on_wake(Wake::Data(i)) == Flow::Stop {
                        return Flow::Stop;
                    }
                }
            }
            if any {
                since = Instant::now();
            } else {
                core::hint::spin_loop();
            }
        }
        Flow::Continue
    }
}
