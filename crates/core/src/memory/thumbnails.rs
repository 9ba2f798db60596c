// SPDX-License-Identifier: MPL-2.0
// A small picture per unit, what the memory saw there: the frame that moved the unit the most
// (for a unit grown at a frame, that frame: it moved all the way). An event shows it beside its
// snapshot, before and after. Thumbnails are JPEG bytes made by the element, which has the
// pixels; the memory only keeps them with their units, through insertions, removals and
// merges, and counts them apart from its own bytes.

use std::sync::Arc;

use super::Memory;

/// Thumbnails are this wide, their aspect kept, and JPEGs of this quality: a few KB each, for
/// a person to recognise the place, not to measure it.
pub const THUMBNAIL_WIDTH: u32 = 160;
pub const THUMBNAIL_QUALITY: u8 = 70;

/// One unit's thumbnail: JPEG bytes, and how far the frame it shows moved the unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Thumbnail {
    pub jpeg: Arc<[u8]>,
    pub moved: f32,
}

/// Bytes a thumbnail takes on the heap besides its JPEG.
const THUMBNAIL_OVERHEAD: usize = 24;

/// The largest thumbnail a model file or a meta may hold: ours are a few KB.
pub const MAX_THUMBNAIL_BYTES: usize = 1 << 20;

/// Whether `bytes` can be a thumbnail: a JPEG (its start-of-image marker) of at most
/// `MAX_THUMBNAIL_BYTES`. What the model decoder and the reference meta's reader accept.
pub fn is_thumbnail_jpeg(bytes: &[u8]) -> bool {
    bytes.len() <= MAX_THUMBNAIL_BYTES && bytes.starts_with(&[0xFF, 0xD8, 0xFF])
}

/// The units' thumbnails, one slot a unit, and the bytes they take (kept as they change:
/// asked for every frame, it must not walk every unit).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thumbnails {
    slots: Vec<Option<Thumbnail>>,
    bytes: usize,
}

fn size(t: &Option<Thumbnail>) -> usize {
    t.as_ref().map_or(0, |t| t.jpeg.len() + THUMBNAIL_OVERHEAD)
}

impl Thumbnails {
    pub fn from_slots(slots: Vec<Option<Thumbnail>>) -> Self {
        let bytes = slots.iter().map(size).sum();
        Thumbnails { slots, bytes }
    }

    pub fn resize(&mut self, units: usize) {
        for t in self.slots.iter().skip(units) {
            self.bytes -= size(t);
        }
        self.slots.resize(units, None);
    }

    pub fn get(&self, unit: usize) -> Option<&Thumbnail> {
        self.slots.get(unit).and_then(Option::as_ref)
    }

    pub fn slots(&self) -> &[Option<Thumbnail>] {
        &self.slots
    }

    /// Whether a frame that moved `unit` by `moved` should replace its thumbnail.
    pub fn wanted(&self, unit: usize, moved: f32) -> bool {
        moved.is_finite() && self.get(unit).is_none_or(|t| moved > t.moved)
    }

    pub fn set(&mut self, unit: usize, thumbnail: Thumbnail) {
        if unit >= self.slots.len() {
            self.slots.resize(unit + 1, None);
        }
        self.bytes -= size(&self.slots[unit]);
        self.bytes += thumbnail.jpeg.len() + THUMBNAIL_OVERHEAD;
        self.slots[unit] = Some(thumbnail);
    }

    pub fn push_empty(&mut self) {
        self.slots.push(None);
    }

    /// Unit `unit` removed, the last unit taking its place.
    pub fn swap_remove(&mut self, unit: usize) {
        if unit < self.slots.len() {
            self.bytes -= size(&self.slots.swap_remove(unit));
        }
    }

    /// Unit `from` merged into `into`: `into` keeps its own thumbnail, or takes `from`'s.
    pub fn merge(&mut self, into: usize, from: usize) {
        if self.get(into).is_none()
            && let Some(t) = self.slots.get_mut(from).and_then(Option::take)
        {
            self.bytes -= t.jpeg.len() + THUMBNAIL_OVERHEAD;
            self.set(into, t);
        }
    }

    pub fn count(&self) -> usize {
        self.slots.iter().flatten().count()
    }

    /// Bytes the thumbnails take, apart from the memory's own.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    pub fn is_empty(&self) -> bool {
        self.count() == 0
    }
}

impl Memory {
    /// Whether learning asks for thumbnails (`LearnReport::thumbnail_due`).
    pub fn set_thumbnails_enabled(&mut self, on: bool) {
        self.thumbnails_on = on;
    }

    /// The units' thumbnails (from a model file, or `set_thumbnail`).
    pub fn thumbnails(&self) -> &Thumbnails {
        &self.thumbnails
    }

    /// Replaces the thumbnails, one slot a unit (a model being decoded).
    pub fn set_thumbnails(&mut self, mut thumbnails: Thumbnails) {
        thumbnails.resize(self.gng.len());
        self.thumbnails = thumbnails;
    }

    /// `unit`'s thumbnail becomes `jpeg`, of a frame that moved it by `moved`.
    pub fn set_thumbnail(&mut self, unit: usize, jpeg: Vec<u8>, moved: f32) {
        if unit < self.gng.len() {
            self.thumbnails.set(
                unit,
                Thumbnail {
                    jpeg: jpeg.into(),
                    moved,
                },
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thumb(b: u8, moved: f32) -> Thumbnail {
        Thumbnail {
            jpeg: Arc::from(vec![b; 4].as_slice()),
            moved,
        }
    }

    #[test]
    fn thumbnails_follow_their_units() {
        let mut t = Thumbnails::default();
        t.resize(3);
        assert!(t.wanted(1, 0.0));
        t.set(1, thumb(1, 0.5));
        assert!(!t.wanted(1, 0.4) && t.wanted(1, 0.6) && !t.wanted(1, f32::NAN));
        t.set(2, thumb(2, 0.1));
        t.swap_remove(0);
        assert_eq!(
            t.get(0).map(|x| x.jpeg[0]),
            Some(2),
            "the last took unit 0's place"
        );
        assert_eq!(t.get(1).map(|x| x.jpeg[0]), Some(1));
        t.push_empty();
        t.merge(2, 0);
        assert_eq!(
            t.get(2).map(|x| x.jpeg[0]),
            Some(2),
            "taken over by the unit merged into"
        );
        t.merge(1, 2);
        assert_eq!(t.get(1).map(|x| x.jpeg[0]), Some(1), "its own kept");
        assert_eq!(t.count(), 2);
        assert_eq!(t.bytes(), 2 * (4 + THUMBNAIL_OVERHEAD));
        let counted: usize = t.slots().iter().map(size).sum();
        assert_eq!(counted, t.bytes(), "the running count is the sum");
        t.set(1, thumb(9, 2.0));
        t.resize(1);
        assert_eq!(t.bytes(), 0);
        assert_eq!(
            Thumbnails::from_slots(vec![Some(thumb(1, 0.0)), None]).bytes(),
            28
        );
    }
}
