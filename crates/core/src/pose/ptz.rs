// SPDX-License-Identifier: MPL-2.0
// A PTZ camera's positions (`time,pan,tilt,zoom`) as poses of a camera at a fixed place. The
// pose is in the camera's optical axes (x right, y down, z forward), the world's axes those of
// the camera at pan 0 and tilt 0: pan turns about the world's vertical (to the right as it
// grows), then tilt about the camera's own x axis (up as it grows). The zoom factor is kept
// beside the pose: it narrows the field of view, which colorhist needs to lay the memory's
// grid over the frame.

use super::{Builder, PoseError, PoseTrack, PoseWarning, error_at, number, truncate};

/// The largest zoom factor a position may give: past it no lens goes, and a typo (a focal
/// length in mm for a factor) is refused rather than turned into a frame of no cells.
pub const MAX_ZOOM: f64 = 1000.0;

/// How ONVIF's normalised positions map onto the camera's: pan and tilt -1 and 1 are the
/// first and second of `pan` and `tilt` (degrees), zoom 0 and 1 those of `zoom` (factors).
/// Reversed limits reverse a direction, for a camera that counts the other way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PtzLimits {
    pub pan: [f64; 2],
    pub tilt: [f64; 2],
    pub zoom: [f64; 2],
}

impl PtzLimits {
    /// Parses `pan-min,pan-max,tilt-min,tilt-max,zoom-min,zoom-max` (degrees, and zoom
    /// factors of 1 or more).
    pub fn parse(text: &str) -> Result<PtzLimits, String> {
        let values: Vec<&str> = text.split(',').map(str::trim).collect();
        if values.len() != 6 {
            return Err(format!(
                "{} values, the limits are six: pan-min,pan-max,tilt-min,tilt-max,zoom-min,\
                 zoom-max (for example -170,170,-90,0,1,30)",
                values.len()
            ));
        }
        let mut v = [0.0; 6];
        for (slot, field) in v.iter_mut().zip(&values) {
            *slot = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("`{}` is not a number", truncate(field)))?;
        }
        for (k, what) in [(0, "pan"), (2, "tilt")] {
            if v[k] == v[k + 1] || v[k].abs() > 360.0 || v[k + 1].abs() > 360.0 {
                return Err(format!(
                    "the {what} limits {} and {} are not two angles within ±360°",
                    v[k],
                    v[k + 1]
                ));
            }
        }
        if !(1.0..=MAX_ZOOM).contains(&v[4]) || !(1.0..=MAX_ZOOM).contains(&v[5]) {
            return Err(format!(
                "the zoom limits {} and {} are not factors from 1 to {MAX_ZOOM}",
                v[4], v[5]
            ));
        }
        Ok(PtzLimits {
            pan: [v[0], v[1]],
            tilt: [v[2], v[3]],
            zoom: [v[4], v[5]],
        })
    }

    /// Degrees and a zoom factor of ONVIF's normalised `pan`, `tilt` (-1 to 1) and `zoom` (0
    /// to 1); `None` when one is out of its range.
    fn map(&self, pan: f64, tilt: f64, zoom: f64) -> Result<(f64, f64, f64), String> {
        for (v, what) in [(pan, "pan"), (tilt, "tilt")] {
            if !(-1.0..=1.0).contains(&v) {
                return Err(format!(
                    "{what} {v} is outside ONVIF's normalised range -1 to 1 (the limits are \
                     set: the file's values are taken as normalised)"
                ));
            }
        }
        if !(0.0..=1.0).contains(&zoom) {
            return Err(format!(
                "zoom {zoom} is outside ONVIF's normalised range 0 to 1 (the limits are set: \
                 the file's values are taken as normalised)"
            ));
        }
        let along = |[a, b]: [f64; 2], f: f64| a + f * (b - a);
        Ok((
            along(self.pan, (pan + 1.0) / 2.0),
            along(self.tilt, (tilt + 1.0) / 2.0),
            along(self.zoom, zoom),
        ))
    }
}

/// The orientation (x, y, z, w) of a camera panned `pan` degrees to the right and tilted
/// `tilt` degrees up, in its optical axes: a turn about y (down), then about the turned x.
pub fn ptz_orientation(pan: f64, tilt: f64) -> [f64; 4] {
    let (sp, cp) = (pan.to_radians() / 2.0).sin_cos();
    let (st, ct) = (tilt.to_radians() / 2.0).sin_cos();
    // (0, sp, 0, cp) ⊗ (st, 0, 0, ct).
    [cp * st, sp * ct, -sp * st, cp * ct]
}

/// Whether a CSV header names a PTZ camera's columns.
pub(super) fn is_ptz_header(line: &str) -> bool {
    let names: Vec<String> = line
        .split(',')
        .map(|n| n.trim().trim_matches('"').to_ascii_lowercase())
        .collect();
    names.iter().any(|n| n == "pan") && names.iter().any(|n| n == "tilt")
}

struct PtzColumns {
    time: usize,
    pan: usize,
    tilt: usize,
    zoom: Option<usize>,
    count: usize,
}

impl PtzColumns {
    fn from_header(line_no: usize, header: &str) -> Result<Self, PoseError> {
        let names: Vec<String> = header
            .split(',')
            .map(|n| n.trim().trim_matches('"').to_ascii_lowercase())
            .collect();
        let find = |wanted: &[&str]| names.iter().position(|n| wanted.contains(&n.as_str()));
        let missing = |what: &str| {
            error_at(
                line_no,
                format!(
                    "the PTZ header has no `{what}` column (found: {}); it needs \
                     time,pan,tilt,zoom",
                    truncate(&names.join(", "))
                ),
            )
        };
        Ok(PtzColumns {
            time: find(&["time", "timestamp", "t"]).ok_or_else(|| missing("time"))?,
            pan: find(&["pan"]).ok_or_else(|| missing("pan"))?,
            tilt: find(&["tilt"]).ok_or_else(|| missing("tilt"))?,
            zoom: find(&["zoom"]),
            count: names.len(),
        })
    }
}

impl PoseTrack {
    /// Parses a PTZ camera's positions: a CSV header naming `time` (seconds), `pan` and
    /// `tilt` (degrees) and `zoom` (a factor, 1 the widest; absent: 1), then a line a
    /// position. With `limits`, the values are ONVIF's normalised ones (pan and tilt -1 to 1,
    /// zoom 0 to 1), mapped onto them.
    pub fn parse_ptz(
        text: &str,
        limits: Option<&PtzLimits>,
    ) -> Result<(PoseTrack, Vec<PoseWarning>), PoseError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((header_no, header)) = lines.next() else {
            return Err(PoseError {
                line: None,
                message: "the file holds no positions".into(),
            });
        };
        if !is_ptz_header(header) {
            return Err(error_at(
                header_no,
                format!(
                    "not a PTZ header: expected `time,pan,tilt,zoom`, found `{}`",
                    truncate(header)
                ),
            ));
        }
        let columns = PtzColumns::from_header(header_no, header)?;
        let mut builder = Builder::default();
        // Whether every pan and tilt is within ±1: degrees, or ONVIF's values without limits.
        let mut small = limits.is_none();
        for (no, line) in lines {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != columns.count {
                return Err(error_at(
                    no,
                    format!("{} columns, the header has {}", fields.len(), columns.count),
                ));
            }
            let get = |i: usize, what: &str| number(no, fields[i], what);
            let t = get(columns.time, "time")?;
            let (pan, tilt) = (get(columns.pan, "pan")?, get(columns.tilt, "tilt")?);
            let zoom = match columns.zoom {
                Some(c) => get(c, "zoom")?,
                None if limits.is_some() => 0.0,
                None => 1.0,
            };
            let (pan, tilt, zoom) = match limits {
                Some(l) => l.map(pan, tilt, zoom).map_err(|e| error_at(no, e))?,
                None => (pan, tilt, zoom),
            };
            if pan.abs() > 3600.0 || tilt.abs() > 3600.0 {
                return Err(error_at(
                    no,
                    format!("pan {pan}° or tilt {tilt}° is past ten turns: not degrees?"),
                ));
            }
            if !(1.0 / MAX_ZOOM..=MAX_ZOOM).contains(&zoom) {
                // A zoom of 0 is ONVIF's widest: a log of normalised values read as degrees.
                let hint = if limits.is_none() && (0.0..1.0).contains(&zoom) {
                    "; ONVIF's normalised positions need `ptz-limits`"
                } else {
                    ""
                };
                return Err(error_at(
                    no,
                    format!(
                        "zoom {zoom} is not a factor from 1/{MAX_ZOOM} to {MAX_ZOOM} (1 is the \
                         field of view gngmemory's `field-of-view` gives){hint}"
                    ),
                ));
            }
            small &= pan.abs() <= 1.0 && tilt.abs() <= 1.0;
            builder.push(no, t, [0.0; 3], ptz_orientation(pan, tilt))?;
            builder.track.zooms.push(zoom as f32);
        }
        if builder.track.is_empty() {
            return Err(PoseError {
                line: None,
                message: "the file has a header but no positions".into(),
            });
        }
        if small && builder.track.len() > 1 {
            builder.warnings.push(PoseWarning {
                line: 0,
                message: "every pan and tilt is within ±1°: if these are ONVIF's normalised \
                          positions, set `ptz-limits` to the camera's"
                    .into(),
            });
        }
        builder.track.finish();
        Ok((builder.track, builder.warnings))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{PoseAt, PoseFormat, rotation_matrix};
    use super::*;

    fn forward(q: [f64; 4]) -> [f64; 3] {
        // The optical z axis in the world: the rotation's third column.
        let r = rotation_matrix(q);
        [r[0][2], r[1][2], r[2][2]]
    }

    #[test]
    fn pan_turns_right_and_tilt_turns_up() {
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9);
        assert!(close(forward(ptz_orientation(0.0, 0.0)), [0.0, 0.0, 1.0]));
        // Right is +x in the optical axes, up is −y.
        assert!(close(forward(ptz_orientation(90.0, 0.0)), [1.0, 0.0, 0.0]));
        assert!(close(forward(ptz_orientation(0.0, 90.0)), [0.0, -1.0, 0.0]));
        let h = 0.5f64.sqrt();
        assert!(close(forward(ptz_orientation(90.0, 45.0)), [h, -h, 0.0]));
        // Tilted, the camera's x axis stays level: no roll.
        let r = rotation_matrix(ptz_orientation(37.0, 25.0));
        assert!(r[1][0].abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn positions_are_poses_at_one_place_with_their_zoom() {
        let text = "time,pan,tilt,zoom\n0,0,0,1\n1,10,-5,2\n3,20,0,4\n";
        for format in [PoseFormat::Auto, PoseFormat::Ptz] {
            let (track, warnings) = PoseTrack::parse(text, format).unwrap();
            assert!(warnings.is_empty());
            assert_eq!(track.len(), 3);
            assert_eq!(track.sample(1).position, [0.0; 3]);
            let q = ptz_orientation(10.0, -5.0);
            let got = track.sample(1).orientation;
            assert!(q.iter().zip(&got).all(|(a, b)| (a - b).abs() < 1e-6));
            // Interpolated linearly between the samples around a time.
            let mut hint = 0;
            assert!(matches!(
                track.at_near(2.0, 10.0, &mut hint),
                PoseAt::Pose { .. }
            ));
            assert_eq!(track.zoom_at(2.0, hint), 3.0);
            assert_eq!(track.zoom_at(0.0, 0), 1.0);
            assert_eq!(track.zoom_at(3.0, 2), 4.0);
        }
        // Another track's zoom is always 1.
        let (tum, _) =
            PoseTrack::parse("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", PoseFormat::Tum).unwrap();
        assert_eq!(tum.zoom_at(0.5, 1), 1.0);
    }

    #[test]
    fn a_log_of_normalised_values_without_limits_is_warned_of() {
        let text = "time,pan,tilt,zoom\n0,-0.5,0.2,1\n1,0.5,-0.1,1\n";
        let (_, warnings) = PoseTrack::parse_ptz(text, None).unwrap();
        assert_eq!(warnings.len(), 1);
        assert!(
            warnings[0].message.contains("set `ptz-limits`"),
            "{warnings:?}"
        );
        let degrees = "time,pan,tilt,zoom\n0,-30,0.2,1\n1,40,-0.1,1\n";
        assert!(PoseTrack::parse_ptz(degrees, None).unwrap().1.is_empty());
    }

    #[test]
    fn onvif_positions_map_onto_the_limits() {
        let limits = PtzLimits::parse("-170, 170, -90, 0, 1, 31").unwrap();
        let text = "time,pan,tilt,zoom\n0,-1,1,0\n1,0.5,-1,0.5\n";
        let (track, _) = PoseTrack::parse_ptz(text, Some(&limits)).unwrap();
        let q = ptz_orientation(85.0, -90.0);
        let got = track.sample(1).orientation;
        assert!(q.iter().zip(&got).all(|(a, b)| (a - b).abs() < 1e-6));
        assert_eq!(track.zoom_at(0.0, 0), 1.0);
        assert_eq!(track.zoom_at(1.0, 1), 16.0);
        // Reversed limits reverse the direction.
        let reversed = PtzLimits::parse("170,-170,-90,0,1,31").unwrap();
        let (track, _) = PoseTrack::parse_ptz(text, Some(&reversed)).unwrap();
        let q = ptz_orientation(-85.0, -90.0);
        let got = track.sample(1).orientation;
        assert!(q.iter().zip(&got).all(|(a, b)| (a - b).abs() < 1e-6));
    }

    #[test]
    fn bad_positions_and_limits_are_refused_with_their_line() {
        let limits = PtzLimits::parse("-170,170,-90,0,1,30").unwrap();
        for (text, limits, needle) in [
            ("", None, "holds no positions"),
            ("time,pan,tilt,zoom\n", None, "a header but no positions"),
            ("time,x,y\n0,1,2\n", None, "line 1: not a PTZ header"),
            (
                "pan,tilt,zoom\n1,2,3\n",
                None,
                "line 1: the PTZ header has no `time`",
            ),
            (
                "time,pan,tilt,zoom\n0,1,2\n",
                None,
                "line 2: 3 columns, the header has 4",
            ),
            (
                "time,pan,tilt,zoom\n0,a,2,1\n",
                None,
                "line 2: pan `a` is not a number",
            ),
            (
                "time,pan,tilt,zoom\n0,1,2,0\n",
                None,
                "line 2: zoom 0 is not a factor from 1/1000 to 1000 (1 is the field of view \
                 gngmemory's `field-of-view` gives); ONVIF's normalised positions need \
                 `ptz-limits`",
            ),
            (
                "time,pan,tilt,zoom\n0,1,2,5000\n",
                None,
                "line 2: zoom 5000",
            ),
            (
                "time,pan,tilt,zoom\n0,1e5,2,1\n",
                None,
                "line 2: pan 100000° or tilt",
            ),
            (
                "time,pan,tilt,zoom\n1,0,0,1\n0,0,0,1\n",
                None,
                "line 3: timestamp 0 goes backwards",
            ),
            (
                "time,pan,tilt,zoom\n0,1.5,0,0\n",
                Some(&limits),
                "line 2: pan 1.5 is outside ONVIF's normalised range",
            ),
            (
                "time,pan,tilt,zoom\n0,0,0,2\n",
                Some(&limits),
                "line 2: zoom 2 is outside ONVIF's normalised range",
            ),
        ] {
            let err = PoseTrack::parse_ptz(text, limits).unwrap_err().to_string();
            assert!(err.contains(needle), "{text:?}: “{err}” lacks “{needle}”");
        }
        for (text, needle) in [
            ("1,2,3", "3 values, the limits are six"),
            ("-170,170,-90,0,1,x", "`x` is not a number"),
            ("-170,-170,-90,0,1,30", "the pan limits -170 and -170"),
            ("-170,170,-900,0,1,30", "the tilt limits"),
            ("-170,170,-90,0,0.5,30", "the zoom limits 0.5 and 30"),
        ] {
            let err = PtzLimits::parse(text).unwrap_err();
            assert!(err.contains(needle), "{text:?}: “{err}” lacks “{needle}”");
        }
    }
}
