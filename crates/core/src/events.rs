// SPDX-License-Identifier: MPL-2.0
// Events out of the per-frame alarm, the shape camera-system users know (Frigate, Home
// Assistant): one event per incident, `new` when the alarm rises, `update` while it lasts (when
// its peak or its regions grow, at most every `update_interval`), `end` once the alarm has been
// down for `end_after`. An event longer than `max_duration` is ended and a new one begun, so
// that a change that stays (a parked car) still gives a closed record now and then.
//
// Times are the buffers' timestamps (nanoseconds): on a file processed faster than real time,
// "2 s without an alarm" is 2 s of footage, not of the host's clock. A gap in the frames as
// long as `end_after` (a seek, a stalled source) ends an event as an alarm down would: nothing
// was seen to be changed during it.

use std::collections::{BTreeSet, VecDeque};

use crate::pose::Pose;

/// Distinct units kept per event: an event that matches more (a long walk in alarm) keeps the
/// first ones and counts the rest.
pub const MAX_EVENT_UNITS: usize = 256;

/// How the alarm becomes events; times in nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventSettings {
    /// The alarm down this long ends the event.
    pub end_after: u64,
    /// An event this long is ended and a new one begun; 0 for no bound.
    pub max_duration: u64,
    /// Updates no more often than this.
    pub update_interval: u64,
}

impl Default for EventSettings {
    fn default() -> Self {
        EventSettings {
            end_after: 2_000_000_000,
            max_duration: 600_000_000_000,
            update_interval: 1_000_000_000,
        }
    }
}

/// What an event is of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EventKind {
    /// Something in the view changed: the alarm.
    #[default]
    Change,
    /// Nearly all of the view the memory knows changed at once, for a while: the camera was
    /// covered, turned, knocked out of focus.
    Tamper,
}

impl EventKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Change => "change",
            EventKind::Tamper => "tamper",
        }
    }
}

/// A cell counts towards a tampering when it scores above this fraction of the frame's
/// threshold: out of focus, most of the view's cells rise, but many only part of the way (on
/// the room of photographs, above the threshold itself a defocused camera's share falls to
/// 0.11 for seconds on end, as low as a large new object's; above half of it, to 0.38).
pub const TAMPER_CELL_FRACTION: f64 = 0.5;

/// When a frame is part of a tampering: the share of its explored cells above
/// `TAMPER_CELL_FRACTION` of the threshold, averaged over `window` ns, at least `share`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TamperSettings {
    /// 0 turns tamper events off.
    pub share: f64,
    pub window: u64,
}

impl Default for TamperSettings {
    /// 30 % of the view, over a second: between what new objects and the unchanged walk
    /// reach on the room of photographs and what a covered, turned or defocused camera does
    /// (plugin-docs/changeevents.md has the figures).
    fn default() -> Self {
        TamperSettings {
            share: 0.3,
            window: 1_000_000_000,
        }
    }
}

/// What the tamper rule makes of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TamperState {
    /// The mean changed share over the window.
    pub mean: f64,
    /// The mean is at least the share: the frame is part of a tampering.
    pub tampered: bool,
    /// This frame alone reaches the share: the view is not steady enough for a change event
    /// to begin or go on (a tampering's first frames, before the mean reaches it).
    pub unsteady: bool,
}

/// The changed shares of the last `window` ns of frames.
#[derive(Debug, Default)]
pub struct TamperRule {
    settings: TamperSettings,
    shares: VecDeque<(u64, f64)>,
}

impl TamperRule {
    pub fn new(settings: TamperSettings) -> Self {
        TamperRule {
            settings,
            shares: VecDeque::new(),
        }
    }

    pub fn set_settings(&mut self, settings: TamperSettings) {
        self.settings = settings;
    }

    /// Takes a frame at `t` with the share `share` of its explored cells above
    /// `TAMPER_CELL_FRACTION` of the threshold.
    pub fn observe(&mut self, t: u64, share: f64) -> TamperState {
        let s = self.settings;
        // A timestamp going back (a new segment) starts the window afresh.
        if self.shares.back().is_some_and(|&(last, _)| last > t) {
            self.shares.clear();
        }
        self.shares.push_back((t, share));
        while self
            .shares
            .front()
            .is_some_and(|&(first, _)| t.saturating_sub(first) >= s.window.max(1))
        {
            self.shares.pop_front();
        }
        let mean = self.shares.iter().map(|&(_, v)| v).sum::<f64>() / self.shares.len() as f64;
        let on = s.share > 0.0;
        TamperState {
            mean,
            tampered: on && mean >= s.share,
            unsteady: on && share >= s.share,
        }
    }
}

/// A rectangle of the image, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Rect {
    pub fn area(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &Rect) -> Rect {
        let x0 = self.x.min(other.x);
        let y0 = self.y.min(other.y);
        let x1 = (u64::from(self.x) + u64::from(self.width))
            .max(u64::from(other.x) + u64::from(other.width));
        let y1 = (u64::from(self.y) + u64::from(self.height))
            .max(u64::from(other.y) + u64::from(other.height));
        Rect {
            x: x0,
            y: y0,
            width: (x1 - u64::from(x0)).min(u64::from(u32::MAX)) as u32,
            height: (y1 - u64::from(y0)).min(u64::from(u32::MAX)) as u32,
        }
    }
}

/// When a frame was, on the stream's clocks (`None` where unknown).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Times {
    pub timestamp: u64,
    pub stream_time: Option<u64>,
    pub running_time: Option<u64>,
}

/// One frame, as the events need it.
#[derive(Clone, Debug)]
pub struct Observation<'a> {
    pub times: Times,
    pub alarm: bool,
    pub score: f64,
    pub unit: u32,
    pub pose: Option<Pose>,
    pub regions: &'a [Rect],
    /// The frame carries the memory's picture of the place (a reference image).
    pub reference: bool,
}

/// An event: an incident from the alarm's rise to its end.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub id: String,
    pub kind: EventKind,
    pub start: Times,
    pub peak: Times,
    /// The last frame in alarm: the end, once the event has ended.
    pub last: Times,
    pub ended: bool,
    pub peak_score: f64,
    pub peak_unit: u32,
    pub peak_pose: Option<Pose>,
    /// The peak frame came with a reference image.
    pub peak_reference: bool,
    /// The regions of the peak frame, and of every frame in alarm: their union, their largest.
    pub peak_regions: Vec<Rect>,
    pub union: Option<Rect>,
    pub largest: Option<Rect>,
    /// Units matched by frames in alarm, in order, the first `MAX_EVENT_UNITS` distinct ones.
    pub units: Vec<u32>,
    pub units_left_out: u64,
    /// Frames in alarm.
    pub frames: u64,
}

/// What an event notice says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoticeKind {
    New,
    Update,
    End,
}

impl NoticeKind {
    pub fn as_str(self) -> &'static str {
        match self {
            NoticeKind::New => "new",
            NoticeKind::Update => "update",
            NoticeKind::End => "end",
        }
    }
}

/// An event, as it stands when its notice is given.
#[derive(Clone, Debug, PartialEq)]
pub struct Notice {
    pub kind: NoticeKind,
    pub event: Event,
    /// The peak moved since the last notice (a snapshot is due).
    pub peak_moved: bool,
}

#[derive(Debug)]
struct Open {
    event: Event,
    seen_units: BTreeSet<u32>,
    last_notice: u64,
    changed_since_notice: bool,
    peak_moved: bool,
}

/// Turns frames into event notices.
#[derive(Debug, Default)]
pub struct EventTracker {
    settings: EventSettings,
    kind: EventKind,
    open: Option<Open>,
}

impl EventTracker {
    pub fn new(settings: EventSettings) -> Self {
        EventTracker::of_kind(settings, EventKind::Change)
    }

    /// A tracker whose events are of `kind`.
    pub fn of_kind(settings: EventSettings, kind: EventKind) -> Self {
        EventTracker {
            settings,
            kind,
            open: None,
        }
    }

    pub fn set_settings(&mut self, settings: EventSettings) {
        self.settings = settings;
    }

    /// The event open, as it stands.
    pub fn open(&self) -> Option<&Event> {
        self.open.as_ref().map(|o| &o.event)
    }

    /// Takes a frame; `new_id` names an event that starts at it. Returns the notices due, in
    /// order (an `end` before the `new` of the event that follows it).
    pub fn observe(&mut self, o: &Observation, new_id: impl FnOnce() -> String) -> Vec<Notice> {
        let t = o.times.timestamp;
        let mut notices = Vec::new();
        let quiet_for = |open: &Open| t.saturating_sub(open.event.last.timestamp);
        if self
            .open
            .as_ref()
            .is_some_and(|open| quiet_for(open) >= self.settings.end_after.max(1))
        {
            notices.extend(self.finish());
        }
        if o.alarm
            && self.settings.max_duration > 0
            && self.open.as_ref().is_some_and(|open| {
                t.saturating_sub(open.event.start.timestamp) >= self.settings.max_duration
            })
        {
            notices.extend(self.finish());
        }
        match (&mut self.open, o.alarm) {
            (None, true) => {
                let mut open = Open {
                    event: Event {
                        id: new_id(),
                        kind: self.kind,
                        start: o.times,
                        peak: o.times,
                        last: o.times,
                        ended: false,
                        peak_score: o.score,
                        peak_unit: o.unit,
                        peak_pose: o.pose,
                        peak_reference: o.reference,
                        peak_regions: o.regions.to_vec(),
                        union: None,
                        largest: None,
                        units: Vec::new(),
                        units_left_out: 0,
                        frames: 0,
                    },
                    seen_units: BTreeSet::new(),
                    last_notice: t,
                    changed_since_notice: false,
                    peak_moved: false,
                };
                open.take(o);
                notices.push(Notice {
                    kind: NoticeKind::New,
                    event: open.event.clone(),
                    peak_moved: true,
                });
                open.changed_since_notice = false;
                open.peak_moved = false;
                self.open = Some(open);
            }
            (Some(open), alarm) => {
                if alarm {
                    open.take(o);
                }
                if open.changed_since_notice
                    && t.saturating_sub(open.last_notice) >= self.settings.update_interval
                {
                    notices.push(Notice {
                        kind: NoticeKind::Update,
                        event: open.event.clone(),
                        peak_moved: open.peak_moved,
                    });
                    open.last_notice = t;
                    open.changed_since_notice = false;
                    open.peak_moved = false;
                }
            }
            (None, false) => {}
        }
        notices
    }

    /// Ends the open event, if any (at end of stream, a flush, a stop): its end is its last
    /// frame in alarm.
    pub fn finish(&mut self) -> Option<Notice> {
        let open = self.open.take()?;
        let mut event = open.event;
        event.ended = true;
        Some(Notice {
            kind: NoticeKind::End,
            event,
            peak_moved: open.peak_moved,
        })
    }
}

/// Change events and tamper events of one camera, and the rule between them: a tampering
/// (most of the view the memory knows changed at once, for a while) is an event of its own, and
/// while it lasts, and while the view is not steady, no change event begins or goes on (the
/// alarm then is the tampering's).
#[derive(Debug, Default)]
pub struct Incidents {
    change: EventTracker,
    tamper: EventTracker,
    rule: TamperRule,
}

impl Incidents {
    pub fn new(events: EventSettings, tamper: TamperSettings) -> Self {
        Incidents {
            change: EventTracker::of_kind(events, EventKind::Change),
            tamper: EventTracker::of_kind(events, EventKind::Tamper),
            rule: TamperRule::new(tamper),
        }
    }

    pub fn set_settings(&mut self, events: EventSettings, tamper: TamperSettings) {
        self.change.set_settings(events);
        self.tamper.set_settings(events);
        self.rule.set_settings(tamper);
    }

    /// The event of `kind` open, as it stands.
    pub fn open(&self, kind: EventKind) -> Option<&Event> {
        match kind {
            EventKind::Change => self.change.open(),
            EventKind::Tamper => self.tamper.open(),
        }
    }

    /// Takes a frame, `changed_share` the share of its explored cells above
    /// `TAMPER_CELL_FRACTION` of the threshold (0 for a frame of a place not explored);
    /// `new_id` names the events that start at it. Returns the change event's notices, then
    /// the tamper event's, each in order. A tamper event carries the mean share as its score,
    /// and no regions or reference.
    pub fn observe(
        &mut self,
        o: &Observation,
        changed_share: f64,
        mut new_id: impl FnMut() -> String,
    ) -> Vec<Notice> {
        let tampering = self.rule.observe(o.times.timestamp, changed_share);
        let tamper_notices = self.tamper.observe(
            &Observation {
                alarm: tampering.tampered,
                score: tampering.mean,
                regions: &[],
                reference: false,
                ..*o
            },
            &mut new_id,
        );
        let mut notices: Vec<Notice> = if self.tamper.open().is_some() {
            self.change.finish().into_iter().collect()
        } else {
            self.change.observe(
                &Observation {
                    alarm: o.alarm && !tampering.unsteady,
                    ..*o
                },
                new_id,
            )
        };
        notices.extend(tamper_notices);
        notices
    }

    /// Ends what is open (end of stream, detection off): the change event's end, then the
    /// tamper event's.
    pub fn finish(&mut self) -> Vec<Notice> {
        self.change
            .finish()
            .into_iter()
            .chain(self.tamper.finish())
            .collect()
    }
}

impl Open {
    /// A frame in alarm joins the event.
    fn take(&mut self, o: &Observation) {
        let e = &mut self.event;
        e.frames += 1;
        e.last = o.times;
        if o.score > e.peak_score || e.frames == 1 {
            e.peak_score = o.score;
            e.peak = o.times;
            e.peak_unit = o.unit;
            e.peak_pose = o.pose;
            e.peak_reference = o.reference;
            e.peak_regions = o.regions.to_vec();
            self.peak_moved = true;
            self.changed_since_notice = true;
        }
        for r in o.regions {
            let union = e.union.map_or(*r, |u| u.union(r));
            if e.union != Some(union) {
                e.union = Some(union);
                self.changed_since_notice = true;
            }
            if e.largest.is_none_or(|l| r.area() > l.area()) {
                e.largest = Some(*r);
            }
        }
        if !self.seen_units.contains(&o.unit) {
            if self.seen_units.len() < MAX_EVENT_UNITS {
                self.seen_units.insert(o.unit);
                e.units.push(o.unit);
            } else {
                e.units_left_out += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_tamper_rule_is_the_mean_share_over_its_window() {
        let mut rule = TamperRule::new(TamperSettings {
            share: 0.25,
            window: 1000 * MS,
        });
        // Ten frames a second: a steady view, then one frame of 0.5 (unsteady, not tampered),
        // then a run of 0.3s (unsteady each, tampered once their mean is).
        for k in 0..10 {
            let s = rule.observe(k * 100 * MS, 0.02);
            assert!(!s.tampered && !s.unsteady);
        }
        let s = rule.observe(1000 * MS, 0.5);
        assert!(s.unsteady && !s.tampered, "{s:?}");
        let mut first = None;
        for k in 11..30 {
            let s = rule.observe(k * 100 * MS, 0.3);
            assert!(s.unsteady);
            if s.tampered && first.is_none() {
                first = Some(k);
            }
        }
        // The window holds ten frames: two of 0.02, the 0.5 and seven of 0.3 first reach 0.25
        // (0.264; six of 0.3 give 0.236).
        assert_eq!(first, Some(17));
        // Off at 0.
        let mut off = TamperRule::new(TamperSettings {
            share: 0.0,
            window: 1000 * MS,
        });
        assert_eq!(
            off.observe(0, 1.0),
            TamperState {
                mean: 1.0,
                tampered: false,
                unsteady: false
            }
        );
    }

    fn at(ms: u64) -> Times {
        Times {
            timestamp: ms * MS,
            stream_time: Some(ms * MS),
            running_time: Some(ms * MS),
        }
    }

    /// Frames every 100 ms with the alarm from `alarm`, scores `score(k)`; the notices as
    /// (kind, event index, frame time in ms).
    fn run(
        settings: EventSettings,
        alarm: impl Fn(u64) -> bool,
        frames: u64,
    ) -> (Vec<(NoticeKind, String, u64)>, Vec<Notice>) {
        let mut tracker = EventTracker::new(settings);
        let mut ids = 0;
        let mut all = Vec::new();
        let mut out = Vec::new();
        let region = [Rect {
            x: 10,
            y: 10,
            width: 5,
            height: 5,
        }];
        for k in 0..frames {
            let o = Observation {
                times: at(k * 100),
                alarm: alarm(k),
                score: (k % 7) as f64,
                unit: (k % 3) as u32,
                pose: None,
                regions: if alarm(k) { &region } else { &[] },
                reference: false,
            };
            for n in tracker.observe(&o, || {
                ids += 1;
                format!("e{ids}")
            }) {
                out.push((n.kind, n.event.id.clone(), k * 100));
                all.push(n);
            }
        }
        if let Some(n) = tracker.finish() {
            out.push((n.kind, n.event.id.clone(), frames * 100));
            all.push(n);
        }
        (out, all)
    }

    #[test]
    fn one_incident_is_one_event_new_updates_end() {
        let (notices, all) = run(EventSettings::default(), |k| (10..40).contains(&k), 100);
        use NoticeKind::*;
        assert_eq!(notices.first(), Some(&(New, "e1".into(), 1000)));
        assert!(notices.iter().all(|n| n.1 == "e1"));
        assert_eq!(
            notices.last(),
            Some(&(End, "e1".into(), 5900)),
            "{notices:?}"
        );
        // Updates at most a second apart, between them.
        let updates: Vec<u64> = notices
            .iter()
            .filter(|n| n.0 == Update)
            .map(|n| n.2)
            .collect();
        assert!(!updates.is_empty());
        assert!(
            updates.windows(2).all(|w| w[1] - w[0] >= 1000),
            "{updates:?}"
        );
        let end = &all.last().unwrap().event;
        assert!(end.ended);
        assert_eq!((end.start, end.last, end.frames), (at(1000), at(3900), 30));
        assert_eq!(end.peak_score, 6.0);
        assert_eq!(end.units, vec![1, 2, 0]);
    }

    #[test]
    fn a_dip_shorter_than_end_after_does_not_split_and_a_longer_one_does() {
        let short = |k: u64| (10..20).contains(&k) || (35..45).contains(&k);
        let (n, _) = run(EventSettings::default(), short, 100);
        let ids: BTreeSet<_> = n.iter().map(|n| n.1.clone()).collect();
        assert_eq!(ids.len(), 1, "a 1.5 s dip: {n:?}");
        let long = |k: u64| (10..20).contains(&k) || (45..55).contains(&k);
        let (n, _) = run(EventSettings::default(), long, 100);
        let kinds: Vec<_> = n.iter().filter(|n| n.0 != NoticeKind::Update).collect();
        use NoticeKind::*;
        assert_eq!(
            kinds
                .iter()
                .map(|n| (n.0, n.1.as_str(), n.2))
                .collect::<Vec<_>>(),
            vec![
                (New, "e1", 1000),
                (End, "e1", 3900),
                (New, "e2", 4500),
                (End, "e2", 7400)
            ]
        );
    }

    #[test]
    fn no_alarm_no_event_and_a_long_alarm_is_split_at_max_duration() {
        let (n, _) = run(EventSettings::default(), |_| false, 200);
        assert!(n.is_empty());
        let settings = EventSettings {
            max_duration: 5_000 * MS,
            ..EventSettings::default()
        };
        let (n, all) = run(settings, |_| true, 120);
        let starts: Vec<_> = n
            .iter()
            .filter(|n| n.0 == NoticeKind::New)
            .map(|n| n.2)
            .collect();
        assert_eq!(starts, vec![0, 5000, 10000]);
        let ends: Vec<_> = all
            .iter()
            .filter(|n| n.kind == NoticeKind::End)
            .map(|n| (n.event.start.timestamp / MS, n.event.last.timestamp / MS))
            .collect();
        assert_eq!(ends, vec![(0, 4900), (5000, 9900), (10000, 11900)]);
    }

    #[test]
    fn unions_and_the_largest_region() {
        let a = Rect {
            x: 0,
            y: 0,
            width: 10,
            height: 10,
        };
        let b = Rect {
            x: 20,
            y: 5,
            width: 4,
            height: 30,
        };
        assert_eq!(
            a.union(&b),
            Rect {
                x: 0,
                y: 0,
                width: 24,
                height: 35
            }
        );
        let mut t = EventTracker::default();
        t.set_settings(EventSettings::default());
        for (k, regions) in [vec![a], vec![b], vec![]].iter().enumerate() {
            t.observe(
                &Observation {
                    times: at(k as u64 * 100),
                    alarm: true,
                    score: 1.0,
                    unit: 0,
                    pose: None,
                    regions,
                    reference: false,
                },
                || "x".into(),
            );
        }
        let e = t.finish().unwrap().event;
        assert_eq!(e.union, Some(a.union(&b)));
        assert_eq!(e.largest, Some(b));
        assert_eq!(
            e.peak_regions,
            vec![a],
            "the first frame's score is not beaten"
        );
    }

    #[test]
    fn a_tampering_is_its_own_event_and_holds_change_events_off() {
        let mut incidents = Incidents::new(
            EventSettings::default(),
            TamperSettings {
                share: 0.3,
                window: 1000 * MS,
            },
        );
        let region = [Rect {
            x: 1,
            y: 1,
            width: 4,
            height: 4,
        }];
        let mut ids = 0;
        let mut notices = Vec::new();
        // Ten frames a second, in alarm throughout: 3 s of an object (a tenth of the cells),
        // then 5 s of a covered camera (every cell), then 5 s of the object again, then 1 s
        // of nothing.
        for k in 0..140u64 {
            let share = if (30..80).contains(&k) { 1.0 } else { 0.1 };
            let o = Observation {
                times: at(k * 100),
                alarm: k < 130,
                score: 2.0,
                unit: 0,
                pose: None,
                regions: &region,
                reference: true,
            };
            for n in incidents.observe(&o, share, || {
                ids += 1;
                format!("e{ids}")
            }) {
                notices.push((n.kind, n.event.kind, n.event.id.clone(), k));
                if n.event.kind == EventKind::Tamper {
                    assert!(n.event.peak_regions.is_empty() && !n.event.peak_reference);
                    assert!(n.event.peak_score > 0.3);
                }
            }
            if incidents.open(EventKind::Tamper).is_some() {
                assert!(incidents.open(EventKind::Change).is_none(), "frame {k}");
            }
        }
        notices.extend(
            incidents
                .finish()
                .into_iter()
                .map(|n| (n.kind, n.event.kind, n.event.id, 140)),
        );
        let starts_and_ends: Vec<_> = notices
            .iter()
            .filter(|n| n.0 != NoticeKind::Update)
            .map(|(n, kind, id, k)| (*n, *kind, id.as_str(), *k))
            .collect();
        use {EventKind::*, NoticeKind::*};
        assert_eq!(
            starts_and_ends,
            [
                (New, Change, "e1", 0),
                // The covered camera's first frames are unsteady: the change event takes no
                // more of them, and ends when the tampering's mean reaches the share (its
                // third frame: (7 × 0.1 + 3 × 1) / 10 = 0.37).
                (End, Change, "e1", 32),
                (New, Tamper, "e2", 32),
                // The mean falls under the share after frame 86, and the tamper event ends
                // 2 s (end_after) later; until then the object's alarm is the tampering's,
                // then it is a change event again.
                (New, Change, "e3", 106),
                (End, Tamper, "e2", 106),
                (End, Change, "e3", 140),
            ]
        );
    }
}
