// SPDX-License-Identifier: MPL-2.0
// changeevents' MQTT publisher (rumqttc). The streaming thread only appends to a bounded queue.
// A publisher thread hands the queue to the client while it is connected, and keeps what it
// handed until the broker acknowledges it; a connection thread drives the client's event loop
// and reconnects (a second apart) while the broker is down or gone. A connection lost puts
// what was not acknowledged back at the front of the queue, so an outage loses nothing the
// queue can hold (a message may reach the broker twice: QoS 1 is at least once). When the
// queue is full the oldest message is dropped and counted, so what is published after an
// outage is the latest. `<prefix>/available` is `online` (retained) first on each
// connection, `offline` as the last will, and `offline` (Frigate's layout: `stopped`) when
// the element stops. Every retained message is kept (the last of each topic) and published
// again on each new connection, so that a broker that restarted without its store gets the
// states, the last snapshot and the discovery configs back. The connection thread also takes
// the commands (`detect/set`, `snapshot/set`): it sets flags the streaming thread reads, and
// echoes the detection's state at once.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gst::glib;
use gst::prelude::*;
use rumqttc::{
    AsyncClient, ConnectionError, Event, EventLoop, LastWill, MqttOptions, Outgoing, Packet, QoS,
};

/// Messages waiting for the broker: events, snapshots and states of a few hundred events.
pub const QUEUE: usize = 256;
/// Messages handed to the client and not yet acknowledged, at most: the client's own queue.
const IN_FLIGHT: usize = 16;
/// How long a stop waits for the queue to reach the broker, and then for its last word.
const DRAIN: Duration = Duration::from_secs(5);
const OFFLINE_ACK: Duration = Duration::from_secs(1);
const RETRY: Duration = Duration::from_secs(1);
/// Snapshots are a few hundred KB; rumqttc's default bound is 10 KB.
const MAX_PACKET: usize = 16 << 20;

/// Where the broker is: `mqtt://HOST[:PORT]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Broker {
    pub host: String,
    pub port: u16,
}

impl Broker {
    pub fn parse(url: &str) -> Result<Broker, String> {
        let rest = url
            .strip_prefix("mqtt://")
            .or_else(|| url.strip_prefix("tcp://"))
            .ok_or_else(|| {
                if url.starts_with("mqtts://") || url.starts_with("ssl://") {
                    "TLS brokers (mqtts://) are not supported yet".to_string()
                } else {
                    "it does not start with mqtt://".to_string()
                }
            })?;
        let rest = rest.trim_end_matches('/');
        let (host, port) = match rest.rsplit_once(':') {
            Some((h, p)) if !h.ends_with(']') || h.starts_with('[') => (
                h,
                p.parse::<u16>()
                    .ok()
                    .filter(|&p| p > 0)
                    .ok_or_else(|| format!("the port \"{p}\" is not a number from 1 to 65535"))?,
            ),
            _ => (rest, 1883),
        };
        let host = host.trim_start_matches('[').trim_end_matches(']');
        if host.is_empty() || host.contains('/') || host.contains('@') {
            return Err(format!("\"{host}\" is not a host name or address"));
        }
        Ok(Broker {
            host: host.into(),
            port,
        })
    }
}

/// One message for the broker.
#[derive(Clone)]
pub struct Message {
    pub topic: String,
    pub payload: Vec<u8>,
    pub retain: bool,
}

/// A client id of its own for each publisher of the process: a broker drops a connection when
/// another comes with the same id, so two elements that shared one would take turns.
pub fn client_id(camera: &str) -> String {
    static STARTED: AtomicU64 = AtomicU64::new(0);
    let n = STARTED.fetch_add(1, Ordering::Relaxed);
    format!("novelty-{camera}-{}-{n}", std::process::id())
}

#[derive(Default)]
struct Queue {
    /// Not yet handed to the client, oldest first.
    waiting: VecDeque<Message>,
    /// The last retained message of each topic, in the order the topics were first published.
    retained: Vec<Message>,
    /// Connected before: the next connection publishes `retained` again.
    was_connected: bool,
    /// Handed to the client and not yet acknowledged, in the order handed: a broker
    /// acknowledges QoS 1 publishes in the order it received them (MQTT 3.1.1, 4.6).
    in_flight: VecDeque<Message>,
    connected: bool,
    closed: bool,
}

impl Queue {
    /// Drops the oldest waiting past `QUEUE`; how many.
    fn trim(&mut self) -> u64 {
        let over = self.waiting.len().saturating_sub(QUEUE);
        self.waiting.drain(..over);
        over as u64
    }

    /// What the client held unacknowledged is gone with its session (a clean session, which
    /// rumqttc does not resume), so it waits again, in order, before the rest. How many the
    /// queue had to drop for it.
    fn requeue(&mut self) -> u64 {
        while let Some(m) = self.in_flight.pop_back() {
            self.waiting.push_front(m);
        }
        self.trim()
    }

    /// Connected: `online` is the first message of the connection; on a connection after the
    /// first, the retained messages follow, each that no newer one waits for.
    fn connect(&mut self, online: &Message) -> u64 {
        let dropped = self.requeue();
        self.waiting.retain(|m| m.topic != online.topic);
        if std::mem::replace(&mut self.was_connected, true) {
            let again: Vec<Message> = self
                .retained
                .iter()
                .filter(|r| self.waiting.iter().all(|m| m.topic != r.topic))
                .cloned()
                .collect();
            for m in again.into_iter().rev() {
                self.waiting.push_front(m);
            }
        }
        self.waiting.push_front(online.clone());
        self.connected = true;
        dropped
    }

    /// Keeps `m` as its topic's retained message.
    fn keep_retained(&mut self, m: &Message) {
        match self.retained.iter_mut().find(|r| r.topic == m.topic) {
            Some(r) => *r = m.clone(),
            None => self.retained.push(m.clone()),
        }
    }

    fn lose(&mut self) -> u64 {
        self.connected = false;
        self.requeue()
    }
}

struct Shared {
    queue: Mutex<Queue>,
    /// The queue or the connection changed.
    ready: Condvar,
    dropped: AtomicU64,
    /// When the element stopped; set once the publisher thread is done.
    stopped_at: Mutex<Option<Instant>>,
}

impl Shared {
    fn queue(&self) -> MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn drop_count(&self, n: u64) {
        self.dropped.fetch_add(n, Ordering::Relaxed);
    }

    /// Waits for a change, until `until` if given.
    fn wait<'a>(&self, q: MutexGuard<'a, Queue>, until: Option<Instant>) -> MutexGuard<'a, Queue> {
        match until {
            Some(until) => {
                let left = until.saturating_duration_since(Instant::now());
                self.ready
                    .wait_timeout(q, left)
                    .unwrap_or_else(PoisonError::into_inner)
                    .0
            }
            None => self.ready.wait(q).unwrap_or_else(PoisonError::into_inner),
        }
    }
}

/// What the broker can ask of the element, as the streaming thread reads it.
pub struct Commands {
    /// Events are raised (`detect/set` `ON`), or not (`OFF`): the element's `detect`.
    pub detect: Arc<AtomicBool>,
    /// A snapshot of the next frame is asked for (`snapshot/set`).
    pub snapshot_due: Arc<AtomicBool>,
    pub detect_set: String,
    pub detect_state: String,
    pub snapshot_set: String,
}

impl Commands {
    /// The detection's state, as echoed (retained).
    pub fn detect_state(&self) -> Message {
        Message {
            topic: self.detect_state.clone(),
            payload: if self.detect.load(Ordering::Relaxed) {
                "ON"
            } else {
                "OFF"
            }
            .into(),
            retain: true,
        }
    }
}

pub struct Publisher {
    shared: Arc<Shared>,
    publisher: Option<JoinHandle<()>>,
    connection: Option<JoinHandle<()>>,
}

impl Publisher {
    /// Starts the threads; `stopped` is said on `PREFIX/available` when the element stops
    /// (`offline` stays the last will); `element` hears (a warning once an outage) when the broker cannot
    /// be reached.
    pub fn start(
        broker: &Broker,
        client_id: &str,
        prefix: &str,
        stopped: &str,
        commands: Arc<Commands>,
        element: glib::WeakRef<super::ChangeEvents>,
    ) -> Result<Publisher, String> {
        let available = format!("{prefix}/available");
        let mut options = MqttOptions::new(client_id, broker.host.clone(), broker.port);
        options
            .set_keep_alive(Duration::from_secs(15))
            .set_max_packet_size(MAX_PACKET, MAX_PACKET)
            .set_last_will(LastWill::new(
                available.clone(),
                "offline",
                QoS::AtLeastOnce,
                true,
            ));
        let (client, eventloop) = AsyncClient::new(options, IN_FLIGHT);
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue::default()),
            ready: Condvar::new(),
            dropped: AtomicU64::new(0),
            stopped_at: Mutex::new(None),
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| e.to_string())?;
        let message = |payload: &str| Message {
            topic: available.clone(),
            payload: payload.into(),
            retain: true,
        };
        let connection = {
            let (s, online) = (shared.clone(), message("online"));
            let where_ = format!("{}:{}", broker.host, broker.port);
            let link = Link {
                client: client.clone(),
                commands,
                element,
            };
            std::thread::Builder::new()
                .name("changeevents-mqtt".into())
                .spawn(move || {
                    runtime.block_on(drive(&s, eventloop, &online, &link, &where_));
                })
                .map_err(|e| e.to_string())?
        };
        let publisher = {
            let (s, offline) = (shared.clone(), message(stopped));
            std::thread::Builder::new()
                .name("changeevents-mqtt-publish".into())
                .spawn(move || publish(&s, &client, offline))
                .map_err(|e| e.to_string())?
        };
        Ok(Publisher {
            shared,
            publisher: Some(publisher),
            connection: Some(connection),
        })
    }

    /// A handle that queues messages, for the snapshot thread.
    pub fn sender(&self) -> Sender {
        Sender(self.shared.clone())
    }

    pub fn send(&self, message: Message) {
        Sender(self.shared.clone()).send(message)
    }

    /// Messages dropped: the queue full, or still waiting when the element stopped.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Sends what is queued (for at most `DRAIN`), says it stopped, disconnects.
    pub fn stop(&mut self) {
        self.shared.queue().closed = true;
        self.shared.ready.notify_all();
        if let Some(t) = self.publisher.take() {
            let _ = t.join();
        }
        *self
            .shared
            .stopped_at
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = Some(Instant::now());
        if let Some(t) = self.connection.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Publisher {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The publisher thread: hands the queue to the client while it is connected, at most
/// `IN_FLIGHT` unacknowledged; once closed, drains it for `DRAIN` at most, then says
/// `stopped` and disconnects.
fn publish(s: &Shared, client: &AsyncClient, stopped: Message) {
    let mut q = s.queue();
    let mut deadline = None;
    loop {
        if q.closed && deadline.is_none() {
            deadline = Some(Instant::now() + DRAIN);
        }
        let sent = q.waiting.is_empty() && q.in_flight.is_empty();
        if q.closed && (sent || deadline.is_some_and(|d| Instant::now() >= d)) {
            break;
        }
        if q.connected
            && q.in_flight.len() < IN_FLIGHT
            && let Some(m) = q.waiting.pop_front()
        {
            // The client refuses an invalid topic as it refuses a full queue: retried, it
            // would hold every message behind it. The element checks its names at start;
            // this keeps the queue moving whatever gets here.
            if !rumqttc::valid_topic(&m.topic) {
                s.drop_count(1);
                continue;
            }
            match client.try_publish(
                m.topic.clone(),
                QoS::AtLeastOnce,
                m.retain,
                m.payload.clone(),
            ) {
                Ok(()) => q.in_flight.push_back(m),
                Err(_) => {
                    // The client's own queue still holds what a lost connection left in it.
                    q.waiting.push_front(m);
                    q = s.wait(q, Some(Instant::now() + Duration::from_millis(10)));
                }
            }
            continue;
        }
        q = s.wait(q, deadline);
    }
    let left = q.waiting.len() as u64;
    q.waiting.clear();
    s.drop_count(left);
    if q.connected
        && client
            .try_publish(
                stopped.topic.clone(),
                QoS::AtLeastOnce,
                true,
                stopped.payload.clone(),
            )
            .is_ok()
    {
        q.in_flight.push_back(stopped);
        let until = Instant::now() + OFFLINE_ACK;
        while q.connected && !q.in_flight.is_empty() && Instant::now() < until {
            q = s.wait(q, Some(until));
        }
    }
    drop(q);
    let _ = client.try_disconnect();
}

/// What the connection thread speaks to: the client (to subscribe), the commands it sets, the
/// element it warns.
struct Link {
    client: AsyncClient,
    commands: Arc<Commands>,
    element: glib::WeakRef<super::ChangeEvents>,
}

impl Link {
    /// A command from the broker: sets what the streaming thread reads; the detection's state
    /// is echoed at once. A payload that is not one is warned about, and changes nothing.
    fn command(&self, s: &Arc<Shared>, topic: &str, payload: &[u8]) {
        let c = &self.commands;
        if topic == c.snapshot_set {
            c.snapshot_due.store(true, Ordering::Relaxed);
            return;
        }
        if topic != c.detect_set {
            return;
        }
        let said = String::from_utf8_lossy(payload);
        let on = match said.trim().to_ascii_uppercase().as_str() {
            "ON" => true,
            "OFF" => false,
            _ => {
                if let Some(element) = self.element.upgrade() {
                    gst::element_warning!(
                        element,
                        gst::StreamError::Format,
                        (
                            "Ignoring \"{}\" on {}: give ON or OFF",
                            said.escape_debug(),
                            topic
                        )
                    );
                }
                return;
            }
        };
        c.detect.store(on, Ordering::Relaxed);
        Sender(Arc::clone(s)).send(c.detect_state());
        if let Some(element) = self.element.upgrade() {
            element.notify("detect");
        }
    }
}

/// The connection thread: drives the client's event loop, reconnecting `RETRY` apart, and
/// subscribes to the commands on each connection (a clean session keeps no subscription).
async fn drive(
    s: &Arc<Shared>,
    mut eventloop: EventLoop,
    online: &Message,
    link: &Link,
    where_: &str,
) {
    let element = &link.element;
    let mut warned = false;
    loop {
        let connected = s.queue().connected;
        let event = tokio::select! {
            event = eventloop.poll() => event,
            () = stopped(s, connected) => break,
        };
        match event {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                warned = false;
                let dropped = s.queue().connect(online);
                s.drop_count(dropped);
                s.ready.notify_all();
                for topic in [&link.commands.detect_set, &link.commands.snapshot_set] {
                    let _ = link.client.try_subscribe(topic.as_str(), QoS::AtLeastOnce);
                }
            }
            Ok(Event::Incoming(Packet::Publish(p))) => link.command(s, &p.topic, &p.payload),
            Ok(Event::Incoming(Packet::PubAck(_))) => {
                s.queue().in_flight.pop_front();
                s.ready.notify_all();
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) | Err(ConnectionError::RequestsDone) => {
                break;
            }
            Ok(_) => {}
            Err(e) => {
                let dropped = s.queue().lose();
                s.drop_count(dropped);
                s.ready.notify_all();
                if !std::mem::replace(&mut warned, true)
                    && let Some(element) = element.upgrade()
                {
                    gst::element_warning!(
                        element,
                        gst::ResourceError::OpenReadWrite,
                        (
                            "Cannot reach the MQTT broker at {}: {}; retrying every second, \
                             events queue meanwhile (the oldest dropped past {})",
                            where_,
                            e,
                            QUEUE
                        )
                    );
                }
                tokio::select! {
                    () = tokio::time::sleep(RETRY) => {}
                    () = stopped(s, false) => break,
                }
            }
        }
    }
}

/// Resolves once the element has stopped: at once when not connected (the connection being
/// attempted or awaited is given up), and `OFFLINE_ACK` later when connected, time for the
/// disconnection the publisher asked for to go out. Only then is a poll cut short: one cut
/// while connected can lose what it was sending.
async fn stopped(s: &Shared, connected: bool) {
    loop {
        let at = *s.stopped_at.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(at) = at {
            if connected {
                tokio::time::sleep_until((at + OFFLINE_ACK).into()).await;
            }
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Queues messages for a `Publisher`.
#[derive(Clone)]
pub struct Sender(Arc<Shared>);

impl Sender {
    /// Queues `message` without waiting; the oldest waiting is dropped when the queue is full.
    pub fn send(&self, message: Message) {
        let mut q = self.0.queue();
        if q.closed {
            return;
        }
        if message.retain {
            q.keep_retained(&message);
        }
        q.waiting.push_back(message);
        let dropped = q.trim();
        drop(q);
        self.0.drop_count(dropped);
        self.0.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(topic: &str, payload: &str) -> Message {
        Message {
            topic: topic.into(),
            payload: payload.into(),
            retain: false,
        }
    }

    fn payloads(q: &VecDeque<Message>) -> Vec<String> {
        q.iter()
            .map(|m| String::from_utf8(m.payload.clone()).unwrap())
            .collect()
    }

    #[test]
    fn a_lost_connection_sends_again_what_was_not_acknowledged_first_and_in_order() {
        let online = message("n/available", "online");
        let mut q = Queue::default();
        assert_eq!(q.connect(&online), 0);
        assert!(q.connected);
        q.waiting.pop_front();
        q.in_flight.push_back(online.clone());
        for p in ["a", "b"] {
            q.in_flight.push_back(message("n/c/events", p));
        }
        for p in ["c", "d"] {
            q.waiting.push_back(message("n/c/events", p));
        }
        // The broker acknowledged `online`, then the connection went.
        q.in_flight.pop_front();
        assert_eq!(q.lose(), 0);
        assert!(!q.connected && q.in_flight.is_empty());
        assert_eq!(payloads(&q.waiting), ["a", "b", "c", "d"]);
        // Back: `online` first, once.
        q.waiting.push_back(online.clone());
        assert_eq!(q.connect(&online), 0);
        assert_eq!(payloads(&q.waiting), ["online", "a", "b", "c", "d"]);
    }

    #[test]
    fn what_is_sent_again_drops_the_oldest_past_the_bound_and_counts_them() {
        let mut q = Queue::default();
        for k in 0..QUEUE {
            q.waiting.push_back(message("n/c/events", &format!("w{k}")));
        }
        for k in 0..3 {
            q.in_flight
                .push_back(message("n/c/events", &format!("f{k}")));
        }
        assert_eq!(q.lose(), 3);
        assert_eq!(q.waiting.len(), QUEUE);
        assert_eq!(payloads(&q.waiting)[0], "w0");
    }

    #[test]
    fn client_ids_differ_within_a_process() {
        assert_ne!(client_id("door"), client_id("door"));
        assert!(client_id("door").starts_with("novelty-door-"));
    }

    #[test]
    fn broker_urls() {
        let ok = |u: &str, h: &str, p: u16| {
            assert_eq!(
                Broker::parse(u),
                Ok(Broker {
                    host: h.into(),
                    port: p
                })
            )
        };
        ok("mqtt://127.0.0.1:1883", "127.0.0.1", 1883);
        ok("mqtt://broker.local", "broker.local", 1883);
        ok("mqtt://broker:18830/", "broker", 18830);
        ok("tcp://[::1]:1884", "::1", 1884);
        for (bad, says) in [
            ("127.0.0.1:1883", "mqtt://"),
            ("http://x", "mqtt://"),
            ("mqtts://x", "TLS"),
            ("mqtt://x:0", "port"),
            ("mqtt://x:99999", "port"),
            ("mqtt://", "host"),
            ("mqtt://user@x", "host"),
        ] {
            let e = Broker::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
