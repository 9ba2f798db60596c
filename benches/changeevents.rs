// SPDX-License-Identifier: MPL-2.0
// changeevents per frame, through the element (gst_check harness push and pull of a 1080p
// RGB frame carrying a score meta): no event open, without MQTT, with a broker that is down
// (a closed port), and with a live broker (Debian's mosquitto, when installed); then frames in
// alarm (an event open, updates at most every second of footage) with the live broker. The
// target: ≤ 0.05 ms a frame when no event is open. The harness with `identity` is the
// reference cost in the same run.
//
//     cargo bench --bench changeevents

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use gstnovelty::core::detector::ThresholdSource;
use gstnovelty::meta::ScoreMeta;

const W: usize = 1920;
const H: usize = 1080;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A mosquitto on a loopback port, if the package is installed.
fn mosquitto() -> Option<(std::process::Child, u16)> {
    let port = free_port();
    let conf = std::env::temp_dir().join(format!("novelty-bench-mosquitto-{port}.conf"));
    std::fs::write(
        &conf,
        format!("listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"),
    )
    .ok()?;
    let child = std::process::Command::new("mosquitto")
        .arg("-c")
        .arg(&conf)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    for _ in 0..200 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Some((child, port));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

fn frame(alarm: bool) -> gst::Buffer {
    let mut buffer = gst::Buffer::from_slice(vec![96u8; W * H * 3]);
    ScoreMeta {
        score: if alarm { 2.0 } else { 0.1 },
        threshold: 0.5,
        changed: alarm,
        unit: 3,
        expected: vec![1.0; 8],
        alarm,
        strips: Vec::new(),
        light: 1.0,
        threshold_rule: ThresholdSource::Fixed,
        ..ScoreMeta::default()
    }
    .add(buffer.get_mut().unwrap())
    .unwrap();
    buffer
}

fn harness(description: &str) -> gst_check::Harness {
    let mut h = gst_check::Harness::new_parse(description);
    h.set_src_caps_str(&format!(
        "video/x-raw,format=RGB,width={W},height={H},framerate=30/1"
    ));
    h
}

fn bench(c: &mut Criterion) {
    gst::init().unwrap();
    gstnovelty::plugin_register_static().unwrap();
    let broker = mosquitto();
    if broker.is_none() {
        println!("mosquitto is not installed: the live-broker cases are left out");
    }
    let quiet = frame(false);
    let alarm = frame(true);
    let mut cases = vec![
        (
            "reference: the harness alone (identity)",
            "identity".to_string(),
            &quiet,
        ),
        ("no event open, no MQTT", "changeevents".into(), &quiet),
        (
            "no event open, broker down",
            format!("changeevents mqtt-broker=mqtt://127.0.0.1:{}", free_port()),
            &quiet,
        ),
    ];
    if let Some((_, port)) = &broker {
        let live = format!("changeevents mqtt-broker=mqtt://127.0.0.1:{port}");
        cases.push(("no event open, live broker", live.clone(), &quiet));
        cases.push(("event open (frames in alarm), live broker", live, &alarm));
    }
    let mut group = c.benchmark_group("changeevents-1080p");
    group.measurement_time(Duration::from_secs(4));
    for (name, description, buffer) in cases {
        let mut h = harness(&description);
        let mut pts = 0u64;
        group.bench_function(name, |b| {
            b.iter(|| {
                // A frame 1/30 s after the last: the events follow the timestamps.
                let mut f = buffer.copy();
                pts += 33_333_333;
                f.get_mut()
                    .unwrap()
                    .set_pts(gst::ClockTime::from_nseconds(pts));
                h.push_and_pull(f).unwrap()
            })
        });
    }
    group.finish();
    if let Some((mut child, _)) = broker {
        let _ = child.kill();
        let _ = child.wait();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
