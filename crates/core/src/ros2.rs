// SPDX-License-Identifier: MPL-2.0
// Camera poses from a ROS 2 bag (MCAP, the default storage since ROS 2 Iron): the messages of
// one topic, their CDR decoded for the few types that carry a pose (a small decoder of these
// types alone, rather than a general one), the times from their headers. For `/tf`, the chain
// of transforms from a fixed frame down to the camera's, each link interpolated at the times
// of the others and composed.
//
// CDR as ROS 2 writes it (XCDR1): a 4-byte encapsulation header (0x00 0x01 little-endian,
// 0x00 0x00 big-endian, then two option bytes), then each primitive aligned to its own size
// counted from the end of that header; a string is a u32 length that counts its NUL, then its
// bytes; a sequence a u32 count, then its elements.

use std::collections::BTreeMap;

use crate::pose::{Pose, PoseError, PoseTrack, PoseWarning, slerp};

/// The message types whose pose posesidecar reads, as MCAP's schemas name them.
pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
pub const POSE_WITH_COVARIANCE_STAMPED: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
const TYPES: [&str; 4] = [
    POSE_STAMPED,
    POSE_WITH_COVARIANCE_STAMPED,
    ODOMETRY,
    TF_MESSAGE,
];

/// MCAP's magic, which every MCAP file begins with.
pub const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// What to read of a bag.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Selection {
    /// The topic; `None` takes the bag's only topic of transforms when `frame` is set, its only
    /// other topic of a type that carries a pose when not.
    pub topic: Option<String>,
    /// For `tf2_msgs/msg/TFMessage`: the camera's frame id, and the fixed frame its pose is
    /// given in (`None`: the root of the camera's chain).
    pub frame: Option<String>,
    pub parent: Option<String>,
}

fn error(message: impl Into<String>) -> PoseError {
    PoseError {
        line: None,
        message: message.into(),
    }
}

/// A message's CDR, read in order.
struct Cdr<'a> {
    data: &'a [u8],
    at: usize,
    little: bool,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Result<Self, String> {
        let little = match data {
            [0, 1, _, _, ..] => true,
            [0, 0, _, _, ..] => false,
            [a, b, _, _, ..] => {
                return Err(format!(
                    "its encapsulation is 0x{a:02x}{b:02x}, not plain CDR (0x0000 or 0x0001) as \
                     ROS 2 writes it"
                ));
            }
            _ => return Err(format!("it holds {} bytes, no CDR header", data.len())),
        };
        Ok(Cdr {
            data,
            at: 4,
            little,
        })
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        // Aligned to its size, counted from the end of the encapsulation header.
        self.at = 4 + (self.at - 4).next_multiple_of(N);
        let bytes = self
            .data
            .get(self.at..self.at + N)
            .ok_or_else(|| format!("it ends at byte {} before its {what}", self.data.len()))?;
        self.at += N;
        let mut b: [u8; N] = bytes.try_into().expect("N bytes");
        if !self.little {
            b.reverse();
        }
        Ok(b)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.take::<4>(what).map(u32::from_le_bytes)
    }

    fn i32(&mut self, what: &str) -> Result<i32, String> {
        self.take::<4>(what).map(i32::from_le_bytes)
    }

    fn f64(&mut self, what: &str) -> Result<f64, String> {
        self.take::<8>(what).map(f64::from_le_bytes)
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let len = self.u32(what)? as usize;
        let bytes = self
            .data
            .get(self.at..self.at.saturating_add(len))
            .ok_or_else(|| format!("its {what} of {len} bytes goes past its end"))?;
        self.at += len;
        let text = bytes.strip_suffix(b"\0").unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| format!("its {what} is not UTF-8"))
    }

    /// `std_msgs/Header`: the stamp in seconds, and the frame id.
    fn header(&mut self) -> Result<(f64, String), String> {
        let sec = self.i32("header's seconds")?;
        let nanosec = self.u32("header's nanoseconds")?;
        if nanosec >= 1_000_000_000 {
            return Err(format!(
                "its header's nanoseconds are {nanosec}, not under 10⁹"
            ));
        }
        let frame = self.string("header's frame id")?;
        Ok((f64::from(sec) + f64::from(nanosec) * 1e-9, frame))
    }

    /// `geometry_msgs/Pose` or `Transform`: three doubles, then a quaternion x, y, z, w.
    fn pose(&mut self, what: &str) -> Result<Pose, String> {
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = self.f64(what)?;
        }
        Ok(Pose {
            position: [v[0], v[1], v[2]],
            orientation: [v[3], v[4], v[5], v[6]],
        })
    }
}

/// A transform of `child` in `parent`'s frame at `t`.
#[derive(Clone, Debug, PartialEq)]
struct Link {
    t: f64,
    parent: String,
    child: String,
    pose: Pose,
}

/// What one message says: a pose of the camera, or transforms.
enum Decoded {
    Pose(f64, Pose),
    Links(Vec<Link>),
}

fn decode(schema: &str, data: &[u8]) -> Result<Decoded, String> {
    let mut c = Cdr::new(data)?;
    match schema {
        POSE_STAMPED | POSE_WITH_COVARIANCE_STAMPED => {
            let (t, _) = c.header()?;
            Ok(Decoded::Pose(t, c.pose("pose")?))
        }
        ODOMETRY => {
            let (t, _) = c.header()?;
            c.string("child frame id")?;
            Ok(Decoded::Pose(t, c.pose("pose")?))
        }
        TF_MESSAGE => {
            let n = c.u32("count of transforms")? as usize;
            // Each transform takes at least 68 bytes: a count beyond what the message holds is
            // refused before anything is allocated for it.
            if n > data.len() / 68 {
                return Err(format!("it says {n} transforms in {} bytes", data.len()));
            }
            (0..n)
                .map(|k| {
                    let (t, parent) = c.header()?;
                    let child = c.string("child frame id")?;
                    let pose = c.pose("transform")?;
                    if parent.is_empty() || child.is_empty() {
                        return Err(format!("its transform {k} has an empty frame id"));
                    }
                    Ok(Link {
                        t,
                        parent,
                        child,
                        pose,
                    })
                })
                .collect::<Result<_, String>>()
                .map(Decoded::Links)
        }
        other => Err(format!("{other} is not a type posesidecar reads")),
    }
}

/// A pose checked as a camera's, its quaternion made unit (said in `warnings` when it was
/// not); `place` names the message.
fn checked(pose: Pose, place: &str, warnings: &mut Vec<PoseWarning>) -> Result<Pose, PoseError> {
    pose.check().map_err(|e| error(format!("{place}: {e}")))?;
    let q = pose.orientation;
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        warnings.push(PoseWarning {
            line: 0,
            message: format!("{place}: quaternion of length {norm:.4} normalised to unit length"),
        });
    }
    Ok(Pose {
        position: pose.position,
        orientation: q.map(|v| v / norm),
    })
}

/// `a` then `b`: the pose in `a`'s parent of what `b` places in `a`'s frame.
fn compose(a: &Pose, b: &Pose) -> Pose {
    let r = crate::pose::rotation_matrix(a.orientation);
    let p = b.position;
    let position =
        std::array::from_fn(|i| a.position[i] + r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2]);
    let [x1, y1, z1, w1] = a.orientation;
    let [x2, y2, z2, w2] = b.orientation;
    Pose {
        position,
        orientation: [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
    }
}

/// One link of the chain: its samples in time order (one for a static transform).
struct Series(Vec<(f64, Pose)>);

impl Series {
    /// The transform at `t`, interpolated; `None` outside its samples' span (a single sample
    /// holds at any time: a static transform).
    fn at(&self, t: f64) -> Option<Pose> {
        let s = &self.0;
        if s.len() == 1 {
            return Some(s[0].1);
        }
        let i = s.partition_point(|&(ts, _)| ts <= t);
        if i == 0 || (i == s.len() && t > s[i - 1].0) {
            return None;
        }
        let (t0, a) = s[i - 1];
        let Some(&(t1, b)) = s.get(i) else {
            return Some(a);
        };
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        Some(Pose {
            position: std::array::from_fn(|k| a.position[k] + f * (b.position[k] - a.position[k])),
            orientation: slerp(a.orientation, b.orientation, f),
        })
    }
}

/// The camera's poses from transforms: the chain from `parent` (or the root) down to
/// `frame`, sampled at the times of its moving links, where every link has a transform.
fn chain_poses(
    links: Vec<Link>,
    frame: &str,
    parent: Option<&str>,
    topic: &str,
) -> Result<Vec<(f64, Pose)>, PoseError> {
    let mut by_child: BTreeMap<String, (String, Vec<(f64, Pose)>)> = BTreeMap::new();
    for l in links {
        let entry = by_child
            .entry(l.child.clone())
            .or_insert_with(|| (l.parent.clone(), Vec::new()));
        if entry.0 != l.parent {
            return Err(error(format!(
                "on {topic}, frame \"{}\" has two parents, \"{}\" and \"{}\": a tf tree gives \
                 each frame one",
                l.child, entry.0, l.parent
            )));
        }
        entry.1.push((l.t, l.pose));
    }
    if !by_child.contains_key(frame) {
        let children: Vec<&str> = by_child.keys().map(String::as_str).collect();
        return Err(error(format!(
            "no transform on {topic} has child frame \"{frame}\"; the child frames are {}: set \
             `frame` to the camera's",
            children.join(", ")
        )));
    }
    // Up from the camera to the parent asked for, or to the root.
    let mut chain = Vec::new();
    let mut at = frame.to_string();
    loop {
        if parent == Some(at.as_str()) {
            break;
        }
        let Some((up, _)) = by_child.get(&at) else {
            if let Some(p) = parent {
                let mut path = vec![frame.to_string()];
                path.extend(chain.iter().map(|c: &String| by_child[c].0.clone()));
                return Err(error(format!(
                    "the transforms on {topic} do not reach \"{frame}\" from \"{p}\": above it \
                     they go {}, and no further",
                    path.join(" → ")
                )));
            }
            break;
        };
        if chain.contains(&at) || chain.len() > by_child.len() {
            return Err(error(format!(
                "the transforms on {topic} make a loop through \"{at}\""
            )));
        }
        chain.push(at.clone());
        at = up.clone();
    }
    if chain.is_empty() {
        return Err(error(format!(
            "`frame` and `parent` are both \"{frame}\": set `parent` to the fixed frame"
        )));
    }
    // The root first: parent → … → frame.
    chain.reverse();
    let series: Vec<Series> = chain
        .iter()
        .map(|c| {
            let mut s = by_child.remove(c).expect("in the chain").1;
            s.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series(s)
        })
        .collect();
    let mut times: Vec<f64> = series
        .iter()
        .filter(|s| s.0.len() > 1)
        .flat_map(|s| s.0.iter().map(|&(t, _)| t))
        .collect();
    if times.is_empty() {
        // Every link static: the camera stands still, at its first stamp.
        times = series.iter().map(|s| s.0[0].0).take(1).collect();
    }
    times.sort_by(f64::total_cmp);
    times.dedup();
    Ok(times
        .into_iter()
        .filter_map(|t| {
            let mut pose = Pose {
                position: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
            };
            for s in &series {
                pose = compose(&pose, &s.at(t)?);
            }
            Some((t, pose))
        })
        .collect())
}

/// The `/tf_static` beside a `/tf` topic (`/ns/tf` → `/ns/tf_static`).
fn static_topic(topic: &str) -> Option<String> {
    topic
        .strip_suffix("tf")
        .map(|stem| format!("{stem}tf_static"))
}

/// What one topic's messages said, in the bag's order.
#[derive(Default)]
struct Read {
    messages: usize,
    samples: Vec<(f64, Pose)>,
    links: Vec<Link>,
}

/// The largest MCAP record read whatever a file's size: a record's length is the file's word,
/// and a damaged one would otherwise be allocated before a byte of it is read. A chunk of
/// messages compressed may hold more than its file; no ROS message comes near this.
pub const MAX_RECORD: u64 = 256 << 20;

/// Reads the camera's poses from a ROS 2 bag's MCAP files, each with its size in bytes (a bag
/// split in several is read file after file), streaming: a bag that also holds images is never
/// in memory whole. Every topic
/// of a type that carries a pose is decoded as it passes, and the one asked for kept. Errors
/// name the topic, the message (by its number on the topic, from 1) and what is wrong.
pub fn parse_mcap<R: std::io::Read>(
    files: impl IntoIterator<Item = (R, u64)>,
    selection: &Selection,
) -> Result<(PoseTrack, Vec<PoseWarning>), PoseError> {
    let mut topics: BTreeMap<String, String> = BTreeMap::new();
    let mut read: BTreeMap<String, Result<Read, PoseError>> = BTreeMap::new();
    let mut warnings = Vec::new();
    for (file, size) in files {
        let limit = usize::try_from(size.max(MAX_RECORD)).unwrap_or(usize::MAX);
        let options = mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(limit);
        let mut reader = mcap::io::MessageReader::new_with_options(file, options);
        loop {
            // The mcap crate (0.26) can panic on a damaged file (an overflow in its reader,
            // found by fuzzing): an error for the file. Only its reader is guarded, so that a
            // panic of ours is never hidden.
            let next = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.next()))
                .map_err(|_| {
                    error("not a readable MCAP file: the MCAP reader failed on a damaged record")
                })?;
            let Some(m) = next else {
                break;
            };
            let m = m.map_err(|e| error(format!("not a readable MCAP file: {e}")))?;
            let on = &m.channel.topic;
            let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            // Keyed once a topic, not cloned per message: an image topic beside passes
            // thousands.
            if !topics.contains_key(on) {
                topics.insert(on.clone(), schema.to_string());
            }
            if !TYPES.contains(&schema) {
                continue;
            }
            if !read.contains_key(on) {
                read.insert(on.clone(), Ok(Read::default()));
            }
            let Some(Ok(r)) = read.get_mut(on) else {
                continue;
            };
            r.messages += 1;
            let place = format!("message {} on {on}", r.messages);
            // A message that cannot be read fails its topic, said if that topic is the one.
            let decoded = if m.channel.message_encoding != "cdr" {
                Err(error(format!(
                    "{place} is encoded as \"{}\", not CDR as ROS 2 writes it",
                    m.channel.message_encoding
                )))
            } else {
                decode(schema, &m.data).map_err(|e| error(format!("{place}: {e}")))
            };
            let mut mine = Vec::new();
            let taken = decoded.and_then(|d| match d {
                Decoded::Pose(t, pose) => {
                    r.samples.push((t, checked(pose, &place, &mut mine)?));
                    Ok(())
                }
                Decoded::Links(l) => l.into_iter().try_for_each(|mut link| {
                    link.pose = checked(link.pose, &place, &mut mine)?;
                    r.links.push(link);
                    Ok(())
                }),
            });
            match taken {
                Ok(()) => warnings.extend(mine.into_iter().map(|w| (on.clone(), w))),
                Err(e) => {
                    read.insert(on.clone(), Err(e));
                }
            }
        }
    }
    let listed = || {
        topics
            .iter()
            .map(|(t, s)| format!("{t} ({})", if s.is_empty() { "no schema" } else { s }))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let topic = match &selection.topic {
        Some(t) => t.clone(),
        None => {
            // With `frame`, a topic of transforms; without, one of poses.
            let tf = |t: &String| topics.get(t).is_some_and(|s| s == TF_MESSAGE);
            let readable: Vec<&String> = read
                .keys()
                .filter(|t| !t.ends_with("tf_static") && tf(t) == selection.frame.is_some())
                .collect();
            match readable[..] {
                [one] => one.clone(),
                [] if selection.frame.is_none() && read.keys().any(tf) => {
                    return Err(error(
                        "the bag's poses are transforms: set `frame` to the camera's frame id \
                         (and `parent` to the fixed frame)",
                    ));
                }
                [] => {
                    return Err(error(format!(
                        "the bag has no messages of a type posesidecar reads ({}); its topics: \
                         {}",
                        TYPES.join(", "),
                        listed()
                    )));
                }
                _ => {
                    return Err(error(format!(
                        "the bag has several {} topics: set `topic` to one of {}",
                        if selection.frame.is_some() {
                            "transform"
                        } else {
                            "pose"
                        },
                        readable
                            .iter()
                            .map(|t| t.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )));
                }
            }
        }
    };
    let Some(schema) = topics.get(&topic).cloned() else {
        return Err(error(format!(
            "no topic \"{topic}\" with messages in the bag; its topics: {}",
            listed()
        )));
    };
    if !TYPES.contains(&schema.as_str()) {
        return Err(error(format!(
            "topic {topic} is {}, not a type posesidecar reads ({})",
            if schema.is_empty() {
                "without a schema"
            } else {
                &schema
            },
            TYPES.join(", ")
        )));
    }
    let mut taken = read
        .remove(&topic)
        .expect("a readable topic with messages")?;
    warnings.retain(|(on, _)| *on == topic || static_topic(&topic).as_ref() == Some(on));
    let samples = if schema == TF_MESSAGE {
        let Some(frame) = selection.frame.as_deref() else {
            return Err(error(format!(
                "topic {topic} holds transforms: set `frame` to the camera's frame id (and \
                 `parent` to the fixed frame)"
            )));
        };
        if let Some(statics) = static_topic(&topic).and_then(|t| read.remove(&t)) {
            taken.links.extend(statics?.links);
        }
        let samples = chain_poses(taken.links, frame, selection.parent.as_deref(), &topic)?;
        if samples.is_empty() {
            return Err(error(format!(
                "the transforms on {topic} from \"{}\" to \"{frame}\" never overlap in time",
                selection.parent.as_deref().unwrap_or("the root")
            )));
        }
        samples
    } else {
        taken.samples
    };
    let track = PoseTrack::from_samples(samples).map_err(|e| error(format!("on {topic}: {e}")))?;
    Ok((track, warnings.into_iter().map(|(_, w)| w).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw(deg: f64) -> [f64; 4] {
        let h = deg.to_radians() / 2.0;
        [0.0, 0.0, h.sin(), h.cos()]
    }

    #[test]
    fn composing_follows_the_chain() {
        // A frame 1 m along x turned 90° about z, then 1 m along its own x: (1, 1, 0), 180°.
        let a = Pose {
            position: [1.0, 0.0, 0.0],
            orientation: yaw(90.0),
        };
        let c = compose(&a, &a);
        assert!((c.position[0] - 1.0).abs() < 1e-12 && (c.position[1] - 1.0).abs() < 1e-12);
        let y = yaw(180.0);
        assert!(
            c.orientation
                .iter()
                .zip(y)
                .all(|(a, b)| (a - b).abs() < 1e-12)
        );
    }

    #[test]
    fn a_record_longer_than_its_file_is_refused_before_it_is_allocated() {
        // What the fuzzer found: a record saying it is 2⁴⁸ bytes long was allocated first.
        let mut bag = MCAP_MAGIC.to_vec();
        bag.push(0x03);
        bag.extend((1u64 << 48).to_le_bytes());
        bag.extend([0; 16]);
        let e = parse_mcap([(&bag[..], bag.len() as u64)], &Selection::default())
            .err()
            .unwrap();
        assert!(e.message.contains("not a readable MCAP file"), "{e}");
    }

    #[test]
    fn a_record_within_the_limit_but_past_its_file_s_end_is_refused() {
        // What the ten-million fuzzing run kept as slow: a 21-byte file whose header record
        // says it is 160 MiB long, within `MAX_RECORD`. The crate sizes its buffer to it
        // before it finds the end; the file is then refused, not read as a bag.
        let mut bag = MCAP_MAGIC.to_vec();
        bag.push(0x01);
        bag.extend(0x0a00_0004u64.to_le_bytes());
        bag.extend([0; 4]);
        assert!(0x0a00_0004 < MAX_RECORD && bag.len() == 21);
        let e = parse_mcap([(&bag[..], bag.len() as u64)], &Selection::default())
            .err()
            .unwrap();
        assert!(e.message.contains("not a readable MCAP file"), "{e}");
    }

    #[test]
    fn a_file_the_mcap_reader_panics_on_is_an_error() {
        // What the fuzzer found in the mcap crate: an overflow in its reader (a panic where
        // overflow checks are on, as in this test's build).
        let mut bag = [0u8; 105];
        bag[..8].copy_from_slice(MCAP_MAGIC);
        bag[17..21].copy_from_slice(&[6, 31, 31, 31]);
        bag[58] = 1;
        bag[96] = 44;
        let e = parse_mcap([(&bag[..], bag.len() as u64)], &Selection::default())
            .err()
            .unwrap();
        assert!(e.message.contains("not a readable MCAP file"), "{e}");
    }

    #[test]
    fn cdr_that_is_cut_short_or_not_cdr_is_refused() {
        // A PoseStamped's header alone.
        let mut m = vec![0, 1, 0, 0];
        m.extend(5i32.to_le_bytes());
        m.extend(0u32.to_le_bytes());
        m.extend(4u32.to_le_bytes());
        m.extend(b"map\0");
        let e = decode(POSE_STAMPED, &m).err().unwrap();
        assert!(e.contains("before its pose"), "{e}");
        let e = decode(POSE_STAMPED, &[0, 7, 0, 0]).err().unwrap();
        assert!(e.contains("0x0007"), "{e}");
        let mut tf = vec![0, 1, 0, 0];
        tf.extend(u32::MAX.to_le_bytes());
        let e = decode(TF_MESSAGE, &tf).err().unwrap();
        assert!(e.contains("transforms in 8 bytes"), "{e}");
    }
}
