// SPDX-License-Identifier: MPL-2.0
// Reliability of the model file under the worst a host does: a learner killed (SIGKILL) at
// random moments while it checkpoints, again and again, each time continuing the model the
// last one left.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::reference::Rng;
use gst::prelude::*;

/// The environment variable that makes `learner_child` run: the model it learns into.
const CHILD: &str = "NOVELTY_TEST_KILLED_LEARNER";
const KILLS: usize = 50;

/// A learner that checkpoints about every other frame until it is killed.
#[test]
#[ignore = "run by a_learner_killed_while_saving_leaves_a_model_that_loads, which kills it"]
fn learner_child() {
    let Some(model) = std::env::var_os(CHILD) else {
        return;
    };
    let pipeline = common::launch(&format!(
        "videotestsrc pattern=ball ! video/x-raw,format=RGB,width=96,height=72,framerate=30/1 \
         ! colorhist ! gngmemory mode=learn checkpoint-interval=50000000 \
         model-location=\"{}\" ! fakesink",
        Path::new(&model).display()
    ));
    pipeline.set_state(gst::State::Playing).unwrap();
    let bus = pipeline.bus().unwrap();
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
        if let gst::MessageView::Error(e) = msg.view() {
            panic!("{}", e.error());
        }
    }
}

fn temp_files(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".tmp-")
        })
        .count()
}

#[test]
fn a_learner_killed_while_saving_leaves_a_model_that_loads() {
    let dir = std::env::temp_dir().join(format!("novelty-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("killed.gng");
    let exe = std::env::current_exe().unwrap();
    let mut rng = Rng::new(7);
    let (mut loaded, mut left_temp) = (0, 0);
    let mut units = Vec::new();
    for kill in 0..KILLS {
        let mut child = Command::new(&exe)
            .args(["--exact", "learner_child", "--ignored", "--test-threads=1"])
            .env(CHILD, &model)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // The first runs long enough to save a model; then anywhere from its start to well
        // into its checkpoints.
        let ms = if kill == 0 {
            3000
        } else {
            200 + rng.below(900)
        };
        std::thread::sleep(Duration::from_millis(ms));
        child.kill().unwrap();
        child.wait().unwrap();
        left_temp += usize::from(temp_files(&dir) > 0);
        let m = gstnovelty::core::model::load(&model)
            .unwrap_or_else(|e| panic!("after kill {kill} ({ms} ms): {e}"));
        loaded += 1;
        units.push(m.units());
    }
    // The next writer removes what the killed saves left.
    common::init();
    let pipeline = common::launch(&format!(
        "videotestsrc num-buffers=3 ! video/x-raw,format=RGB,width=96,height=72 ! colorhist \
         ! gngmemory mode=learn model-location=\"{}\" ! fakesink",
        model.display()
    ));
    pipeline.set_state(gst::State::Playing).unwrap();
    let bus = pipeline.bus().unwrap();
    for msg in bus.iter_timed(gst::ClockTime::from_seconds(30)) {
        match msg.view() {
            gst::MessageView::Error(e) => panic!("{}", e.error()),
            gst::MessageView::Eos(_) => break,
            _ => {}
        }
    }
    pipeline.set_state(gst::State::Null).unwrap();
    let after = temp_files(&dir);
    println!(
        "{KILLS} kills: {loaded} models loaded, {left_temp} kills left a temporary file, {after} \
         after the next start; units {} … {}",
        units[0],
        units[units.len() - 1]
    );
    assert_eq!(loaded, KILLS);
    assert_eq!(after, 0);
    gstnovelty::core::model::load(&model).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}
