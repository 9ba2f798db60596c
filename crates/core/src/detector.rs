// SPDX-License-Identifier: MPL-2.0
// What `gngmemory` decides for each frame once the memory has scored it, in plain Rust: which
// threshold holds (a fixed one, or the calibrated one and by which rule), what happens without
// a calibration, whether the frame is changed and in alarm (k of the last n frames), whether
// adapt mode learns from it and how slowly, whether to ask colorhist for another gain, and when
// a checkpoint of the model is due.

use std::collections::VecDeque;

use crate::gng::GngParams;
use crate::histogram::Gain;
use crate::memory::Assessment;
use crate::memory::calibration::ThresholdRule;

/// What the memory does with the frames (`gngmemory mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Learn,
    Calibrate,
    Detect,
    Adapt,
}

impl Mode {
    /// Whether the mode writes the model (at EOS, on stop, at checkpoints).
    pub fn writes_model(self) -> bool {
        self != Mode::Detect
    }
}

/// In adapt mode the memory learns from unchanged frames at this fraction of the rates, so
/// that a lasting change is absorbed over many frames, a passing one hardly at all.
pub const ADAPT_RATE: f32 = 0.1;

/// The rates adapt mode learns with.
pub fn adapt_params(params: GngParams) -> GngParams {
    GngParams {
        eps_b: params.eps_b * ADAPT_RATE,
        eps_n: params.eps_n * ADAPT_RATE,
        ..params
    }
}

/// A new gain is asked of colorhist when it differs by this much from the frame's.
pub const LIGHT_REQUEST_STEP: f64 = 0.001;

/// The gain to ask colorhist for, when the light measured (`light`) calls for one that differs
/// by `LIGHT_REQUEST_STEP` or more from the gain the frame was binned with.
pub fn light_request(light: f64, frame_gain: Gain) -> Option<Gain> {
    if !(light.is_finite() && light > 0.0) {
        return None;
    }
    let wanted = Gain::undoing(light);
    ((wanted.to_f64() - frame_gain.to_f64()).abs() >= LIGHT_REQUEST_STEP).then_some(wanted)
}

/// Which rule set a frame's threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThresholdSource {
    /// `threshold`, set by the user.
    Fixed,
    /// The calibration, at the false-alarm rate asked for.
    FalseAlarmRate,
    /// The calibration, mean + `sensitivity`·σ.
    Sigma,
    /// No threshold: nothing is judged changed.
    None,
}

impl ThresholdSource {
    /// The name in the score meta and the `novelty` message.
    pub fn nick(self) -> &'static str {
        match self {
            ThresholdSource::Fixed => "fixed",
            ThresholdSource::FalseAlarmRate => "false-alarm-rate",
            ThresholdSource::Sigma => "sigma",
            ThresholdSource::None => "none",
        }
    }

    pub fn from_nick(nick: &str) -> Option<Self> {
        [
            ThresholdSource::Fixed,
            ThresholdSource::FalseAlarmRate,
            ThresholdSource::Sigma,
            ThresholdSource::None,
        ]
        .into_iter()
        .find(|s| s.nick() == nick)
    }
}

/// How the threshold is chosen: `threshold` > 0 fixes it; else the calibration's, by the
/// false-alarm rate (`false_alarm_rate` > 0) or by mean + `sensitivity`·σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThresholdSettings {
    pub threshold: f64,
    pub false_alarm_rate: f64,
    pub sensitivity: f64,
}

impl ThresholdSettings {
    /// The calibration rule these settings ask for, when the threshold is not fixed.
    pub fn rule(&self) -> Option<ThresholdRule> {
        if self.threshold > 0.0 {
            None
        } else if self.false_alarm_rate > 0.0 {
            Some(ThresholdRule::FalseAlarmRate(self.false_alarm_rate))
        } else {
            Some(ThresholdRule::Sigma(self.sensitivity))
        }
    }

    /// The threshold of a frame, and where it came from, given what the calibration gives
    /// under `rule()` (`calibrated`).
    pub fn choose(&self, calibrated: Option<f64>) -> (Option<f64>, ThresholdSource) {
        match (self.rule(), calibrated) {
            (None, _) => (Some(self.threshold), ThresholdSource::Fixed),
            (Some(ThresholdRule::FalseAlarmRate(_)), Some(t)) => {
                (Some(t), ThresholdSource::FalseAlarmRate)
            }
            (Some(ThresholdRule::Sigma(_)), Some(t)) => (Some(t), ThresholdSource::Sigma),
            (Some(_), None) => (None, ThresholdSource::None),
        }
    }
}

/// The alarm rule: an alarm while at least `min_frames` of the last `window` frames were judged
/// changed (`min_frames` capped at `window`, `window` at least 1).
#[derive(Clone, Debug, Default)]
pub struct AlarmRule {
    recent: VecDeque<bool>,
}

impl AlarmRule {
    /// Takes in one frame's decision and says whether the frame is in alarm.
    pub fn push(&mut self, changed: bool, window: u32, min_frames: u32) -> bool {
        let window = window.max(1) as usize;
        self.recent.push_back(changed);
        while self.recent.len() > window {
            self.recent.pop_front();
        }
        self.recent.iter().filter(|&&c| c).count() >= (min_frames as usize).clamp(1, window)
    }

    /// Forgets the frames seen (after a seek they are not the ones before the next).
    pub fn reset(&mut self) {
        self.recent.clear();
    }
}

/// What a frame was judged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Judgement {
    /// Its score, over the explored cells, is above the threshold.
    Changed,
    /// It is not (or there is no threshold).
    #[default]
    Unchanged,
    /// Too little of it is a view the memory saw from near there to judge it.
    Unexplored,
}

impl Judgement {
    /// The name in the score meta and the `novelty` message (`state`).
    pub fn nick(self) -> &'static str {
        match self {
            Judgement::Changed => "changed",
            Judgement::Unchanged => "unchanged",
            Judgement::Unexplored => "unexplored",
        }
    }

    pub fn from_nick(nick: &str) -> Option<Self> {
        [
            Judgement::Changed,
            Judgement::Unchanged,
            Judgement::Unexplored,
        ]
        .into_iter()
        .find(|j| j.nick() == nick)
    }
}

/// The least share of a frame's cells explored for the frame to be judged (`min-explored`):
/// a quarter, 15 of the default 60 cells.
pub const DEFAULT_MIN_EXPLORED: f64 = 0.25;

/// How frames are judged once scored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecisionSettings {
    pub thresholds: ThresholdSettings,
    /// The alarm rule: at least `min_frames` of the last `window` frames changed.
    pub window: u32,
    pub min_frames: u32,
    /// A frame with a smaller share of its cells explored is `Unexplored`.
    pub min_explored: f64,
}

/// One frame's decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub threshold: Option<f64>,
    pub source: ThresholdSource,
    pub state: Judgement,
    /// `state` is `Changed`.
    pub changed: bool,
    pub alarm: bool,
    /// Adapt mode learns from this frame (it was judged unchanged).
    pub learn: bool,
    /// Calibrate mode records this frame's score.
    pub record: bool,
    /// This is the first frame scored without any threshold: warn once.
    pub warn_uncalibrated: bool,
}

/// The decisions of a stream: its alarm rule, whether it warned of a missing calibration, and
/// when it last saved a checkpoint.
#[derive(Clone, Debug, Default)]
pub struct Detector {
    alarm: AlarmRule,
    warned_uncalibrated: bool,
    last_checkpoint: Option<u64>,
}

impl Detector {
    /// Decides a frame assessed as `a` in `mode`, the calibration giving `calibrated` under
    /// the settings' rule. A frame too little explored is not judged: it is neither changed nor
    /// recorded by calibration (its score is over the few cells seen), and adapt learns it, so
    /// that a patrol fills its memory in as it goes.
    pub fn decide(
        &mut self,
        mode: Mode,
        a: &Assessment,
        calibrated: Option<f64>,
        settings: &DecisionSettings,
    ) -> Decision {
        let (threshold, source) = settings.thresholds.choose(calibrated);
        let judged = a.explored >= settings.min_explored;
        let changed = judged && mode != Mode::Calibrate && threshold.is_some_and(|t| a.score > t);
        let state = if !judged {
            Judgement::Unexplored
        } else if changed {
            Judgement::Changed
        } else {
            Judgement::Unchanged
        };
        let warn_uncalibrated =
            mode != Mode::Calibrate && threshold.is_none() && !self.warned_uncalibrated;
        self.warned_uncalibrated |= warn_uncalibrated;
        let alarm = self
            .alarm
            .push(changed, settings.window, settings.min_frames);
        Decision {
            threshold,
            source,
            state,
            changed,
            alarm,
            learn: mode == Mode::Adapt && !changed,
            record: mode == Mode::Calibrate && judged,
            warn_uncalibrated,
        }
    }

    /// Forgets the frames seen (after a flushing seek).
    pub fn reset(&mut self) {
        self.alarm.reset();
    }

    /// Whether a checkpoint is due at stream time `pts` (ns), saving every `interval` (ns; 0:
    /// never): the first frame starts the clock.
    pub fn checkpoint_due(&mut self, pts: u64, interval: u64) -> bool {
        if interval == 0 {
            return false;
        }
        match self.last_checkpoint {
            None => {
                self.last_checkpoint = Some(pts);
                false
            }
            Some(last) if pts.saturating_sub(last) >= interval => {
                self.last_checkpoint = Some(pts);
                true
            }
            Some(_) => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_alarm_rule_counts_the_last_window() {
        let mut rule = AlarmRule::default();
        let decisions = [true, true, false, true, false, false, true];
        let alarms: Vec<bool> = decisions.iter().map(|&c| rule.push(c, 4, 3)).collect();
        assert_eq!(alarms, [false, false, false, true, false, false, false]);
        // min-frames above the window is capped at the window.
        let mut rule = AlarmRule::default();
        assert!(!rule.push(true, 2, 9));
        assert!(rule.push(true, 2, 9));
        rule.reset();
        assert!(!rule.push(true, 2, 9), "reset forgets the frames seen");
        // A smaller window takes effect at once.
        let mut rule = AlarmRule::default();
        for _ in 0..5 {
            rule.push(false, 5, 1);
        }
        assert!(rule.push(true, 1, 1));
    }

    #[test]
    fn a_fixed_threshold_wins_and_the_rule_is_named() {
        let fixed = ThresholdSettings {
            threshold: 2.0,
            false_alarm_rate: 0.01,
            sensitivity: 3.0,
        };
        assert_eq!(fixed.choose(Some(1.0)), (Some(2.0), ThresholdSource::Fixed));
        let far = ThresholdSettings {
            threshold: 0.0,
            ..fixed
        };
        assert_eq!(far.rule(), Some(ThresholdRule::FalseAlarmRate(0.01)));
        assert_eq!(
            far.choose(Some(1.0)),
            (Some(1.0), ThresholdSource::FalseAlarmRate)
        );
        assert_eq!(far.choose(None), (None, ThresholdSource::None));
        let sigma = ThresholdSettings {
            false_alarm_rate: 0.0,
            ..far
        };
        assert_eq!(sigma.rule(), Some(ThresholdRule::Sigma(3.0)));
        assert_eq!(sigma.choose(Some(1.5)).1, ThresholdSource::Sigma);
        for s in [
            ThresholdSource::Fixed,
            ThresholdSource::FalseAlarmRate,
            ThresholdSource::Sigma,
            ThresholdSource::None,
        ] {
            assert_eq!(ThresholdSource::from_nick(s.nick()), Some(s));
        }
    }

    fn scored(score: f64, explored: f64) -> Assessment {
        Assessment {
            unit: 0,
            expected: Vec::new(),
            score,
            strips: Vec::new(),
            light: 1.0,
            coverage: Vec::new(),
            explored,
            cells_in_view: 1,
        }
    }

    fn settings(threshold: f64) -> DecisionSettings {
        DecisionSettings {
            thresholds: ThresholdSettings {
                threshold,
                false_alarm_rate: 0.01,
                sensitivity: 3.0,
            },
            window: 1,
            min_frames: 1,
            min_explored: DEFAULT_MIN_EXPLORED,
        }
    }

    #[test]
    fn each_mode_decides_as_documented() {
        let settings = settings(1.0);
        let mut d = Detector::default();
        let high = d.decide(Mode::Detect, &scored(2.0, 1.0), None, &settings);
        assert!(high.changed && high.alarm && !high.learn && !high.record);
        assert_eq!(high.state, Judgement::Changed);
        let low = d.decide(Mode::Adapt, &scored(0.5, 1.0), None, &settings);
        assert!(!low.changed && low.learn);
        assert_eq!(low.state, Judgement::Unchanged);
        let high = d.decide(Mode::Adapt, &scored(2.0, 1.0), None, &settings);
        assert!(
            high.changed && !high.learn,
            "adapt never learns a changed frame"
        );
        let c = d.decide(Mode::Calibrate, &scored(9.0, 1.0), None, &settings);
        assert!(!c.changed && c.record, "calibration judges nothing changed");
        // Without a calibrated threshold: nothing changed, a warning once.
        let auto = DecisionSettings {
            thresholds: ThresholdSettings {
                threshold: 0.0,
                ..settings.thresholds
            },
            ..settings
        };
        let first = d.decide(Mode::Detect, &scored(9.0, 1.0), None, &auto);
        let second = d.decide(Mode::Detect, &scored(9.0, 1.0), None, &auto);
        assert!(!first.changed && first.warn_uncalibrated && !second.warn_uncalibrated);
        assert_eq!(first.source, ThresholdSource::None);
    }

    #[test]
    fn a_frame_too_little_explored_is_not_judged() {
        let settings = settings(1.0);
        let mut d = Detector::default();
        let seen = d.decide(Mode::Detect, &scored(2.0, 0.25), None, &settings);
        assert_eq!(
            seen.state,
            Judgement::Changed,
            "a quarter explored is judged"
        );
        let unseen = d.decide(Mode::Detect, &scored(2.0, 0.24), None, &settings);
        assert_eq!(unseen.state, Judgement::Unexplored);
        assert!(!unseen.changed && !unseen.judged());
        let c = d.decide(Mode::Calibrate, &scored(0.5, 0.1), None, &settings);
        assert!(
            !c.record,
            "calibration keeps no score of an unexplored view"
        );
        let a = d.decide(Mode::Adapt, &scored(2.0, 0.1), None, &settings);
        assert!(a.learn, "adapt learns the views it had not seen");
        for j in [
            Judgement::Changed,
            Judgement::Unchanged,
            Judgement::Unexplored,
        ] {
            assert_eq!(Judgement::from_nick(j.nick()), Some(j));
        }
    }

    #[test]
    fn checkpoints_fall_due_every_interval_from_the_first_frame() {
        let mut d = Detector::default();
        let due: Vec<bool> = [0u64, 500, 1000, 1400, 2100, 2200]
            .iter()
            .map(|&t| d.checkpoint_due(t, 1000))
            .collect();
        assert_eq!(due, [false, false, true, false, true, false]);
        assert!(!Detector::default().checkpoint_due(5000, 0));
    }

    #[test]
    fn a_new_gain_is_asked_for_a_thousandth_or_more() {
        assert_eq!(light_request(1.0, Gain::ONE), None);
        assert_eq!(light_request(1.0 / 1.0005, Gain::ONE), None);
        assert_eq!(light_request(0.5, Gain::ONE), Some(Gain::nearest(2.0)));
        assert_eq!(light_request(f64::NAN, Gain::ONE), None);
        assert_eq!(light_request(0.0, Gain::ONE), None);
        // Past the gain's limit, what is asked for is the limit, and once there, nothing more.
        assert_eq!(light_request(0.1, Gain::ONE), Some(Gain::MAX));
        assert_eq!(light_request(0.1, Gain::MAX), None);
        let slow = adapt_params(GngParams::default());
        assert!((slow.eps_b - 0.005).abs() < 1e-9);
    }
}
