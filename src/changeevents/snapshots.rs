// SPDX-License-Identifier: MPL-2.0
// changeevents' snapshot writer: a thread of its own converts, outlines, encodes and writes the
// JPEGs, so that the streaming thread only copies the peak frame. Jobs queue up to a bound; a
// job that finds the queue full is dropped and counted, except an event's last (its `end`),
// which waits for room: the file left for each event is its final peak.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use gst::glib;

use super::mqtt::{Message, Sender};
use crate::core::events::Rect;
use crate::core::snapshot::write_atomically;
use crate::video::RawVideo;

/// Snapshots waiting to be written.
const QUEUE: usize = 4;

/// One snapshot to write: the frame, what to outline on it, where.
pub struct Job {
    pub buffer: gst::Buffer,
    pub video: RawVideo,
    pub regions: Vec<Rect>,
    /// The memory's picture of the place, written beside the snapshot (`reference_path`).
    pub reference: Option<Arc<[u8]>>,
    /// The file to write, and the topic to publish the JPEG on (retained).
    pub path: Option<PathBuf>,
    pub mqtt: Option<(Sender, String)>,
}

pub struct SnapshotWriter {
    tx: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
}

impl SnapshotWriter {
    /// Starts the writer; `element` hears of failed writes (a warning once).
    pub fn start(element: glib::WeakRef<super::ChangeEvents>, max_width: u32) -> Self {
        let (tx, rx) = sync_channel::<Job>(QUEUE);
        let thread = std::thread::Builder::new()
            .name("changeevents-snapshots".into())
            .spawn(move || {
                let mut warned = false;
                for job in rx {
                    if let Err(e) = write(&job, max_width)
                        && !std::mem::replace(&mut warned, true)
                        && let Some(element) = element.upgrade()
                    {
                        gst::element_warning!(
                            element,
                            gst::ResourceError::Write,
                            (
                                "Cannot make the snapshot {}: {}; events go on without it \
                                 (said once)",
                                job.path
                                    .as_ref()
                                    .map_or("for MQTT".into(), |p| format!("\"{}\"", p.display())),
                                e
                            )
                        );
                    }
                }
            })
            .ok();
        SnapshotWriter {
            tx: thread.as_ref().map(|_| tx),
            thread,
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Queues `job`; with `wait`, until there is room. False when it was dropped.
    pub fn submit(&self, job: Job, wait: bool) -> bool {
        let Some(tx) = &self.tx else {
            return false;
        };
        let sent = if wait {
            tx.send(job).is_ok()
        } else {
            match tx.try_send(job) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            }
        };
        if !sent {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        sent
    }

    /// Snapshots dropped for want of room in the queue.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Writes what is queued and stops the thread.
    pub fn finish(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for SnapshotWriter {
    fn drop(&mut self) {
        self.finish();
    }
}

fn write(job: &Job, max_width: u32) -> Result<(), String> {
    let mut image = job.video.rgb(job.buffer.as_ref(), max_width)?;
    image.outline(&job.regions, job.video.info.width());
    let jpeg = image.to_jpeg(crate::core::snapshot::JPEG_QUALITY)?;
    if let Some(path) = &job.path {
        write_atomically(path, &jpeg).map_err(|e| e.to_string())?;
        if let Some(reference) = &job.reference {
            write_atomically(&super::messages::reference_path(path), reference)
                .map_err(|e| e.to_string())?;
        }
    }
    if let Some((mqtt, topic)) = &job.mqtt {
        mqtt.send(Message {
            topic: topic.clone(),
            payload: jpeg,
            retain: true,
        });
    }
    Ok(())
}
