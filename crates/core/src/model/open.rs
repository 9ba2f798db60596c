// SPDX-License-Identifier: MPL-2.0
// Opening a stream's model file for a mode, before the first frame: in the modes that write
// it, refuse now what would fail after an hour of learning (a directory, a file that cannot be
// written, another writer), take the writer's lock and clear what a killed save left; load the
// model unless `learn` starts one afresh; start `calibrate`'s calibration anew; and refuse a
// mode that needs an automatic threshold from a model that cannot give one.

use std::fmt;
use std::path::{Path, PathBuf};

use super::{ModelError, WriterLock, check_writable, load, lock_for_writing, remove_stale_temps};
use crate::detector::Mode;
use crate::memory::Memory;
use crate::memory::calibration::ThresholdRule;

/// A model file opened for a mode.
#[derive(Debug)]
pub struct Opened {
    /// The model; `None` when `learn` starts a new one.
    pub memory: Option<Memory>,
    /// The writer's lock, in the modes that write the model.
    pub lock: Option<WriterLock>,
    /// Temporary files of a save that was cut short, removed.
    pub removed: Vec<PathBuf>,
}

/// Why a model file cannot be opened for a mode. Each says what to do in its message.
#[derive(Debug)]
pub enum OpenError {
    /// The model would be written where a directory is.
    IsDirectory(PathBuf),
    /// The model cannot be written there.
    NotWritable(PathBuf, ModelError),
    /// Its lock file cannot be written.
    LockNotWritable(PathBuf, ModelError),
    /// Another writer holds its lock.
    Locked(PathBuf, ModelError),
    /// There is no such file to read.
    Missing(PathBuf, ModelError),
    /// The file cannot be read.
    Unreadable(PathBuf, ModelError),
    /// The file is read and refused (foreign, newer, truncated, corrupt, invalid).
    Refused(PathBuf, ModelError),
    /// An automatic threshold is asked of a model without a calibration.
    NoCalibration(PathBuf),
    /// A false-alarm rate is asked of a model calibrated by a version that kept no scores.
    NoCalibrationSamples(PathBuf),
}

impl OpenError {
    /// The model error beneath, if any.
    pub fn model_error(&self) -> Option<&ModelError> {
        match self {
            OpenError::NotWritable(_, e)
            | OpenError::LockNotWritable(_, e)
            | OpenError::Locked(_, e)
            | OpenError::Missing(_, e)
            | OpenError::Unreadable(_, e)
            | OpenError::Refused(_, e) => Some(e),
            _ => None,
        }
    }
}

fn io_text(e: &ModelError) -> String {
    match e {
        ModelError::Io { error, .. } => error.to_string(),
        other => other.to_string(),
    }
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cannot_write = |f: &mut fmt::Formatter<'_>, p: &Path| {
            write!(f, "Cannot write the model to \"{}\": ", p.display())
        };
        match self {
            OpenError::IsDirectory(p) => {
                cannot_write(f, p)?;
                f.write_str("it is a directory")
            }
            OpenError::NotWritable(p, e) => {
                cannot_write(f, p)?;
                f.write_str(&io_text(e))
            }
            OpenError::LockNotWritable(p, e) => {
                cannot_write(f, p)?;
                write!(f, "its lock file cannot be written: {}", io_text(e))
            }
            OpenError::Locked(p, e) => {
                cannot_write(f, p)?;
                write!(
                    f,
                    "it is {e}; stop that writer or choose another model-location"
                )
            }
            OpenError::Missing(p, _) => write!(
                f,
                "Model file \"{}\" does not exist: learn one first with mode=learn",
                p.display()
            ),
            OpenError::Unreadable(p, e) => write!(
                f,
                "Could not read model file \"{}\": {}",
                p.display(),
                io_text(e)
            ),
            OpenError::Refused(p, e) => {
                write!(f, "Refusing model file \"{}\": it is {e}", p.display())
            }
            OpenError::NoCalibration(p) => write!(
                f,
                "Model \"{}\" has no calibration, so there is no automatic threshold: run \
                 mode=calibrate on unchanged footage first, or set `threshold`",
                p.display()
            ),
            OpenError::NoCalibrationSamples(p) => write!(
                f,
                "Model \"{}\" was calibrated by an earlier version, which kept no scores to \
                 set a false-alarm rate from: run mode=calibrate again, or set \
                 false-alarm-rate=0 for the σ rule of `sensitivity`",
                p.display()
            ),
        }
    }
}

impl std::error::Error for OpenError {}

/// Opens the model at `path` for `mode`, its threshold set by `rule` (`None`: a fixed one).
pub fn open(path: &Path, mode: Mode, rule: Option<ThresholdRule>) -> Result<Opened, OpenError> {
    let (lock, removed) = if mode.writes_model() {
        if path.is_dir() {
            return Err(OpenError::IsDirectory(path.into()));
        }
        check_writable(path).map_err(|e| OpenError::NotWritable(path.into(), e))?;
        let lock = lock_for_writing(path).map_err(|e| match e {
            ModelError::Io { .. } => OpenError::LockNotWritable(path.into(), e),
            other => OpenError::Locked(path.into(), other),
        })?;
        (Some(lock), remove_stale_temps(path))
    } else {
        (None, Vec::new())
    };
    let mut memory = match mode {
        Mode::Learn if !path.exists() => None,
        _ => Some(load(path).map_err(|e| match e {
            ModelError::Io { ref error, .. } if error.kind() == std::io::ErrorKind::NotFound => {
                OpenError::Missing(path.into(), e)
            }
            ModelError::Io { .. } => OpenError::Unreadable(path.into(), e),
            other => OpenError::Refused(path.into(), other),
        })?),
    };
    match (mode, rule, memory.as_mut()) {
        (Mode::Calibrate, _, Some(m)) => m.clear_calibration(),
        (Mode::Detect | Mode::Adapt, Some(rule), m) => {
            if m.as_ref().map_or(0, |m| m.calibration_scores()) < 2 {
                return Err(OpenError::NoCalibration(path.into()));
            }
            let samples = m.is_some_and(|m| m.has_calibration_samples());
            if matches!(rule, ThresholdRule::FalseAlarmRate(_)) && !samples {
                return Err(OpenError::NoCalibrationSamples(path.into()));
            }
        }
        _ => {}
    }
    Ok(Opened {
        memory,
        lock,
        removed,
    })
}
