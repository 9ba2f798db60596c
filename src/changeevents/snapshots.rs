// SPDX-License-Identifier: MPL-2.0
// changeevents' snapshot writer: a thread of its own unpaints (what changeoverlay painted over,
// it kept on the frame), converts, outlines, encodes and writes the JPEGs, so that the
// streaming thread only copies the peak frame. Jobs queue up to a bound; a
// job that finds the queue full is dropped and counted, except an event's last (its `end`),
// which waits for room: the file left for each event is its final peak.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use gst::glib;

use super::mqtt::{Message, Sender};
use crate::core::events::{Event, EventKind, Notice, NoticeKind, Rect, Times};
use crate::core::snapshot::write_atomically;
use crate::meta::UnpaintedMeta;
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
    let unpainted = unpainted(job);
    let buffer = unpainted.as_ref().unwrap_or(&job.buffer);
    let mut image = job.video.rgb(buffer, max_width)?;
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

/// The frame of `job` as it was before changeoverlay painted it, when changeoverlay kept what
/// it painted over (`None`: the frame was not painted, or what was kept does not fit it, which
/// is logged, and the snapshot is of the frame as it is).
fn unpainted(job: &Job) -> Option<gst::Buffer> {
    let meta = match UnpaintedMeta::read(&job.buffer) {
        Ok(meta) => meta?,
        Err(e) => {
            gst::warning!(super::imp::CAT, "Snapshot of the painted frame: {e}");
            return None;
        }
    };
    let mut copy = job.buffer.copy();
    let restored = job.video.unpaint(copy.make_mut(), &meta);
    match restored {
        Ok(()) => Some(copy),
        Err(e) => {
            gst::warning!(super::imp::CAT, "Snapshot of the painted frame: {e}");
            None
        }
    }
}

/// The open event's peak frame, its regions, and the memory's picture of the place.
#[derive(Clone)]
pub(super) struct Peak {
    buffer: gst::Buffer,
    regions: Vec<Rect>,
    reference: Option<Arc<[u8]>>,
}

/// An open event's peak frame, as kept for its snapshot.
pub(super) struct Slot {
    peak: Option<Peak>,
    /// The peak kept has been handed to the writer (a snapshot dropped for want of room is
    /// handed again with the next notice, at the latest the end's).
    handed: bool,
}

impl Default for Slot {
    fn default() -> Self {
        Slot {
            peak: None,
            handed: true,
        }
    }
}

/// Snapshots: where (a directory, MQTT, or both), the writer, and the peak of the change event
/// and of the tamper event open.
pub(super) struct Snapshots {
    pub dir: Option<PathBuf>,
    pub writer: SnapshotWriter,
    pub change: Slot,
    pub tamper: Slot,
}

impl Snapshots {
    /// Keeps a copy of `buf` when it is the peak of `open`, the event of `kind` now open.
    pub fn keep(
        &mut self,
        kind: EventKind,
        open: &Event,
        buf: &gst::BufferRef,
        times: &Times,
        regions: &[Rect],
        reference: &Option<Arc<[u8]>>,
    ) {
        if open.peak.timestamp == times.timestamp
            && open.last.timestamp == times.timestamp
            && let Ok(copy) = buf.copy_deep()
        {
            *self.slot(kind) = Slot {
                peak: Some(Peak {
                    buffer: copy,
                    regions: regions.to_vec(),
                    reference: reference.clone(),
                }),
                handed: false,
            };
        }
    }

    /// Queues the snapshot of `notice`'s event when its peak moved since the last snapshot
    /// handed to the writer: the peak frame kept for it, outlined (a tamper event's has no
    /// regions: the frame as the camera saw it), to the directory and to `mqtt`'s topic. An
    /// event's end waits for room in the queue; the others are dropped when it is full, a
    /// later one (at least the end's) replacing them.
    pub fn due(&mut self, notice: &Notice, video: &RawVideo, mqtt: Option<(Sender, String)>) {
        let end = notice.kind == NoticeKind::End;
        let slot = self.slot(notice.event.kind);
        let peak = if end {
            slot.peak.take()
        } else {
            slot.peak.clone()
        };
        if slot.handed {
            return;
        }
        let Some(Peak {
            buffer,
            regions,
            reference,
        }) = peak
        else {
            return;
        };
        let handed = self.writer.submit(
            Job {
                buffer,
                video: video.clone(),
                regions,
                reference,
                path: self
                    .dir
                    .as_ref()
                    .map(|d| super::messages::snapshot_path(d, &notice.event.id)),
                mqtt,
            },
            end,
        );
        self.slot(notice.event.kind).handed = handed;
    }

    fn slot(&mut self, kind: EventKind) -> &mut Slot {
        match kind {
            EventKind::Change => &mut self.change,
            EventKind::Tamper => &mut self.tamper,
        }
    }
}
