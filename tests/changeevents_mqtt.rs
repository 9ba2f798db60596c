// SPDX-License-Identifier: MPL-2.0
// changeevents over MQTT, against a real broker: Debian's mosquitto, started on a loopback
// port for each test (scripts/setup installs it). A subscriber records every message; the
// element's events, state, availability and snapshots are asserted in order. Also: the broker
// stopped mid-stream and started again, a broker that never answers, and a wrong URL.

mod common;

use std::net::TcpListener;
use std::process::{Child, Command};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::events::{Frame, alarm, buffer, incident, quiet};
use gst::prelude::*;
use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A mosquitto on 127.0.0.1:`port`, killed when dropped.
struct Mosquitto {
    child: Child,
    _dir: tempdir::Dir,
}

mod tempdir {
    pub struct Dir(pub std::path::PathBuf);
    impl Dir {
        pub fn new(name: &str) -> Dir {
            static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
            let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let dir = std::env::temp_dir().join(format!("{name}-{}-{n}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            Dir(dir)
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl Mosquitto {
    fn start(port: u16) -> Mosquitto {
        Mosquitto::start_with(port, "persistence false\n")
    }

    /// One that keeps its sessions and their queued messages in `db` across a restart (saved
    /// when it is stopped with `stop`).
    fn start_keeping(port: u16, db: &std::path::Path) -> Mosquitto {
        Mosquitto::start_with(
            port,
            &format!("persistence true\npersistence_location {}/\n", db.display()),
        )
    }

    fn start_with(port: u16, persistence: &str) -> Mosquitto {
        let dir = tempdir::Dir::new(&format!("novelty-mqtt-{port}"));
        let conf = dir.0.join("mosquitto.conf");
        std::fs::write(
            &conf,
            format!("listener {port} 127.0.0.1\nallow_anonymous true\n{persistence}"),
        )
        .unwrap();
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(&conf)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot run mosquitto ({e}): install it (scripts/setup does)")
            });
        let start = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "mosquitto did not start"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Mosquitto { child, _dir: dir }
    }

    /// Stopped as a service is stopped (SIGTERM): it closes its connections and saves what it
    /// keeps.
    fn stop(mut self) {
        let pid = libc::pid_t::try_from(self.child.id()).unwrap();
        // SAFETY: kill(2) with the pid of our own child, which has not been waited for.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
        self.child.wait().unwrap();
    }
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[derive(Clone, Debug)]
struct Received {
    topic: String,
    payload: Vec<u8>,
    retain: bool,
    qos: QoS,
}

/// Records every message on `novelty/#`, subscribing again after each reconnection.
/// Persistent, its session outlives a disconnection: the broker keeps its messages meanwhile.
struct Subscriber {
    received: Arc<Mutex<Vec<Received>>>,
    subscribed: Arc<Mutex<u32>>,
}

impl Subscriber {
    fn start(port: u16) -> Subscriber {
        Subscriber::start_with(port, "test-sub", true)
    }

    fn start_persistent(port: u16) -> Subscriber {
        Subscriber::start_with(port, "test-persistent-sub", false)
    }

    fn start_with(port: u16, name: &str, clean_session: bool) -> Subscriber {
        Subscriber::start_on(port, name, clean_session, "novelty/#")
    }

    fn start_on(port: u16, name: &str, clean_session: bool, filter: &str) -> Subscriber {
        let filter = filter.to_string();
        let received = Arc::new(Mutex::new(Vec::new()));
        let subscribed = Arc::new(Mutex::new(0));
        let mut options = MqttOptions::new(format!("{name}-{port}"), "127.0.0.1", port);
        options
            .set_max_packet_size(16 << 20, 16 << 20)
            .set_clean_session(clean_session);
        let (client, mut connection) = Client::new(options, 16);
        let (r, s) = (received.clone(), subscribed.clone());
        std::thread::spawn(move || {
            loop {
                match connection.recv_timeout(Duration::from_millis(200)) {
                    Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => {
                        let _ = client.try_subscribe(filter.as_str(), QoS::AtLeastOnce);
                    }
                    Ok(Ok(Event::Incoming(Packet::SubAck(_)))) => *s.lock().unwrap() += 1,
                    Ok(Ok(Event::Incoming(Packet::Publish(p)))) => {
                        r.lock().unwrap().push(Received {
                            topic: p.topic.clone(),
                            payload: p.payload.to_vec(),
                            retain: p.retain,
                            qos: p.qos,
                        })
                    }
                    Ok(Err(_)) => std::thread::sleep(Duration::from_millis(100)),
                    Err(rumqttc::RecvTimeoutError::Disconnected) => break,
                    _ => {}
                }
            }
        });
        let sub = Subscriber {
            received,
            subscribed,
        };
        sub.wait_for("subscribed", |s| *s.subscribed.lock().unwrap() >= 1);
        sub
    }

    fn wait_for(&self, what: &str, done: impl Fn(&Subscriber) -> bool) {
        let start = Instant::now();
        while !done(self) {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "waited for {what}: {:?}; events {:?}",
                self.topics(),
                self.events()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn topics(&self) -> Vec<String> {
        self.received
            .lock()
            .unwrap()
            .iter()
            .map(|r| match r.topic.as_str() {
                "novelty/available" | "novelty/door/state" => {
                    format!("{}={}", r.topic, String::from_utf8_lossy(&r.payload))
                }
                _ => r.topic.clone(),
            })
            .collect()
    }

    fn on(&self, topic: &str) -> Vec<Received> {
        self.received
            .lock()
            .unwrap()
            .iter()
            .filter(|r| r.topic == topic)
            .cloned()
            .collect()
    }

    /// The events received: (type, after.id) in order, each once. QoS 1 is at least once: a
    /// message whose acknowledgement was lost with a connection comes again after it.
    fn events(&self) -> Vec<(String, String)> {
        let mut seen = std::collections::HashSet::new();
        self.on("novelty/door/events")
            .iter()
            .filter(|r| seen.insert(r.payload.clone()))
            .map(|r| {
                let v: serde_json::Value = serde_json::from_slice(&r.payload).unwrap();
                assert_eq!(v["type"], v["after"]["type"]);
                assert_eq!(v["before"]["id"], v["after"]["id"]);
                (
                    v["type"].as_str().unwrap().to_string(),
                    v["after"]["id"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    }

    fn ends(&self) -> usize {
        self.events().iter().filter(|e| e.0 == "end").count()
    }
}

fn harness(port: u16) -> gst_check::Harness {
    common::init();
    let mut h = gst_check::Harness::new_parse(&format!(
        "changeevents name=events camera=door mqtt-broker=mqtt://127.0.0.1:{port}"
    ));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    h
}

/// The changeevents element inside `harness`'s bin.
fn events_element(h: &gst_check::Harness) -> gst::Element {
    h.element()
        .unwrap()
        .downcast::<gst::Bin>()
        .unwrap()
        .by_name("events")
        .unwrap()
}

fn push(h: &mut gst_check::Harness, from: u64, frames: &[Frame]) -> u64 {
    for (k, f) in frames.iter().enumerate() {
        h.push_and_pull(buffer(from + k as u64, f)).unwrap();
    }
    from + frames.len() as u64
}

/// Each event's types, in the order received: new, updates, end.
fn assert_each_in_order(events: &[(String, String)]) {
    let mut ids: Vec<&str> = events.iter().map(|e| e.1.as_str()).collect();
    ids.dedup();
    for id in ids {
        let kinds: Vec<&str> = events
            .iter()
            .filter(|e| e.1 == id)
            .map(|e| e.0.as_str())
            .collect();
        assert_eq!(kinds.first(), Some(&"new"), "{id}: {kinds:?}");
        assert_eq!(kinds.last(), Some(&"end"), "{id}: {kinds:?}");
        assert!(kinds[1..kinds.len() - 1].iter().all(|k| *k == "update"));
    }
}

#[test]
fn events_state_availability_and_snapshots_reach_the_broker_in_order() {
    let port = free_port();
    let _broker = Mosquitto::start(port);
    let sub = Subscriber::start(port);
    let mut h = harness(port);
    let mut frames = incident();
    frames.extend(incident());
    push(&mut h, 0, &frames);
    assert!(h.push_event(gst::event::Eos::new()));
    drop(h);
    sub.wait_for("two ends and offline", |s| {
        s.ends() == 2 && s.on("novelty/available").len() >= 2
    });
    // Nothing is handed to the client before it is connected: `online` comes first.
    assert_eq!(sub.topics()[0], "novelty/available=online");
    let events = sub.events();
    assert_each_in_order(&events);
    let mut ids: Vec<&String> = events.iter().map(|e| &e.1).collect();
    ids.dedup();
    assert_eq!(ids.len(), 2, "{events:?}");
    let state: Vec<String> = sub
        .on("novelty/door/state")
        .iter()
        .map(|r| String::from_utf8(r.payload.clone()).unwrap())
        .collect();
    // OFF at start: no event is open.
    assert_eq!(state, ["OFF", "ON", "OFF", "ON", "OFF"]);
    let available: Vec<String> = sub
        .on("novelty/available")
        .iter()
        .map(|r| String::from_utf8(r.payload.clone()).unwrap())
        .collect();
    assert_eq!(available.first().map(String::as_str), Some("online"));
    assert_eq!(available.last().map(String::as_str), Some("offline"));
    let snapshots = sub.on("novelty/door/snapshot");
    assert!(snapshots.len() >= 2, "a snapshot an event at least");
    let last = image::load_from_memory(&snapshots.last().unwrap().payload)
        .unwrap()
        .to_rgb8();
    assert_eq!(last.dimensions(), (64, 48));
    // The snapshot is of the peak frame (blue).
    let p = last.get_pixel(40, 40).0;
    assert!(p[2] > 170 && p[0] < 70, "{p:?}");
    // A subscriber that comes later gets the retained ones.
    let late = Subscriber::start(port);
    late.wait_for("the retained state", |s| {
        !s.on("novelty/door/state").is_empty()
    });
    let retained = late.on("novelty/door/state");
    assert!(retained[0].retain);
    assert_eq!(retained[0].payload, b"OFF");
}

#[test]
fn a_broker_stopped_mid_stream_and_restarted_gets_the_events_after_it() {
    // The broker keeps the subscriber's session across its restart, so that what the element
    // publishes before the subscriber is back still reaches it: each event that does not
    // arrive was lost by the element.
    let db = tempdir::Dir::new("novelty-mqtt-db");
    let port = free_port();
    let broker = Mosquitto::start_keeping(port, &db.0);
    let sub = Subscriber::start_persistent(port);
    let mut h = harness(port);
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    // (a bin from new_parse: its element's messages reach this bus)
    let element = events_element(&h);
    let mut k = push(&mut h, 0, &incident());
    sub.wait_for("the first event's end", |s| s.ends() == 1);
    broker.stop();
    // While the broker is away: an incident, and a warning on the bus.
    k = push(&mut h, k, &incident());
    let warning = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(20),
            &[gst::MessageType::Warning],
        )
        .expect("a warning that the broker is away");
    let gst::MessageView::Warning(w) = warning.view() else {
        unreachable!()
    };
    assert!(
        w.error()
            .to_string()
            .contains("Cannot reach the MQTT broker"),
        "{}",
        w.error()
    );
    let _broker = Mosquitto::start_keeping(port, &db.0);
    sub.wait_for("the second event's end, queued through the outage", |s| {
        s.ends() == 2
    });
    push(&mut h, k, &incident());
    assert!(h.push_event(gst::event::Eos::new()));
    assert_eq!(element.property::<u64>("mqtt-dropped"), 0);
    drop(element);
    drop(h);
    sub.wait_for("the third event's end", |s| s.ends() == 3);
    let events = sub.events();
    assert_each_in_order(&events);
    let mut ids: Vec<&String> = events.iter().map(|e| &e.1).collect();
    ids.dedup();
    assert_eq!(ids.len(), 3, "{events:?}");
    // Published on each connection (a retained one replayed to a subscription does not count).
    let onlines = sub
        .on("novelty/available")
        .iter()
        .filter(|r| r.payload == b"online" && !r.retain)
        .count();
    assert!(
        onlines >= 2,
        "online on each connection: {:?}",
        sub.topics()
    );
    println!("events received across the outage: {events:?}");
}

#[test]
fn a_broker_that_never_answers_blocks_nothing_and_drops_are_counted() {
    // A listener that takes connections and never says a word.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let held = Arc::new(Mutex::new(Vec::new()));
    let h2 = held.clone();
    std::thread::spawn(move || {
        for s in listener.incoming().flatten() {
            h2.lock().unwrap().push(s);
        }
    });
    let mut h = harness(port);
    // 300 incidents, each 5 frames in alarm and 25 quiet (the end): several messages each,
    // far more than the queue holds.
    let mut frames = Vec::new();
    for _ in 0..300 {
        frames.extend((0..5).map(|_| alarm(2.0, 1, (1, 1, 8, 8))));
        frames.extend((0..25).map(|_| quiet()));
    }
    push(&mut h, 0, &frames);
    let element = events_element(&h);
    assert_eq!(element.property::<u64>("events"), 300);
    let dropped = element.property::<u64>("mqtt-dropped");
    assert!(dropped > 0, "the queue's overflow counted");
    drop(element);
    let stop = Instant::now();
    drop(h);
    println!(
        "never-answering broker: 300 events, {dropped} messages dropped while playing; stopped \
         in {:.1} s",
        stop.elapsed().as_secs_f64()
    );
}

#[test]
fn a_wrong_broker_url_is_an_error_at_start() {
    for (url, says) in [
        ("http://127.0.0.1:1883", "does not start with mqtt://"),
        ("mqtt://host:70000", "port"),
        ("mqtts://host", "TLS"),
    ] {
        let text = common::start_error(&format!(
            "videotestsrc num-buffers=1 ! changeevents mqtt-broker={url} ! fakesink"
        ));
        assert!(
            text.contains(url) && text.contains(says) && text.contains("mqtt://HOST[:PORT]"),
            "{url}: {text}"
        );
    }
}

/// The retained messages a new subscriber to `frigate/#` is given: (topic, payload).
fn retained_frigate(port: u16) -> Vec<(String, Vec<u8>)> {
    let late = Subscriber::start_on(port, "test-late-frigate", true, "frigate/#");
    late.wait_for("the retained messages", |s| {
        s.received.lock().unwrap().len() >= 3
    });
    // Whatever else is retained has come with them.
    std::thread::sleep(Duration::from_millis(300));
    let got = late.received.lock().unwrap().clone();
    assert!(got.iter().all(|r| r.retain), "{:?}", late.topics());
    got.into_iter().map(|r| (r.topic, r.payload)).collect()
}

/// Frigate's documented fields of a tracked object (`frigate/events`' `before` and `after`)
/// that a change event has, and `novelty`, ours.
const FRIGATE_EVENT_FIELDS: [&str; 27] = [
    "id",
    "camera",
    "frame_time",
    "snapshot",
    "label",
    "sub_label",
    "top_score",
    "false_positive",
    "start_time",
    "end_time",
    "score",
    "box",
    "area",
    "ratio",
    "region",
    "current_zones",
    "entered_zones",
    "thumbnail",
    "has_snapshot",
    "has_clip",
    "active",
    "stationary",
    "motionless_count",
    "position_changes",
    "attributes",
    "current_attributes",
    "novelty",
];

#[test]
fn the_frigate_layout_is_read_by_a_consumer_written_from_frigates_documentation() {
    let port = free_port();
    let _broker = Mosquitto::start(port);
    let shots = tempdir::Dir::new("novelty-frigate-consumer");
    // The consumer, subscribed before anything is published.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/frigate_consumer.py");
    let mut consumer = Command::new("/usr/bin/python3")
        .arg(script)
        .args(["127.0.0.1", &port.to_string(), "frigate"])
        .arg(&shots.0)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("cannot run {script} ({e}): it needs python3-paho-mqtt (scripts/setup)")
        });
    let mut out = std::io::BufReader::new(consumer.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    assert_eq!(line.trim(), "subscribed", "the consumer did not subscribe");
    let sub = Subscriber::start_on(port, "test-frigate", true, "frigate/#");
    let began = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    common::init();
    let mut h = gst_check::Harness::new_parse(&format!(
        "changeevents camera=door mqtt-broker=mqtt://127.0.0.1:{port} mqtt-layout=frigate \
         mqtt-prefix=frigate"
    ));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    let mut frames = incident();
    frames.extend(incident());
    push(&mut h, 0, &frames);
    assert!(h.push_event(gst::event::Eos::new()));
    drop(h);
    line.clear();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    assert!(consumer.wait().unwrap().success());
    let seen: serde_json::Value = serde_json::from_str(&line).unwrap();

    // What the consumer understood: two objects of camera door, label change, each with its
    // times, box and snapshot, and a review item of severity alert holding it.
    let objects = seen["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 2, "{seen}");
    let reviews = seen["reviews"].as_array().unwrap();
    assert_eq!(reviews.len(), 2, "{seen}");
    let mut previous_end = 0.0;
    for (o, r) in objects.iter().zip(reviews) {
        assert_eq!(o["camera"], "door");
        assert_eq!(o["label"], "change");
        assert_eq!(o["sub_label"][0], "change");
        assert_eq!(o["before_id"], o["id"]);
        let types: Vec<&str> = o["types"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap())
            .collect();
        assert_eq!(types.first(), Some(&"new"), "{types:?}");
        assert_eq!(types.last(), Some(&"end"), "{types:?}");
        // Epoch seconds on the wall clock: the first frame came after `began`. The incident's
        // alarm lasts frames 20–49, 100 ms apart, from frame 0 or 90 of the stream.
        let (start, end) = (
            o["start_time"].as_f64().unwrap(),
            o["end_time"].as_f64().unwrap(),
        );
        assert!(
            start >= began && start < began + 60.0,
            "{start} against {began}"
        );
        assert!((end - start - 2.9).abs() < 1e-6, "{start}..{end}");
        assert!(start > previous_end);
        previous_end = end;
        assert_eq!(o["top_score"], 9.0);
        // The peak frame's region (frame 35: x 15, y 10, 8 × 6) as [x1, y1, x2, y2].
        assert_eq!(o["box"], serde_json::json!([15, 10, 23, 16]));
        assert_eq!(o["has_snapshot"], true);
        assert_eq!(r["id"], o["id"]);
        assert_eq!(r["camera"], "door");
        assert_eq!(r["severity"], "alert");
        assert_eq!(r["detections"], serde_json::json!([o["id"]]));
        assert_eq!(r["types"], serde_json::json!(["new", "end"]));
        assert_eq!(
            (r["start_time"].as_f64(), r["end_time"].as_f64()),
            (Some(start), Some(end))
        );
    }
    let shot = image::open(objects[1]["snapshot"].as_str().unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!(shot.dimensions(), (64, 48));
    let p = shot.get_pixel(40, 40).0;
    assert!(
        p[2] > 170 && p[0] < 70,
        "the snapshot is the peak frame (blue): {p:?}"
    );
    assert_eq!(
        seen["available"].as_array().unwrap().last().unwrap(),
        "stopped"
    );

    // What was published, exactly: these topics only, each at QoS 1; the events' objects with
    // Frigate's fields and no others but ours; `change` ON and OFF in turn.
    sub.wait_for("stopped", |s| {
        s.on("frigate/available")
            .last()
            .is_some_and(|r| r.payload == b"stopped")
    });
    let received = sub.received.lock().unwrap().clone();
    let topics: std::collections::BTreeSet<&str> =
        received.iter().map(|r| r.topic.as_str()).collect();
    assert_eq!(
        topics.into_iter().collect::<Vec<_>>(),
        [
            "frigate/available",
            "frigate/door/change",
            "frigate/door/change/score",
            "frigate/door/change/snapshot",
            "frigate/door/detect/state",
            "frigate/door/tamper",
            "frigate/events",
            "frigate/reviews"
        ]
    );
    assert!(received.iter().all(|r| r.qos == QoS::AtLeastOnce));
    let fields: std::collections::BTreeSet<&str> = FRIGATE_EVENT_FIELDS.into_iter().collect();
    for r in sub.on("frigate/events") {
        let v: serde_json::Value = serde_json::from_slice(&r.payload).unwrap();
        for side in ["before", "after"] {
            let keys: std::collections::BTreeSet<&str> = v[side]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            assert_eq!(keys, fields, "{side} of {v}");
            let snapshot = v[side]["snapshot"].as_object().unwrap();
            for key in ["frame_time", "box", "area", "region", "score", "attributes"] {
                assert!(snapshot.contains_key(key), "snapshot.{key} in {v}");
            }
            assert_eq!(v[side]["novelty"]["id"], v[side]["id"]);
        }
        let ended = v["type"] == "end";
        assert_eq!(v["after"]["end_time"].is_null(), !ended, "{v}");
    }
    let change: Vec<Vec<u8>> = sub
        .on("frigate/door/change")
        .into_iter()
        .map(|r| r.payload)
        .collect();
    assert_eq!(change, [&b"OFF"[..], b"ON", b"OFF", b"ON", b"OFF"]);

    // Retained, for a subscriber that comes later: availability, the change's state, score
    // and last snapshot, the detection's state; never an event or a review.
    let retained = retained_frigate(port);
    let mut retained_topics: Vec<&str> = retained.iter().map(|(t, _)| t.as_str()).collect();
    retained_topics.sort();
    assert_eq!(
        retained_topics,
        [
            "frigate/available",
            "frigate/door/change",
            "frigate/door/change/score",
            "frigate/door/change/snapshot",
            "frigate/door/detect/state",
            "frigate/door/tamper"
        ]
    );
    assert!(retained.contains(&("frigate/door/change".into(), b"OFF".to_vec())));
    assert!(retained.contains(&("frigate/available".into(), b"stopped".to_vec())));
}

/// Publishes `payload` on `topic` as another client would (Home Assistant's switch), and
/// waits for the broker's acknowledgement.
fn publish_as_home_assistant(port: u16, topic: &str, payload: &str) {
    let mut options = MqttOptions::new(format!("test-ha-{port}"), "127.0.0.1", port);
    options.set_keep_alive(Duration::from_secs(5));
    let (client, mut connection) = Client::new(options, 4);
    client
        .publish(topic, QoS::AtLeastOnce, false, payload.as_bytes())
        .unwrap();
    for event in connection.iter() {
        if let Ok(Event::Incoming(Packet::PubAck(_))) = event {
            break;
        }
        assert!(event.is_ok(), "publishing {topic}: {event:?}");
    }
    let _ = client.disconnect();
}

/// Home Assistant's documented configuration variables (home-assistant.io/integrations/
/// `<component>.mqtt`, "Configuration Variables"), those every MQTT entity takes and each
/// component's own; the required ones first, before the `|`.
const HA_COMMON: &[&str] = &[
    "availability",
    "availability_mode",
    "availability_template",
    "availability_topic",
    "default_entity_id",
    "device",
    "enabled_by_default",
    "encoding",
    "entity_category",
    "entity_picture",
    "icon",
    "json_attributes_template",
    "json_attributes_topic",
    "name",
    "object_id",
    "origin",
    "payload_available",
    "payload_not_available",
    "platform",
    "qos",
    "unique_id",
];
const HA_COMPONENTS: &[(&str, &[&str], &[&str])] = &[
    (
        "binary_sensor",
        &["state_topic"],
        &[
            "device_class",
            "expire_after",
            "force_update",
            "off_delay",
            "payload_off",
            "payload_on",
            "value_template",
        ],
    ),
    (
        "sensor",
        &["state_topic"],
        &[
            "device_class",
            "expire_after",
            "force_update",
            "last_reset_value_template",
            "options",
            "suggested_display_precision",
            "state_class",
            "unit_of_measurement",
            "value_template",
        ],
    ),
    (
        "image",
        &["image_topic"],
        &[
            "content_type",
            "image_encoding",
            "url_template",
            "url_topic",
        ],
    ),
    (
        "switch",
        &["command_topic"],
        &[
            "command_template",
            "device_class",
            "optimistic",
            "payload_off",
            "payload_on",
            "retain",
            "state_off",
            "state_on",
            "state_topic",
            "value_template",
        ],
    ),
    (
        "button",
        &["command_topic"],
        &[
            "command_template",
            "device_class",
            "payload_press",
            "retain",
        ],
    ),
];
const HA_DEVICE: &[&str] = &[
    "configuration_url",
    "connections",
    "hw_version",
    "identifiers",
    "manufacturer",
    "model",
    "model_id",
    "name",
    "serial_number",
    "suggested_area",
    "sw_version",
    "via_device",
];
const HA_ORIGIN: &[&str] = &["name", "sw_version", "support_url"];
const HA_AVAILABILITY: &[&str] = &[
    "topic",
    "payload_available",
    "payload_not_available",
    "value_template",
];

/// Checks one discovery config against Home Assistant's documented schema of its component;
/// its `(component, unique_id, device identifiers)`.
fn check_discovery_config(topic: &str, config: &serde_json::Value) -> (String, String, String) {
    let parts: Vec<&str> = topic.split('/').collect();
    assert_eq!(
        parts.len(),
        5,
        "{topic}: DISCOVERY/COMPONENT/NODE/OBJECT/config"
    );
    assert_eq!((parts[0], parts[4]), ("homeassistant", "config"), "{topic}");
    let node_ok = |s: &str| {
        !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    };
    assert!(node_ok(parts[2]) && node_ok(parts[3]), "{topic}");
    let (_, required, own) = HA_COMPONENTS
        .iter()
        .find(|(c, _, _)| *c == parts[1])
        .unwrap_or_else(|| panic!("{topic}: not a component we announce"));
    let map = config.as_object().unwrap();
    for key in *required {
        assert!(
            map[*key].as_str().is_some_and(|t| !t.is_empty()),
            "{topic}: {key} required"
        );
    }
    for key in map.keys() {
        assert!(
            HA_COMMON.contains(&key.as_str())
                || required.contains(&key.as_str())
                || own.contains(&key.as_str()),
            "{topic}: {key} is not in Home Assistant's schema of {}",
            parts[1]
        );
    }
    let within = |v: &serde_json::Value, keys: &[&str], what: &str| {
        for k in v.as_object().unwrap().keys() {
            assert!(keys.contains(&k.as_str()), "{topic}: {what}.{k}");
        }
    };
    within(&map["device"], HA_DEVICE, "device");
    within(&map["origin"], HA_ORIGIN, "origin");
    assert!(
        map["origin"]["name"].is_string(),
        "{topic}: origin.name required"
    );
    for a in map["availability"].as_array().unwrap() {
        within(a, HA_AVAILABILITY, "availability[]");
        assert!(
            a["topic"].is_string(),
            "{topic}: availability[].topic required"
        );
    }
    if let Some(class) = map.get("state_class") {
        assert!(
            ["measurement", "total", "total_increasing"].contains(&class.as_str().unwrap()),
            "{topic}: state_class {class}"
        );
    }
    assert!(map.get("availability_topic").is_none() || map.get("availability").is_none());
    (
        parts[1].to_string(),
        map["unique_id"].as_str().unwrap().to_string(),
        map["device"]["identifiers"].to_string(),
    )
}

/// The discovery configs retained on the broker: (topic, config).
fn retained_discovery(port: u16, name: &str) -> Vec<(String, serde_json::Value)> {
    let late = Subscriber::start_on(port, name, true, "homeassistant/#");
    std::thread::sleep(Duration::from_millis(500));
    let got = late.received.lock().unwrap().clone();
    got.into_iter()
        .filter(|r| r.retain && !r.payload.is_empty())
        .map(|r| (r.topic, serde_json::from_slice(&r.payload).unwrap()))
        .collect()
}

#[test]
fn home_assistant_discovery_commands_and_a_broker_restart() {
    let port = free_port();
    let broker = Mosquitto::start(port);
    common::init();
    let mut h = gst_check::Harness::new_parse(&format!(
        "changeevents name=events camera=door mqtt-broker=mqtt://127.0.0.1:{port} \
         mqtt-layout=frigate mqtt-prefix=frigate discovery=true"
    ));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    let element = events_element(&h);
    let sub = Subscriber::start_on(port, "test-frigate-ha", true, "frigate/#");
    let mut k = push(&mut h, 0, &incident());
    sub.wait_for("the first event's end", |s| {
        s.on("frigate/door/change").len() >= 2
    });

    // The device: six entities, each config in Home Assistant's schema, one device, the
    // topics they name the ones the element publishes on and listens to.
    let configs = retained_discovery(port, "test-ha-discovery");
    let mut components: Vec<String> = Vec::new();
    let mut unique: std::collections::BTreeSet<String> = Default::default();
    let mut devices: std::collections::BTreeSet<String> = Default::default();
    for (topic, config) in &configs {
        let (component, id, device) = check_discovery_config(topic, config);
        components.push(component);
        unique.insert(id);
        devices.insert(device);
        assert_eq!(config["availability"][0]["topic"], "frigate/available");
    }
    components.sort();
    assert_eq!(
        components,
        [
            "binary_sensor",
            "binary_sensor",
            "button",
            "image",
            "sensor",
            "switch"
        ]
    );
    assert_eq!(unique.len(), 6, "unique ids: {unique:?}");
    assert_eq!(devices.len(), 1, "one device: {devices:?}");
    let config = |component: &str| {
        &configs
            .iter()
            .find(|(t, _)| t.starts_with(&format!("homeassistant/{component}/")))
            .unwrap()
            .1
    };
    let object = |object: &str| {
        &configs
            .iter()
            .find(|(t, _)| t.ends_with(&format!("/novelty_door/{object}/config")))
            .unwrap()
            .1
    };
    assert_eq!(object("change")["state_topic"], "frigate/door/change");
    assert_eq!(object("tamper")["state_topic"], "frigate/door/tamper");
    assert_eq!(object("tamper")["device_class"], "tamper");
    assert_eq!(
        config("image")["image_topic"],
        "frigate/door/change/snapshot"
    );
    assert_eq!(config("sensor")["state_topic"], "frigate/door/change/score");
    assert_eq!(config("switch")["command_topic"], "frigate/door/detect/set");
    assert_eq!(config("switch")["state_topic"], "frigate/door/detect/state");
    assert_eq!(
        config("button")["command_topic"],
        "frigate/door/snapshot/set"
    );
    let score: Vec<Vec<u8>> = sub
        .on("frigate/door/change/score")
        .into_iter()
        .map(|r| r.payload)
        .collect();
    assert_eq!(score.last().map(Vec::as_slice), Some(&b"9"[..]));

    // Detection off from the broker: echoed, the property follows, and an incident raises no
    // event; on again: echoed, and the next one does.
    publish_as_home_assistant(port, "frigate/door/detect/set", "OFF");
    sub.wait_for("detection off echoed", |s| {
        s.on("frigate/door/detect/state")
            .last()
            .is_some_and(|r| r.payload == b"OFF")
    });
    assert!(!element.property::<bool>("detect"));
    k = push(&mut h, k, &incident());
    assert_eq!(element.property::<u64>("events"), 1, "no event while off");
    publish_as_home_assistant(port, "frigate/door/detect/set", "on");
    sub.wait_for("detection on echoed", |s| {
        s.on("frigate/door/detect/state")
            .last()
            .is_some_and(|r| r.payload == b"ON")
    });
    assert!(element.property::<bool>("detect"));
    // A payload that is neither changes nothing.
    publish_as_home_assistant(port, "frigate/door/detect/set", "maybe");

    // A snapshot asked for: the next frame (grey: not an event's peak) on the snapshot topic.
    let shots = sub.on("frigate/door/change/snapshot").len();
    publish_as_home_assistant(port, "frigate/door/snapshot/set", "PRESS");
    std::thread::sleep(Duration::from_millis(300));
    k = push(&mut h, k, &[quiet()]);
    sub.wait_for("the snapshot asked for", |s| {
        s.on("frigate/door/change/snapshot").len() > shots
    });
    let asked = sub.on("frigate/door/change/snapshot").pop().unwrap();
    let p = image::load_from_memory(&asked.payload)
        .unwrap()
        .to_rgb8()
        .get_pixel(40, 40)
        .0;
    assert_eq!(p.map(|c| c / 16), [8, 8, 8], "the grey frame: {p:?}");
    assert!(element.property::<bool>("detect"));

    // The broker restarted without its store: the element publishes its retained messages
    // again, so the device, its states and the snapshot are back.
    broker.stop();
    let broker = Mosquitto::start(port);
    let back = Subscriber::start_on(port, "test-after-restart", true, "frigate/#");
    back.wait_for("the states published again", |s| {
        [
            "frigate/door/change",
            "frigate/door/detect/state",
            "frigate/door/change/snapshot",
        ]
        .iter()
        .all(|t| !s.on(t).is_empty())
    });
    let retained = retained_frigate(port);
    for (topic, payload) in [
        ("frigate/door/change", &b"OFF"[..]),
        ("frigate/door/detect/state", b"ON"),
        ("frigate/available", b"online"),
    ] {
        assert!(
            retained.iter().any(|(t, p)| t == topic && p == payload),
            "{topic} retained after the restart"
        );
    }
    assert!(
        retained
            .iter()
            .any(|(t, _)| t == "frigate/door/change/snapshot")
    );
    assert_eq!(retained_discovery(port, "test-ha-after-restart").len(), 6);
    k = push(&mut h, k, &incident());
    back.wait_for("an event after the restart", |s| {
        s.on("frigate/events").iter().any(|r| {
            serde_json::from_slice::<serde_json::Value>(&r.payload).unwrap()["type"] == "end"
        })
    });
    assert_eq!(element.property::<u64>("events"), 2);

    // A tampering: its own state topic, and an object of sub label tamper without a snapshot.
    k = push(&mut h, k, &common::events::tampering(8));
    back.wait_for("the tampering's end", |s| {
        s.on("frigate/door/tamper")
            .iter()
            .any(|r| r.payload == b"ON")
            && s.on("frigate/door/tamper")
                .last()
                .is_some_and(|r| r.payload == b"OFF")
    });
    let tamper: Vec<Vec<u8>> = back
        .on("frigate/door/tamper")
        .into_iter()
        .map(|r| r.payload)
        .collect();
    assert_eq!(tamper.last().map(Vec::as_slice), Some(&b"OFF"[..]));
    assert_eq!(tamper[tamper.len() - 2], b"ON");
    let tamper_end = back
        .on("frigate/events")
        .into_iter()
        .map(|r| serde_json::from_slice::<serde_json::Value>(&r.payload).unwrap())
        .find(|v| v["type"] == "end" && v["after"]["sub_label"][0] == "tamper")
        .expect("the tamper event's end");
    // Its snapshot: the peak frame as the camera saw it.
    assert_eq!(tamper_end["after"]["has_snapshot"], true);
    assert_eq!(tamper_end["after"]["novelty"]["kind"], "tamper");

    // Removed when asked: empty retained configs, so the broker keeps none.
    element.emit_by_name::<()>("remove-discovery", &[]);
    let start = Instant::now();
    while !retained_discovery(port, "test-ha-removed").is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the configs stay"
        );
    }
    push(&mut h, k, &[quiet()]);
    drop(element);
    drop(h);
    drop(broker);
}

/// Home Assistant core, from `NOVELTY_HASS` or `target/home-assistant/bin/hass` (scripts/test
/// installs it from PyPI there when it can); `None`, saying so, without it.
fn home_assistant() -> Option<std::path::PathBuf> {
    let hass = std::env::var_os("NOVELTY_HASS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/home-assistant/bin/hass")
        });
    if hass.is_file() {
        Some(hass)
    } else {
        eprintln!(
            "skipped: no Home Assistant at {} (scripts/test installs one; or set NOVELTY_HASS)",
            hass.display()
        );
        None
    }
}

/// A Home Assistant on `dir`, its MQTT integration on the broker at `port` with discovery, and
/// `mqtt_statestream` publishing every entity's state on `hastate/…`; killed when dropped.
struct HomeAssistant(Child);

/// What a user would set up in Home Assistant's UI to use the camera's switch and button: here
/// run on a test's MQTT message, so that the test drives them through Home Assistant.
const HA_AUTOMATIONS: &str = "automation:
  - alias: detection off
    trigger: {platform: mqtt, topic: test/detection, payload: 'off'}
    action: {service: switch.turn_off, target: {entity_id: switch.door_detection}}
  - alias: detection on
    trigger: {platform: mqtt, topic: test/detection, payload: 'on'}
    action: {service: switch.turn_on, target: {entity_id: switch.door_detection}}
  - alias: take a snapshot
    trigger: {platform: mqtt, topic: test/snapshot}
    action: {service: button.press, target: {entity_id: button.door_take_snapshot}}
";

impl HomeAssistant {
    fn start(hass: &std::path::Path, dir: &std::path::Path, port: u16) -> HomeAssistant {
        std::fs::create_dir_all(dir.join(".storage")).unwrap();
        // Its web server on a port of its own: 8123 may be taken.
        std::fs::write(
            dir.join("configuration.yaml"),
            format!(
                "homeassistant:\n  name: test\n  latitude: 0\n  longitude: 0\n  elevation: 0\n  \
                 unit_system: metric\n  time_zone: UTC\nhttp:\n  server_host: 127.0.0.1\n  \
                 server_port: {}\nmqtt_statestream:\n  base_topic: hastate\n  \
                 publish_attributes: false\n{}",
                free_port(),
                HA_AUTOMATIONS
            ),
        )
        .unwrap();
        // The MQTT integration is set up from the UI, which writes this config entry.
        let entry = serde_json::json!({
            "version": 1, "minor_version": 2, "key": "core.config_entries",
            "data": {"entries": [{
                "entry_id": "0123456789abcdef0123456789abcdef", "version": 1,
                "minor_version": 1, "domain": "mqtt", "title": "mosquitto",
                "data": {"broker": "127.0.0.1", "port": port, "discovery": true},
                "options": {}, "pref_disable_new_entities": false,
                "pref_disable_polling": false, "source": "user", "unique_id": null,
                "disabled_by": null,
            }]},
        });
        std::fs::write(dir.join(".storage/core.config_entries"), entry.to_string()).unwrap();
        let log = std::fs::File::create(dir.join("hass.out")).unwrap();
        let child = Command::new(hass)
            .arg("-c")
            .arg(dir)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", hass.display()));
        HomeAssistant(child)
    }
}

impl Drop for HomeAssistant {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_real_home_assistant_finds_the_camera_and_sees_its_change() {
    let Some(hass) = home_assistant() else {
        return;
    };
    let port = free_port();
    let _broker = Mosquitto::start(port);
    let dir = tempdir::Dir::new("novelty-home-assistant");
    let sub = Subscriber::start_on(port, "test-hastate", true, "#");
    let _ha = HomeAssistant::start(&hass, &dir.0, port);
    // Home Assistant says it is up on MQTT with its birth message.
    let start = Instant::now();
    while !sub
        .on("homeassistant/status")
        .iter()
        .any(|r| r.payload == b"online")
    {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "Home Assistant did not come up on MQTT: {}",
            std::fs::read_to_string(dir.0.join("hass.out")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // The camera, every default but discovery: its entities appear, each with a state.
    common::init();
    let mut h = gst_check::Harness::new_parse(&format!(
        "changeevents name=events camera=door mqtt-broker=mqtt://127.0.0.1:{port} discovery=true"
    ));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    let state = |s: &Subscriber, entity: &str| -> Vec<String> {
        s.on(&format!("hastate/{entity}/state"))
            .iter()
            .map(|r| String::from_utf8_lossy(&r.payload).into_owned())
            .collect()
    };
    let entities = [
        "binary_sensor/door_change",
        "binary_sensor/door_tamper",
        "switch/door_detection",
    ];
    let start = Instant::now();
    while !entities.iter().all(|e| !state(&sub, e).is_empty()) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the entities' states: {:?}; {}",
            entities.map(|e| state(&sub, e)),
            std::fs::read_to_string(dir.0.join("hass.out")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // Available once Home Assistant has taken `online` (each entity starts unavailable).
    sub.wait_for("the detection switch on and the change sensor off", |s| {
        state(s, "switch/door_detection")
            .last()
            .is_some_and(|x| x == "on")
            && state(s, "binary_sensor/door_change")
                .last()
                .is_some_and(|x| x == "off")
    });
    // An incident: the binary sensor turns on, then off; the sensor takes the peak score; the
    // image entity the snapshot.
    push(&mut h, 0, &incident());
    sub.wait_for("the change sensor on and off", |s| {
        let v = state(s, "binary_sensor/door_change");
        v.iter().any(|x| x == "on") && v.last().is_some_and(|x| x == "off")
    });
    sub.wait_for("the peak score", |s| {
        state(s, "sensor/door_peak_score")
            .last()
            .is_some_and(|x| x == "9.0" || x == "9")
    });
    sub.wait_for("the snapshot's image entity", |s| {
        !state(s, "image/door_snapshot").is_empty()
    });
    // Home Assistant's switch turned off and on again: the element's detection follows, and
    // Home Assistant sees the state it echoes.
    let element = events_element(&h);
    for (asked, on) in [("off", false), ("on", true)] {
        publish_as_home_assistant(port, "test/detection", asked);
        sub.wait_for(&format!("Home Assistant's switch {asked}"), |s| {
            state(s, "switch/door_detection")
                .last()
                .is_some_and(|x| x == asked)
                && s.on("novelty/door/detect/set")
                    .last()
                    .is_some_and(|r| r.payload.eq_ignore_ascii_case(asked.as_bytes()))
        });
        assert_eq!(element.property::<bool>("detect"), on);
    }
    // Its button pressed: the next frame's snapshot, and Home Assistant's image entity takes
    // it.
    let shots = sub.on("novelty/door/snapshot").len();
    let images = state(&sub, "image/door_snapshot").len();
    publish_as_home_assistant(port, "test/snapshot", "press");
    sub.wait_for("the button pressed", |s| {
        !s.on("novelty/door/snapshot/set").is_empty()
    });
    std::thread::sleep(Duration::from_millis(300));
    push(&mut h, 200, &[quiet()]);
    sub.wait_for(
        "the snapshot the button asked for, in the image entity",
        |s| {
            s.on("novelty/door/snapshot").len() > shots
                && state(s, "image/door_snapshot").len() > images
        },
    );
    println!(
        "Home Assistant's states: change {:?}, peak score {:?}, snapshot {:?}, detection {:?}",
        state(&sub, "binary_sensor/door_change"),
        state(&sub, "sensor/door_peak_score"),
        state(&sub, "image/door_snapshot"),
        state(&sub, "switch/door_detection")
    );
    drop(h);
}
