// SPDX-License-Identifier: MPL-2.0
// changeevents' MQTT publisher (rumqttc). The streaming thread only appends to a bounded queue;
// a publisher thread hands the queue to the client, and a connection thread drives the
// client's event loop, reconnecting (a second apart) while the broker is down or gone. When
// the queue is full the oldest message is dropped and counted, so what is published after an
// outage is the latest. `<prefix>/available` is `online` (retained) on each connection, and
// `offline` as the last will and when the element stops.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gst::glib;
use rumqttc::{Client, Event, LastWill, MqttOptions, Packet, QoS, RecvTimeoutError};

/// Messages waiting for the broker: events, snapshots and states of a few hundred events.
pub const QUEUE: usize = 256;
/// How long a stop waits for the queue to reach the broker, and then for `offline`.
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
pub struct Message {
    pub topic: String,
    pub payload: Vec<u8>,
    pub retain: bool,
}

#[derive(Default)]
struct Queue {
    items: VecDeque<Message>,
    closed: bool,
}

struct Shared {
    queue: Mutex<Queue>,
    ready: Condvar,
    dropped: AtomicU64,
    stop: AtomicBool,
    connected: AtomicBool,
    /// Set by `stop`: from then on the publisher has `DRAIN` to send what is queued.
    closing: AtomicBool,
    /// Publishes handed to the client, and acknowledged by the broker: a stop disconnects
    /// once they meet (or its time is up), not with publishes still in the client.
    handed: AtomicU64,
    acked: AtomicU64,
}

pub struct Publisher {
    shared: Arc<Shared>,
    publisher: Option<JoinHandle<()>>,
    connection: Option<JoinHandle<()>>,
}

impl Publisher {
    /// Starts the threads; `element` hears (a warning once an outage) when the broker cannot
    /// be reached.
    pub fn start(
        broker: &Broker,
        client_id: &str,
        prefix: &str,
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
        let (client, mut connection) = Client::new(options, 16);
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue::default()),
            ready: Condvar::new(),
            dropped: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            connected: AtomicBool::new(false),
            closing: AtomicBool::new(false),
            handed: AtomicU64::new(0),
            acked: AtomicU64::new(0),
        });

        let s = shared.clone();
        let where_ = format!("{}:{}", broker.host, broker.port);
        let connection = std::thread::Builder::new()
            .name("changeevents-mqtt".into())
            .spawn(move || {
                let mut warned = false;
                let mut stopped_at = None;
                loop {
                    // Stopped: the disconnection is awaited a moment, not for ever (a broker
                    // that takes nothing more).
                    if s.stop.load(Ordering::Relaxed)
                        && stopped_at.get_or_insert_with(Instant::now).elapsed() > DRAIN
                    {
                        break;
                    }
                    match connection.recv_timeout(Duration::from_millis(250)) {
                        Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => {
                            s.connected.store(true, Ordering::Relaxed);
                            warned = false;
                            // First in the queue: the client's own may be full of events.
                            s.queue.lock().unwrap().items.push_front(Message {
                                topic: available.clone(),
                                payload: b"online".to_vec(),
                                retain: true,
                            });
                            s.ready.notify_all();
                        }
                        Ok(Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect))) => break,
                        Ok(Ok(Event::Incoming(Packet::PubAck(_)))) => {
                            s.acked.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(Ok(_)) => {}
                        Ok(Err(e)) => {
                            s.connected.store(false, Ordering::Relaxed);
                            if s.stop.load(Ordering::Relaxed) {
                                break;
                            }
                            if !std::mem::replace(&mut warned, true)
                                && let Some(element) = element.upgrade()
                            {
                                gst::element_warning!(
                                    element,
                                    gst::ResourceError::OpenReadWrite,
                                    (
                                        "Cannot reach the MQTT broker at {}: {}; retrying every \
                                         second, events queue meanwhile (the oldest dropped \
                                         past {})",
                                        where_,
                                        e,
                                        QUEUE
                                    )
                                );
                            }
                            sleep_unless(&s.stop, RETRY);
                        }
                        Err(RecvTimeoutError::Timeout) => {
                            if s.stop.load(Ordering::Relaxed)
                                && !s.connected.load(Ordering::Relaxed)
                            {
                                break;
                            }
                        }
                        Err(RecvTimeoutError::Disconnected) => break,
                    }
                }
            })
            .map_err(|e| e.to_string())?;

        let (s, c) = (shared.clone(), client);
        let offline = format!("{prefix}/available");
        let publisher = std::thread::Builder::new()
            .name("changeevents-mqtt-publish".into())
            .spawn(move || {
                let mut deadline = None;
                // Once the stop began, the time left to send what is queued.
                let out_of_time = |deadline: &mut Option<Instant>| {
                    if s.closing.load(Ordering::Relaxed) && deadline.is_none() {
                        *deadline = Some(Instant::now() + DRAIN);
                    }
                    deadline.is_some_and(|d| Instant::now() >= d)
                };
                loop {
                    let message = {
                        let mut q = s.queue.lock().unwrap();
                        loop {
                            if let Some(m) = q.items.pop_front() {
                                break Some(m);
                            }
                            if q.closed {
                                break None;
                            }
                            q = s.ready.wait(q).unwrap();
                        }
                    };
                    let Some(m) = message else { break };
                    // The client refuses an invalid topic as it refuses a full queue: retried,
                    // it would hold every message behind it. The element checks its names at
                    // start; this keeps the queue moving whatever gets here.
                    if !rumqttc::valid_topic(&m.topic) {
                        s.dropped.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    // The client's own queue is small; while it is full (the broker slow or
                    // away) wait, unless the stop's time is up.
                    let mut m = Some(m);
                    while let Some(msg) = m.take() {
                        match c.try_publish(
                            msg.topic.clone(),
                            QoS::AtLeastOnce,
                            msg.retain,
                            msg.payload.clone(),
                        ) {
                            Ok(()) => {
                                s.handed.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(_) if out_of_time(&mut deadline) => {
                                s.dropped.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(_) => {
                                std::thread::sleep(Duration::from_millis(10));
                                m = Some(msg);
                            }
                        }
                    }
                    if out_of_time(&mut deadline) {
                        let mut q = s.queue.lock().unwrap();
                        s.dropped.fetch_add(q.items.len() as u64, Ordering::Relaxed);
                        q.items.clear();
                    }
                }
                let all_acked = |until: Instant| {
                    while s.connected.load(Ordering::Relaxed)
                        && s.acked.load(Ordering::Relaxed) < s.handed.load(Ordering::Relaxed)
                        && Instant::now() < until
                    {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                };
                all_acked(deadline.unwrap_or_else(|| Instant::now() + DRAIN));
                if s.connected.load(Ordering::Relaxed)
                    && c.try_publish(offline, QoS::AtLeastOnce, true, "offline")
                        .is_ok()
                {
                    s.handed.fetch_add(1, Ordering::Relaxed);
                    all_acked(Instant::now() + OFFLINE_ACK);
                }
                let _ = c.try_disconnect();
            })
            .map_err(|e| e.to_string())?;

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

    /// Sends what is queued (for at most a couple of seconds), says `offline`, disconnects.
    pub fn stop(&mut self) {
        self.shared.closing.store(true, Ordering::Relaxed);
        self.shared.queue.lock().unwrap().closed = true;
        self.shared.ready.notify_all();
        if let Some(t) = self.publisher.take() {
            let _ = t.join();
        }
        self.shared.stop.store(true, Ordering::Relaxed);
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

/// Queues messages for a `Publisher`.
#[derive(Clone)]
pub struct Sender(Arc<Shared>);

impl Sender {
    /// Queues `message` without waiting; the oldest waiting is dropped when the queue is full.
    pub fn send(&self, message: Message) {
        let mut q = self.0.queue.lock().unwrap();
        if q.closed {
            return;
        }
        if q.items.len() >= QUEUE {
            q.items.pop_front();
            self.0.dropped.fetch_add(1, Ordering::Relaxed);
        }
        q.items.push_back(message);
        drop(q);
        self.0.ready.notify_one();
    }
}

fn sleep_unless(stop: &AtomicBool, total: Duration) {
    let end = Instant::now() + total;
    while Instant::now() < end && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
