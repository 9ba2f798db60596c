// SPDX-License-Identifier: MPL-2.0
// The camera's pose at a frame, as posesidecar puts it on the buffer.

use gst::meta::CustomMeta;

use super::{MetaError, POSE_META_NAME, add_structure, get_f64, meta_error, optional};
use crate::core::pose::{MAX_ZOOM, Pose};

fn zoom_range() -> std::ops::RangeInclusive<f64> {
    1.0 / MAX_ZOOM..=MAX_ZOOM
}

/// The camera's pose at a frame: position in metres and orientation as a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseMeta {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub qx: f64,
    pub qy: f64,
    pub qz: f64,
    pub qw: f64,
    /// True when the pose was interpolated between two samples rather than read as is.
    pub interpolated: bool,
    /// A PTZ camera's zoom factor, 1 at the field of view gngmemory's `field-of-view` says
    /// (in the structure only when not 1; absent reads as 1).
    pub zoom: f64,
}

impl PoseMeta {
    /// The meta of `pose`.
    pub fn from_pose(pose: &Pose, interpolated: bool) -> Self {
        let [x, y, z] = pose.position;
        let [qx, qy, qz, qw] = pose.orientation;
        PoseMeta {
            x,
            y,
            z,
            qx,
            qy,
            qz,
            qw,
            interpolated,
            zoom: 1.0,
        }
    }

    /// The meta with a PTZ camera's zoom factor.
    pub fn with_zoom(self, zoom: f64) -> Self {
        PoseMeta { zoom, ..self }
    }

    /// The pose the meta holds.
    pub fn pose(&self) -> Pose {
        Pose {
            position: [self.x, self.y, self.z],
            orientation: [self.qx, self.qy, self.qz, self.qw],
        }
    }

    /// Attaches the pose to `buffer`, replacing any pose meta it had.
    pub fn add(&self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, POSE_META_NAME, |s| {
            s.set("x", self.x);
            s.set("y", self.y);
            s.set("z", self.z);
            s.set("qx", self.qx);
            s.set("qy", self.qy);
            s.set("qz", self.qz);
            s.set("qw", self.qw);
            s.set("interpolated", self.interpolated);
            if self.zoom != 1.0 {
                s.set("zoom", self.zoom);
            }
        })
    }

    /// The zoom of the pose on `buffer`, without reading the rest: 1 when it has no pose
    /// meta, or one without a valid `zoom` (gngmemory reports a malformed pose meta).
    pub fn read_zoom(buffer: &gst::BufferRef) -> f64 {
        CustomMeta::from_buffer(buffer, POSE_META_NAME)
            .ok()
            .and_then(|meta| meta.structure().get::<f64>("zoom").ok())
            .filter(|z| zoom_range().contains(z))
            .unwrap_or(1.0)
    }

    /// The pose on `buffer`: `Ok(None)` when it has none.
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<PoseMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, POSE_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = POSE_META_NAME;
        let pose = PoseMeta {
            x: get_f64(m, s, "x")?,
            y: get_f64(m, s, "y")?,
            z: get_f64(m, s, "z")?,
            qx: get_f64(m, s, "qx")?,
            qy: get_f64(m, s, "qy")?,
            qz: get_f64(m, s, "qz")?,
            qw: get_f64(m, s, "qw")?,
            interpolated: s.get::<bool>("interpolated").unwrap_or(false),
            zoom: optional(m, s, "zoom", get_f64, 1.0)?,
        };
        if !(zoom_range().contains(&pose.zoom)) {
            return Err(meta_error(
                m,
                format!(
                    "`zoom` is {}, not a factor from 1/{MAX_ZOOM} to {MAX_ZOOM}",
                    pose.zoom
                ),
            ));
        }
        let values = [pose.x, pose.y, pose.z, pose.qx, pose.qy, pose.qz, pose.qw];
        if values.iter().any(|v| !v.is_finite()) {
            return Err(meta_error(m, "a field is NaN or infinite"));
        }
        pose.pose().check().map_err(|e| meta_error(m, e))?;
        Ok(Some(pose))
    }
}
