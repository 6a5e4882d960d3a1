//! Live leader motion: another process (a user's controller) publishes each step's leader
//! displacement, and the coordinator of a scene with `motion = { kind = "live" }` waits for it.
//!
//! The service is a publish-subscribe service of [`LiveCmd`] named by the user (default
//! [`DEFAULT_SERVICE`]), plus an event service `<name>/wake` the publisher notifies after each
//! command, so the coordinator blocks instead of spinning. Commands may arrive early and in any
//! order across sets; the coordinator takes them in step order. A history of
//! [`HISTORY`] commands lets a coordinator that starts late still see the latest ones.

use crate::transport::LinkError;
use crate::wire::LiveCmd;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The live service's name when the scene or command line names none.
pub const DEFAULT_SERVICE: &str = "swarm/live";
/// Commands a late subscriber still receives.
pub const HISTORY: usize = 64;
/// Commands buffered per subscriber.
const BUFFER: usize = 1024;

type Svc = ipc::Service;
type LiveService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, LiveCmd, ()>;
type WakeService = iceoryx2::service::port_factory::event::PortFactory<Svc>;

fn err(context: impl Into<String>, e: impl std::fmt::Debug) -> LinkError {
    LinkError::transport(context, format!("{e:?}"))
}

fn open(name: &str, role: &str) -> Result<(Node<Svc>, LiveService, WakeService), LinkError> {
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .create::<Svc>()
        .map_err(|e| err(format!("{role}: creating a node"), e))?;
    let svc_name =
        ServiceName::new(name).map_err(|e| err(format!("live service name {name:?}"), e))?;
    let wake_name = format!("{name}/wake");
    let wake = ServiceName::new(&wake_name)
        .map_err(|e| err(format!("live service name {wake_name:?}"), e))?;
    let pubsub = node
        .service_builder(&svc_name)
        .publish_subscribe::<LiveCmd>()
        .max_publishers(8)
        .max_subscribers(8)
        .max_nodes(16)
        .history_size(HISTORY)
        .subscriber_max_buffer_size(BUFFER)
        .subscriber_max_borrowed_samples(4)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| err(format!("{role}: opening the live service {name}"), e))?;
    let event = node
        .service_builder(&wake)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| {
            err(
                format!("{role}: opening the live wake-up service {wake_name}"),
                e,
            )
        })?;
    Ok((node, pubsub, event))
}

/// The coordinator's end: waits for each step's displacement of each live set.
pub struct LiveSource {
    name: String,
    _node: Node<Svc>,
    subscriber: Subscriber<Svc, LiveCmd, ()>,
    listener: Listener<Svc>,
    pending: BTreeMap<(u64, u32), [f64; 2]>,
}

impl std::fmt::Debug for LiveSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSource")
            .field("service", &self.name)
            .field("pending", &self.pending.len())
            .finish()
    }
}

impl LiveSource {
    /// Subscribes to the live service `name` (creating it if no controller has yet).
    pub fn open(name: &str) -> Result<LiveSource, LinkError> {
        let (node, pubsub, event) = open(name, "coordinator")?;
        let subscriber = pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| err(format!("subscribing to {name}"), e))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| err(format!("listening on {name}/wake"), e))?;
        Ok(LiveSource {
            name: name.to_string(),
            _node: node,
            subscriber,
            listener,
            pending: BTreeMap::new(),
        })
    }

    /// The service's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    fn drain(&mut self, from: u64) -> Result<(), LinkError> {
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| err(format!("receiving from {}", self.name), e))?
        {
            let c = *sample.payload();
            // Commands for steps already computed (a history replay) are of no use.
            if c.step >= from {
                self.pending.insert((c.step, c.set), [c.dx, c.dy]);
            }
        }
        Ok(())
    }

    /// Leader set `set`'s displacement for `step`, waiting at most `timeout` for it.
    pub fn displacement(
        &mut self,
        step: u64,
        set: u32,
        timeout: Duration,
    ) -> Result<[f64; 2], LinkError> {
        let started = Instant::now();
        loop {
            self.drain(step)?;
            if let Some(d) = self.pending.remove(&(step, set)) {
                if !d[0].is_finite() || !d[1].is_finite() {
                    return Err(LinkError::transport(
                        format!("live service {}", self.name),
                        format!(
                            "step {step}, set {set}: displacement ({}, {}) is not finite",
                            d[0], d[1]
                        ),
                    ));
                }
                // Older leftovers can never be used.
                self.pending.retain(|&(m, _), _| m >= step);
                return Ok(d);
            }
            let waited = started.elapsed();
            if waited >= timeout {
                return Err(LinkError::PeerLost {
                    peer: format!("the live controller on {}", self.name),
                    what: format!("the displacement of leader set {set} for step {step}"),
                    waited,
                });
            }
            let slice = (timeout - waited).min(Duration::from_millis(100));
            match self.listener.timed_wait(|_| {}, slice) {
                Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(err(format!("waiting on {}/wake", self.name), e)),
            }
        }
    }
}

/// A controller's end: publishes displacements (used by the example controller and tests).
pub struct LivePublisher {
    name: String,
    _node: Node<Svc>,
    service: LiveService,
    publisher: Publisher<Svc, LiveCmd, ()>,
    notifier: Notifier<Svc>,
}

impl std::fmt::Debug for LivePublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LivePublisher")
            .field("service", &self.name)
            .finish()
    }
}

impl LivePublisher {
    /// Opens (or creates) the live service `name` for publishing.
    pub fn open(name: &str) -> Result<LivePublisher, LinkError> {
        let (node, service, event) = open(name, "controller")?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| err(format!("publishing on {name}"), e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| err(format!("notifying on {name}/wake"), e))?;
        Ok(LivePublisher {
            name: name.to_string(),
            _node: node,
            service,
            publisher,
            notifier,
        })
    }

    /// Waits until at least one subscriber (a coordinator) is attached, at most `timeout`.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> Result<bool, LinkError> {
        let started = Instant::now();
        while started.elapsed() < timeout {
            if self.service.dynamic_config().number_of_subscribers() > 0 {
                self.publisher
                    .update_connections()
                    .map_err(|e| err("connecting", e))?;
                return Ok(true);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(false)
    }

    /// Publishes set `set`'s displacement `(dx, dy)` (lattice units) for `step`.
    pub fn send(&self, step: u64, set: u32, dx: f64, dy: f64) -> Result<(), LinkError> {
        let _ = self.publisher.update_connections();
        self.publisher
            .send_copy(LiveCmd {
                step,
                set,
                reserved: 0,
                dx,
                dy,
            })
            .map_err(|e| err(format!("publishing on {}", self.name), e))?;
        self.notifier
            .notify()
            .map_err(|e| err(format!("notifying on {}/wake", self.name), e))?;
        Ok(())
    }
}
