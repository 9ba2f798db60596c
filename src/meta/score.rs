// SPDX-License-Identifier: MPL-2.0
// How surprising a frame was for the memory, cell by cell, and how it was judged.

use gst::meta::CustomMeta;

use super::{
    MetaError, SCORE_META_NAME, add_structure, get_bool, get_f64, get_u32, get_words, le_bytes,
    meta_error, optional, words,
};
use crate::core::detector::{Judgement, ThresholdSource};
use crate::core::memory::strips::worst_strip;

/// How surprising a frame was for the memory, and what the memory expected.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreMeta {
    pub score: f64,
    pub threshold: f64,
    pub changed: bool,
    /// The best-matching unit of the memory.
    pub unit: u32,
    /// The expected counts, scaled to the frame's `pixels`, laid out as the histogram's.
    pub expected: Vec<f32>,
    /// The temporal rule's alarm: enough of the last frames were judged changed.
    pub alarm: bool,
    /// With `scoring=strips`: each strip's score and best match, in order.
    pub strips: Vec<StripScore>,
    /// The frame's light relative to the memory's, as `gngmemory light-tolerance` estimated
    /// it (1 when not estimated).
    pub light: f64,
    /// Which rule set `threshold`.
    pub threshold_rule: ThresholdSource,
    /// What the frame was judged: `changed` (as `changed`), `unchanged` or `unexplored`.
    pub state: Judgement,
    /// With strips and a pose: each cell's coverage, the share of it a unit near the frame saw
    /// within the match's reach, laid out as `strips`; empty when every cell is explored.
    pub coverage: Vec<f32>,
    /// The share of the frame's cells explored.
    pub explored: f64,
}

impl Default for ScoreMeta {
    /// An unchanged frame, fully explored, of score 0 against no threshold.
    fn default() -> Self {
        ScoreMeta {
            score: 0.0,
            threshold: 0.0,
            changed: false,
            unit: 0,
            expected: Vec::new(),
            alarm: false,
            strips: Vec::new(),
            light: 1.0,
            threshold_rule: ThresholdSource::None,
            state: Judgement::Unchanged,
            coverage: Vec::new(),
            explored: 1.0,
        }
    }
}

/// One strip's score and the strip of the memory it matched best.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripScore {
    pub score: f32,
    /// The unit matched.
    pub unit: u32,
    /// Which of the unit's strips (the frame's strip plus the shift).
    pub strip: u32,
}

impl ScoreMeta {
    /// The explored strip (cell) that gave the frame's score, with strips.
    pub fn worst_strip(&self) -> Option<usize> {
        worst_strip(self.strips.iter().enumerate().map(|(k, m)| {
            if self.is_explored(k) {
                f64::from(m.score)
            } else {
                f64::NEG_INFINITY
            }
        }))
        .filter(|&k| self.is_explored(k))
    }

    /// Whether strip (cell) `k` is explored: every one is when the meta has no coverage.
    pub fn is_explored(&self, k: usize) -> bool {
        self.coverage
            .get(k)
            .is_none_or(|&c| crate::core::memory::coverage::explored(c))
    }

    /// The share of the explored cells that score above `fraction` of the frame's threshold:
    /// how much of the view the memory knows changed at once. 0 without a threshold, an
    /// explored cell, or cells (the paper's one score cannot tell a whole view changed from a
    /// part).
    pub fn share_above(&self, fraction: f64) -> f64 {
        if self.threshold <= 0.0 || self.strips.is_empty() {
            return 0.0;
        }
        let bar = fraction * self.threshold;
        let (mut explored, mut above) = (0usize, 0usize);
        for (k, m) in self.strips.iter().enumerate() {
            if self.is_explored(k) {
                explored += 1;
                above += usize::from(f64::from(m.score) > bar);
            }
        }
        if explored == 0 {
            0.0
        } else {
            above as f64 / explored as f64
        }
    }
}

impl ScoreMeta {
    /// The score of a frame the memory assessed as `a` and the detector decided as `d`.
    pub fn of(a: crate::core::memory::Assessment, d: &crate::core::detector::Decision) -> Self {
        // Coverage is carried only where some cell is unexplored.
        let coverage = if a
            .coverage
            .iter()
            .all(|&c| crate::core::memory::coverage::explored(c))
        {
            Vec::new()
        } else {
            a.coverage
        };
        ScoreMeta {
            score: a.score,
            threshold: d.threshold.unwrap_or(0.0),
            changed: d.changed,
            unit: a.unit as u32,
            expected: a.expected,
            alarm: d.alarm,
            strips: a
                .strips
                .iter()
                .map(|m| StripScore {
                    score: m.score as f32,
                    unit: m.unit as u32,
                    strip: m.strip as u32,
                })
                .collect(),
            light: a.light,
            threshold_rule: d.source,
            state: d.state,
            coverage,
            explored: a.explored,
        }
    }

    /// Attaches the score to `buffer`, replacing any score meta it had. Taken by value: the
    /// meta then holds the expected counts without a copy.
    #[allow(
        clippy::should_implement_trait,
        reason = "named as the other metas' `add`"
    )]
    pub fn add(self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, SCORE_META_NAME, |s| {
            s.set("score", self.score);
            s.set("threshold", self.threshold);
            s.set("changed", self.changed);
            s.set("unit", self.unit);
            s.set("expected", le_bytes(self.expected));
            s.set("alarm", self.alarm);
            s.set("light", self.light);
            s.set("threshold-rule", self.threshold_rule.nick());
            // `changed` decides between changed and the rest; `state` tells unexplored apart.
            let state = match (self.changed, self.state) {
                (true, _) => Judgement::Changed,
                (false, Judgement::Unexplored) => Judgement::Unexplored,
                (false, _) => Judgement::Unchanged,
            };
            s.set("state", state.nick());
            s.set("explored", self.explored);
            if !self.coverage.is_empty() {
                s.set("coverage", le_bytes(self.coverage));
            }
            if !self.strips.is_empty() {
                let scores: Vec<f32> = self.strips.iter().map(|m| m.score).collect();
                let units: Vec<u32> = self.strips.iter().map(|m| m.unit).collect();
                let matches: Vec<u32> = self.strips.iter().map(|m| m.strip).collect();
                s.set("strip-scores", le_bytes(scores));
                s.set("strip-units", le_bytes(units));
                s.set("strip-matches", le_bytes(matches));
            }
        })
    }

    /// Whether the frame on `buffer` was judged changed, without reading the rest of its
    /// score (the expected histogram is most of it): `Ok(None)` when it has no score meta.
    pub fn read_changed(buffer: &gst::BufferRef) -> Result<Option<bool>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, SCORE_META_NAME) else {
            return Ok(None);
        };
        get_bool(SCORE_META_NAME, meta.structure(), "changed").map(Some)
    }

    /// The score on `buffer`: `Ok(None)` when it has none.
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<ScoreMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, SCORE_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = SCORE_META_NAME;
        let floats = |field: &str| -> Result<Vec<f32>, MetaError> {
            Ok(words(&get_words(m, s, field)?)
                .iter()
                .map(|&w| f32::from_le_bytes(w))
                .collect())
        };
        let changed = get_bool(m, s, "changed")?;
        let meta = ScoreMeta {
            score: get_f64(m, s, "score")?,
            threshold: get_f64(m, s, "threshold")?,
            changed,
            unit: get_u32(m, s, "unit")?,
            expected: floats("expected")?,
            // Fields a meta of an earlier version, or of `scoring=paper`, may lack.
            alarm: optional(m, s, "alarm", get_bool, false)?,
            strips: read_strips(s)?,
            light: optional(m, s, "light", get_f64, 1.0)?,
            threshold_rule: match s.get::<&str>("threshold-rule") {
                Ok(nick) => ThresholdSource::from_nick(nick).ok_or_else(|| {
                    meta_error(
                        m,
                        format!(
                            "threshold-rule \"{nick}\" is none of fixed, false-alarm-rate, \
                             sigma, none"
                        ),
                    )
                })?,
                Err(_) if !s.has_field("threshold-rule") => ThresholdSource::None,
                Err(e) => return Err(meta_error(m, format!("threshold-rule: {e}"))),
            },
            state: read_state(s, changed)?,
            coverage: if s.has_field("coverage") {
                floats("coverage")?
            } else {
                Vec::new()
            },
            explored: optional(m, s, "explored", get_f64, 1.0)?,
        };
        meta.check()?;
        Ok(Some(meta))
    }

    /// Refuses a meta whose fields disagree, or that holds what changeoverlay cannot take.
    fn check(&self) -> Result<(), MetaError> {
        let m = SCORE_META_NAME;
        if (self.state == Judgement::Changed) != self.changed {
            return Err(meta_error(
                m,
                format!(
                    "`changed` is {} but `state` is {}: a frame is changed exactly when its \
                     state is",
                    self.changed,
                    self.state.nick()
                ),
            ));
        }
        if !self.coverage.is_empty() && self.coverage.len() != self.strips.len() {
            return Err(meta_error(
                m,
                format!(
                    "{} cells' coverage for {} strip scores: they go together",
                    self.coverage.len(),
                    self.strips.len()
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.explored)
            || self.coverage.iter().any(|c| !(0.0..=1.0).contains(c))
        {
            return Err(meta_error(
                m,
                "`explored` and `coverage` are shares, within 0 and 1",
            ));
        }
        // What changeoverlay computes from these must stay finite.
        if !(self.score.is_finite() && self.threshold.is_finite() && self.light.is_finite()) {
            return Err(meta_error(
                m,
                "`score`, `threshold` and `light` must be finite",
            ));
        }
        if self.expected.iter().any(|e| !e.is_finite() || *e < 0.0) {
            return Err(meta_error(
                m,
                "`expected` holds a negative, NaN or infinite count",
            ));
        }
        if self.strips.iter().any(|st| !st.score.is_finite()) {
            return Err(meta_error(
                m,
                "`strip-scores` holds a NaN or infinite score",
            ));
        }
        Ok(())
    }
}

/// The strips' scores, units and matches of a score meta, which go together; none when it
/// has none (`scoring=paper`).
fn read_strips(s: &gst::StructureRef) -> Result<Vec<StripScore>, MetaError> {
    let m = SCORE_META_NAME;
    let strip_words = |field: &str| {
        if s.has_field(field) {
            get_words(m, s, field).map(|b| words(&b).to_vec())
        } else {
            Ok(Vec::new())
        }
    };
    let (scores, units, matches) = (
        strip_words("strip-scores")?,
        strip_words("strip-units")?,
        strip_words("strip-matches")?,
    );
    if units.len() != scores.len() || matches.len() != scores.len() {
        return Err(meta_error(
            m,
            format!(
                "{} strip scores, {} strip units and {} strip matches: they go together",
                scores.len(),
                units.len(),
                matches.len()
            ),
        ));
    }
    Ok(scores
        .iter()
        .zip(&units)
        .zip(&matches)
        .map(|((&sc, &u), &st)| StripScore {
            score: f32::from_le_bytes(sc),
            unit: u32::from_le_bytes(u),
            strip: u32::from_le_bytes(st),
        })
        .collect())
}

/// The frame's state; a meta from before `state` is changed or unchanged, as `changed` says.
fn read_state(s: &gst::StructureRef, changed: bool) -> Result<Judgement, MetaError> {
    let m = SCORE_META_NAME;
    match s.get::<&str>("state") {
        Ok(nick) => Judgement::from_nick(nick).ok_or_else(|| {
            meta_error(
                m,
                format!("state \"{nick}\" is none of changed, unchanged, unexplored"),
            )
        }),
        Err(_) if !s.has_field("state") => Ok(if changed {
            Judgement::Changed
        } else {
            Judgement::Unchanged
        }),
        Err(e) => Err(meta_error(m, format!("state: {e}"))),
    }
}
