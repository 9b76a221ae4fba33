//! The iceoryx2 link of one process to one robot namespace: the node, the channels' ports
//! with the contract's QoS, and the hardening of the host around them.

use std::fmt::Debug;
use std::path::Path as FsPath;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::management_segment::{self, ManagementSegmentError};
use crate::runtime_dir::{RuntimeDir, RuntimeDirError};
use detour_core::config::ConfigError;
use detour_interface::exit::ExitCode;
use detour_interface::ipc::{CHANNELS, Channel, EVENT_QOS, IpcConfig, Payload};
use iceoryx2::config::Config as IceoryxConfig;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{DegradationAction, DegradationCause, DegradationFn, DegradationInfo};
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;

/// How long a real-time process lets iceoryx2 wait for one peer's shared memory to become
/// usable (iceoryx2's own default is 1 s): not at all. iceoryx2 retries every peer it could not
/// connect each time the peer list changes, inside `send` and `receive`, and any wait it is
/// allowed is at least a 1 ms tick: a peer coming and going beside unmappable ones (another
/// user's, a chmod-000 segment) would stall the loop at every change. With no wait such a
/// peer costs one failed `open` per change; a peer caught while still initialising its memory
/// is retried off the loop's thread ([`crate::peer_retry`]).
pub const REALTIME_PEER_TIMEOUT: Duration = Duration::ZERO;
/// How long set-up (node, services) keeps retrying when peers are still creating what it opens:
/// the patience iceoryx2 itself has by default.
const SETUP_PATIENCE: Duration = Duration::from_secs(1);

/// Why attaching to, or using, the channels failed. Each variant keeps iceoryx2's own error as
/// its `source`, so callers can match on it and logs show its message.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("invalid iceoryx2 {what} {value:?}: {source}")]
    Setting { what: &'static str, value: String, source: SemanticStringError },
    #[error("invalid service name {service:?}: {source}")]
    ServiceName { service: String, source: ServiceNameError },
    #[error("{0}; fix or unset it")]
    Environment(ConfigError),
    #[error(transparent)]
    RuntimeDir(#[from] RuntimeDirError),
    #[error(transparent)]
    ManagementSegment(#[from] ManagementSegmentError),
    #[error("cannot create the iceoryx2 node {name:?} under {root}: {source} (is the directory writable?)")]
    Node { name: String, root: String, source: NodeCreationFailure },
    #[error(
        "cannot open channel {service}: {source} (a peer with another Detour version or other settings may hold it; stop it, or use another --namespace)"
    )]
    Open { service: String, source: PublishSubscribeOpenOrCreateError },
    #[error("cannot open event {service}: {source}")]
    OpenEvent { service: String, source: EventOpenOrCreateError },
    #[error(
        "another controller owns the robot: {service} already has its one publisher; stop the other detourd or use another --namespace"
    )]
    Owned { service: String },
    #[error("cannot create a publisher on {service}: {source}")]
    Publisher { service: String, source: PublisherCreateError },
    #[error("cannot create a subscriber on {service}: {source}")]
    Subscriber { service: String, source: SubscriberCreateError },
    #[error("cannot create a notifier on {service}: {source}")]
    Notifier { service: String, source: NotifierCreateError },
    #[error("cannot create a listener on {service}: {source}")]
    Listener { service: String, source: ListenerCreateError },
    #[error(
        "cannot start the {name} thread: {source} (the process is out of threads or memory: raise its task limit, e.g. systemd's TasksMax= or `ulimit -u`, or free memory)"
    )]
    Thread { name: &'static str, source: std::io::Error },
    #[error("the {name} thread stopped before opening its port (see the panic message above)")]
    ThreadEnded { name: &'static str },
    #[error("no shared-memory sample to send on {service}: {source}")]
    Loan { service: String, source: LoanError },
    #[error("sending on {service} failed: {source}")]
    Send { service: String, source: SendError },
    #[error("receiving on {service} failed: {source}")]
    Receive { service: String, source: ReceiveError },
    #[error("waiting for a notification on {service} failed: {source}")]
    Wait { service: String, source: ListenerWaitError },
    #[error("waiting for a notification on {service} failed: {source}")]
    Poll { service: String, source: std::io::Error },
}

impl IpcError {
    /// The exit code a binary ends with when this error stops it.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            IpcError::Owned { .. } => ExitCode::Unavailable,
            IpcError::Environment(_) => ExitCode::Config,
            IpcError::RuntimeDir(_) | IpcError::ManagementSegment(_) => ExitCode::Insecure,
            _ => ExitCode::Software,
        }
    }
}

/// A process's attachment to one robot namespace.
pub struct Link {
    node: Node<ipc::Service>,
    namespace: String,
    config: IceoryxConfig,
    runtime_dir: RuntimeDir,
    /// The channels where a port could not connect a peer; recorded on real-time links only.
    failed: Arc<FailedConnections>,
    realtime: bool,
}

impl Link {
    /// Creates a node named `node_name` with the given root path and prefix, and removes the
    /// resources of dead nodes (e.g. a daemon killed with SIGKILL) before anything is opened.
    /// The runtime directory and iceoryx2's management segment are checked first (see
    /// [`crate::runtime_dir`] and [`crate::management_segment`]).
    pub fn attach(ipc: &IpcConfig, namespace: &str, node_name: &str) -> Result<Link, IpcError> {
        Self::attach_with_peer_timeout(ipc, namespace, node_name, SETUP_PATIENCE)
    }

    /// [`Link::attach`] for a real-time loop: iceoryx2 never waits for a peer's shared memory
    /// ([`REALTIME_PEER_TIMEOUT`]), including in the connection set-up it runs inside `receive`
    /// and `send` when the peer list changes. Set-up retries for as long as `attach` waits.
    /// Every peer its ports fail to connect is recorded in [`Link::failed_connections`], for a
    /// [`PeerRetry`](crate::peer_retry::PeerRetry) to retry off the loop's thread.
    pub fn attach_realtime(ipc: &IpcConfig, namespace: &str, node_name: &str) -> Result<Link, IpcError> {
        let link = Self::attach_with_peer_timeout(ipc, namespace, node_name, REALTIME_PEER_TIMEOUT)?;
        Ok(Link { realtime: true, ..link })
    }

    /// The channels where this real-time link's ports could not connect a peer (never any for
    /// a link of [`Link::attach`], whose ports wait iceoryx2's patience and log instead).
    pub fn failed_connections(&self) -> Arc<FailedConnections> {
        Arc::clone(&self.failed)
    }

    /// [`Link::attach`] at the root path and prefix given, whatever the environment says (a
    /// process that runs its peers in a sandbox of its own).
    pub fn attach_at(root: &str, prefix: &str, namespace: &str, node_name: &str) -> Result<Link, IpcError> {
        Self::open(root.to_owned(), prefix.to_owned(), namespace, node_name, SETUP_PATIENCE)
    }

    fn attach_with_peer_timeout(
        ipc: &IpcConfig,
        namespace: &str,
        node_name: &str,
        peer_timeout: Duration,
    ) -> Result<Link, IpcError> {
        let (root, prefix) = ipc.resolved().map_err(IpcError::Environment)?;
        Self::open(root, prefix, namespace, node_name, peer_timeout)
    }

    fn open(
        root: String,
        prefix: String,
        namespace: &str,
        node_name: &str,
        peer_timeout: Duration,
    ) -> Result<Link, IpcError> {
        // iceoryx2 logs through `tracing` (its "tracing" feature); it is chatty below warn.
        static LOG_LEVEL: std::sync::Once = std::sync::Once::new();
        LOG_LEVEL.call_once(|| set_log_level_from_env_or(LogLevel::Warn));
        let runtime_dir = RuntimeDir::secure(FsPath::new(&root))?;
        let mut config = IceoryxConfig::default();
        let root_path = iceoryx2::prelude::Path::new(root.as_bytes())
            .map_err(|source| IpcError::Setting { what: "root_path", value: root.clone(), source })?;
        config.global.set_root_path(&root_path);
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|source| IpcError::Setting {
            what: "prefix",
            value: prefix.clone(),
            source,
        })?;
        config.global.creation_timeout = peer_timeout;
        let name = NodeName::new(node_name).map_err(|source| IpcError::Setting {
            what: "node name",
            value: node_name.to_owned(),
            source,
        })?;
        management_segment::protect(&prefix)?;
        let create = || NodeBuilder::new().name(&name).config(&config).create::<ipc::Service>();
        let node = retry_setup(create, |e| *e == NodeCreationFailure::UnableToGenerateUniqueNodeId).or_else(
            |e| match e {
                // The node-id segment is unreadable: corrupt (another user may have written into
                // it before it was made private). Recreate it if no peer is alive.
                NodeCreationFailure::UnableToGenerateUniqueNodeId => {
                    management_segment::remove_corrupt(&prefix, alive_nodes(&config))?;
                    create().map_err(|e| IpcError::Node {
                        name: node_name.to_owned(),
                        root: root.clone(),
                        source: e,
                    })
                }
                source => Err(IpcError::Node { name: node_name.to_owned(), root: root.clone(), source }),
            },
        )?;
        management_segment::protect(&prefix)?;
        let link = Link {
            node,
            namespace: namespace.to_owned(),
            config,
            runtime_dir,
            failed: Arc::default(),
            realtime: false,
        };
        link.remove_dead_nodes();
        Ok(link)
    }

    /// The runtime directory this link's node and services live in, as checked at attach.
    pub fn runtime_dir(&self) -> &RuntimeDir {
        &self.runtime_dir
    }

    /// What a thread other than the link's own needs to check that this namespace's `channel`
    /// is still announced (see [`Announcement::verify`]).
    pub fn announcement(&self, channel: Channel) -> Result<Announcement, IpcError> {
        let service = channel.service_name(&self.namespace);
        let name = ServiceName::new(&service)
            .map_err(|source| IpcError::ServiceName { service: service.clone(), source })?;
        Ok(Announcement { config: self.config.clone(), service, name, runtime_dir: self.runtime_dir.clone() })
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// Removes what crashed processes left behind; returns how many dead nodes were cleaned.
    pub fn remove_dead_nodes(&self) -> usize {
        let mut cleaned = 0;
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                let id = *view.id();
                match view.try_remove_stale_resources() {
                    Ok(()) => {
                        cleaned += 1;
                        tracing::info!(node = ?id, "removed the resources of a dead iceoryx2 node");
                    }
                    Err(e) => {
                        tracing::warn!(node = ?id, error = ?e, "cannot remove the resources of a dead node")
                    }
                }
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            tracing::warn!(error = ?e, "cannot list iceoryx2 nodes to clean up dead ones");
        }
        cleaned
    }

    fn service<T: Payload>(
        &self,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError>
    {
        let service = T::CHANNEL.service_name(&self.namespace);
        let name = ServiceName::new(&service)
            .map_err(|source| IpcError::ServiceName { service: service.clone(), source })?;
        let qos = T::CHANNEL.qos();
        let open = || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(qos.max_publishers)
                .max_subscribers(qos.max_subscribers)
                .history_size(qos.history_size)
                .subscriber_max_buffer_size(qos.subscriber_buffer_size)
                .enable_safe_overflow(true)
                .open_or_create()
        };
        retry_setup(open, |_| true).map_err(|source| IpcError::Open { service, source })
    }

    /// The event service named `service`, with the contract's [`EVENT_QOS`].
    fn event_service(
        &self,
        service: String,
    ) -> Result<(iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, String), IpcError> {
        let service_name = ServiceName::new(&service)
            .map_err(|source| IpcError::ServiceName { service: service.clone(), source })?;
        let open = || {
            self.node
                .service_builder(&service_name)
                .event()
                .max_notifiers(EVENT_QOS.max_notifiers)
                .max_listeners(EVENT_QOS.max_listeners)
                .open_or_create()
        };
        let event = retry_setup(open, |_| true)
            .map_err(|source| IpcError::OpenEvent { service: service.clone(), source })?;
        Ok((event, service))
    }

    /// The sending end of the wake-up event `detour/<namespace>/<name>`, for readers that
    /// block instead of polling (used by the latency benchmark).
    pub fn notifier(&self, name: &str) -> Result<Notifier, IpcError> {
        self.notifier_at(format!("detour/{}/{name}", self.namespace))
    }

    /// The receiving end of the wake-up event `detour/<namespace>/<name>`.
    pub fn listener(&self, name: &str) -> Result<Listener, IpcError> {
        self.listener_at(format!("detour/{}/{name}", self.namespace))
    }

    /// The sending end of `channel`'s event ([`Channel::event_service_name`]): notify it after
    /// each send, and the daemon wakes for the sample instead of finding it at its next look.
    pub fn channel_notifier(&self, channel: Channel) -> Result<Notifier, IpcError> {
        self.notifier_at(channel.event_service_name(&self.namespace))
    }

    /// The receiving end of `channel`'s event.
    pub fn channel_listener(&self, channel: Channel) -> Result<Listener, IpcError> {
        self.listener_at(channel.event_service_name(&self.namespace))
    }

    fn notifier_at(&self, service: String) -> Result<Notifier, IpcError> {
        let (event, service) = self.event_service(service)?;
        let port = event
            .notifier_builder()
            .create()
            .map_err(|source| IpcError::Notifier { service: service.clone(), source })?;
        Ok(Notifier { port, service })
    }

    fn listener_at(&self, service: String) -> Result<Listener, IpcError> {
        let (event, service) = self.event_service(service)?;
        let port = event
            .listener_builder()
            .create()
            .map_err(|source| IpcError::Listener { service: service.clone(), source })?;
        Ok(Listener { port, service })
    }

    /// Records, on a real-time link, each peer a port of `channel` fails to connect: no log
    /// line and no allocation on the loop's thread, one atomic store. Other degradations (a
    /// corrupt connection), and every one on other links, iceoryx2 logs as a warning.
    fn degradation_handler(&self, channel: Channel) -> impl DegradationFn + 'static {
        let (failed, realtime) = (self.failed_connections(), self.realtime);
        move |cause: DegradationCause, _info: &DegradationInfo| match cause {
            DegradationCause::FailedToEstablishConnection if realtime => {
                failed.record(channel);
                DegradationAction::Ignore
            }
            _ => DegradationAction::Warn,
        }
    }

    pub fn publisher<T: Payload>(&self) -> Result<Publisher<T>, IpcError> {
        let service = T::CHANNEL.service_name(&self.namespace);
        let factory = self.service::<T>()?;
        let builder =
            factory.publisher_builder().set_degradation_handler(self.degradation_handler(T::CHANNEL));
        let port = builder.create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                IpcError::Owned { service: service.clone() }
            }
            source => IpcError::Publisher { service: service.clone(), source },
        })?;
        Ok(Publisher { port, service })
    }

    pub fn subscriber<T: Payload>(&self) -> Result<Subscriber<T>, IpcError> {
        let service = T::CHANNEL.service_name(&self.namespace);
        let port = self
            .service::<T>()?
            .subscriber_builder()
            .set_degradation_handler(self.degradation_handler(T::CHANNEL))
            .create()
            .map_err(|source| IpcError::Subscriber { service: service.clone(), source })?;
        Ok(Subscriber { port, service })
    }
}

/// The channels where a real-time link's ports could not connect a peer since the last
/// [`FailedConnections::take`]: set on the loop's thread, taken by [`crate::peer_retry`].
#[derive(Debug, Default)]
pub struct FailedConnections {
    channels: [AtomicBool; CHANNELS.len()],
}

impl FailedConnections {
    fn index(channel: Channel) -> usize {
        CHANNELS.iter().position(|c| *c == channel).expect("every channel is listed")
    }

    /// Notes that a port of `channel` could not connect a peer.
    pub fn record(&self, channel: Channel) {
        self.channels[Self::index(channel)].store(true, Ordering::Relaxed);
    }

    /// Whether a port of `channel` failed to connect a peer since the last call; clears it.
    pub fn take(&self, channel: Channel) -> bool {
        self.channels[Self::index(channel)].swap(false, Ordering::Relaxed)
    }
}

/// Calls `attempt` until it succeeds, fails with an error `transient` rejects, or
/// [`SETUP_PATIENCE`] has passed. With [`REALTIME_PEER_TIMEOUT`] a single attempt gives up
/// quickly on a peer still creating what it opens; set-up keeps the patience of iceoryx2's
/// default instead, so start races between peers end as they would with it.
fn retry_setup<T, E: Debug>(
    mut attempt: impl FnMut() -> Result<T, E>,
    transient: impl Fn(&E) -> bool,
) -> Result<T, E> {
    let start = Instant::now();
    loop {
        match attempt() {
            Ok(value) => return Ok(value),
            Err(e) if transient(&e) && start.elapsed() < SETUP_PATIENCE => {
                tracing::debug!(error = ?e, "iceoryx2 set-up step failed, retrying");
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(e),
        }
    }
}

/// How many nodes of the domain in `config` are alive.
fn alive_nodes(config: &IceoryxConfig) -> usize {
    let mut alive = 0;
    let listed = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!(error = ?e, "cannot list iceoryx2 nodes: counting none alive");
    }
    alive
}

/// A namespace's presence on the host, checkable from any thread: its runtime directory is the
/// one checked at attach and its service is still announced there. Once either is gone, peers
/// cannot find the service, and a second daemon could create it afresh.
#[derive(Debug, Clone)]
pub struct Announcement {
    config: IceoryxConfig,
    service: String,
    name: ServiceName,
    runtime_dir: RuntimeDir,
}

/// Why a namespace is no longer announced.
#[derive(Debug, thiserror::Error)]
pub enum AnnouncementError {
    #[error("{0}; fix or unset it")]
    Environment(ConfigError),
    #[error(transparent)]
    RuntimeDir(#[from] RuntimeDirError),
    #[error("the service {service} is no longer announced under {root} (its files were removed)")]
    Missing { service: String, root: String },
    #[error("cannot read the announcement of {service}: {source}")]
    Unreadable { service: String, source: iceoryx2::service::ServiceDetailsError },
}

impl Announcement {
    /// The runtime directory the namespace is announced in.
    pub fn root(&self) -> &std::path::Path {
        self.runtime_dir.path()
    }

    pub fn verify(&self) -> Result<(), AnnouncementError> {
        self.runtime_dir.verify()?;
        let pattern = iceoryx2::service::messaging_pattern::MessagingPattern::PublishSubscribe;
        match ipc::Service::does_exist(&self.name, &self.config, pattern) {
            Ok(true) => Ok(()),
            Ok(false) => Err(AnnouncementError::Missing {
                service: self.service.clone(),
                root: self.runtime_dir.path().display().to_string(),
            }),
            Err(source) => Err(AnnouncementError::Unreadable { service: self.service.clone(), source }),
        }
    }
}

/// The sending end of a channel.
pub struct Publisher<T: Payload> {
    port: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    service: String,
}

impl<T: Payload> Publisher<T> {
    /// Writes `value` into a loaned shared-memory sample and publishes it.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let sample = self
            .port
            .loan_uninit()
            .map_err(|source| IpcError::Loan { service: self.service.clone(), source })?;
        sample
            .write_payload(value)
            .send()
            .map(|_| ())
            .map_err(|source| IpcError::Send { service: self.service.clone(), source })
    }

    /// Connects subscribers that appeared since the last send, delivering them the history.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        if let Err(e) = self.port.update_connections() {
            tracing::debug!(service = %self.service, error = ?e, "update_connections failed");
        }
    }
}

/// The receiving end of a channel.
pub struct Subscriber<T: Payload> {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    service: String,
}

impl<T: Payload> Subscriber<T> {
    /// Hands every sample waiting in the port to `accept`, oldest first.
    pub fn drain(&self, mut accept: impl FnMut(T)) -> Result<(), IpcError> {
        while let Some(sample) = self.try_receive()? {
            accept(sample);
        }
        Ok(())
    }

    /// The oldest waiting sample, if any: one poll of the port.
    pub fn try_receive(&self) -> Result<Option<T>, IpcError> {
        match self.port.receive() {
            Ok(sample) => Ok(sample.map(|s| *s)),
            Err(source) => Err(IpcError::Receive { service: self.service.clone(), source }),
        }
    }

    /// The newest sample received since the last call, if any.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut newest = None;
        self.drain(|s| newest = Some(s))?;
        Ok(newest)
    }
}

/// The sending end of an event.
pub struct Notifier {
    port: iceoryx2::port::notifier::Notifier<ipc::Service>,
    service: String,
}

impl Notifier {
    /// Wakes the event's listeners. A failure is logged, not returned: a notification only
    /// hastens what the listener's own slow look finds anyway.
    pub fn notify(&self) {
        if let Err(error) = self.port.notify() {
            tracing::warn!(service = %self.service, %error, "cannot notify; the listener finds the sample at its next look");
        }
    }
}

/// The receiving end of an event.
pub struct Listener {
    port: iceoryx2::port::listener::Listener<ipc::Service>,
    service: String,
}

impl Listener {
    /// Sleeps until a notification arrives or `timeout` has passed (rounded up to the kernel's
    /// tick: a socket's `SO_RCVTIMEO`), then takes every waiting one; returns how many came.
    pub fn wait(&self, timeout: Duration) -> Result<u64, IpcError> {
        self.port
            .timed_wait(|_| (), timeout)
            .map_err(|source| IpcError::Wait { service: self.service.clone(), source })
    }

    /// Sleeps until a notification arrives or the absolute CLOCK_MONOTONIC time `deadline_ns`,
    /// whichever comes first, to the nanosecond (`ppoll` on the listener's socket; the timed
    /// [`Listener::wait`] and iceoryx2's WaitSet round to the tick or the millisecond). Takes
    /// the notifications that came; returns whether any did.
    #[allow(unsafe_code)]
    pub fn wait_until_ns(&self, deadline_ns: u64) -> Result<bool, IpcError> {
        let raw = self.port.file_descriptor();
        // SAFETY: the descriptor is the listener's socket, which stays open as long as the
        // listener (iceoryx2 never replaces it), and `self` is borrowed for the whole wait.
        let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(raw.native_handle()) };
        let readable = detour_rt::wait_readable_until_ns(fd, deadline_ns)
            .map_err(|source| IpcError::Poll { service: self.service.clone(), source })?;
        Ok(readable && self.take()? > 0)
    }

    /// Takes every waiting notification without sleeping; returns how many there were.
    pub fn take(&self) -> Result<u64, IpcError> {
        self.port.try_wait(|_| ()).map_err(|source| IpcError::Wait { service: self.service.clone(), source })
    }
}
