// SPDX-License-Identifier: MPL-2.0
// The units nearest a pose in the pose sub-space only (the paper's masked query): a k-d tree
// over the units' pose features, so that a query costs O(log n) rather than a scan.

use super::features::POSE_DIMS;
use super::units::Units;

/// A k-d tree over the units' pose features, so that a query by pose costs O(log n) rather
/// than a scan of every unit.
#[derive(Clone, Debug)]
pub struct PoseIndex {
    points: Vec<[f32; POSE_DIMS]>,
    // Unit of each point; the tree is implicit: the median of each range splits it.
    units: Vec<usize>,
    split_dims: Vec<u8>,
}

impl PoseIndex {
    pub fn build(units: &Units) -> Self {
        let mut items: Vec<([f32; POSE_DIMS], usize)> =
            (0..units.len()).map(|u| (*units.pose(u), u)).collect();
        let mut split_dims = vec![0u8; items.len()];
        Self::partition(&mut items, &mut split_dims);
        PoseIndex {
            points: items.iter().map(|(p, _)| *p).collect(),
            units: items.iter().map(|(_, u)| *u).collect(),
            split_dims,
        }
    }

    fn partition(items: &mut [([f32; POSE_DIMS], usize)], dims: &mut [u8]) {
        if items.len() <= 1 {
            return;
        }
        // Split on the dimension of largest spread.
        let dim = (0..POSE_DIMS)
            .max_by(|&a, &b| {
                let spread = |d: usize| {
                    let (lo, hi) = items
                        .iter()
                        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (p, _)| {
                            (lo.min(p[d]), hi.max(p[d]))
                        });
                    hi - lo
                };
                spread(a).total_cmp(&spread(b))
            })
            .unwrap_or(0);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| a.0[dim].total_cmp(&b.0[dim]));
        dims[mid] = dim as u8;
        let (left, right) = items.split_at_mut(mid);
        let (dl, dr) = dims.split_at_mut(mid);
        Self::partition(left, dl);
        Self::partition(&mut right[1..], &mut dr[1..]);
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn heap_bytes(&self) -> usize {
        self.points.len() * (std::mem::size_of::<[f32; POSE_DIMS]>() + 9)
    }

    /// The `k` nearest units to `q` with squared distances, nearest first.
    pub fn nearest(&self, q: &[f32; POSE_DIMS], k: usize) -> Vec<(usize, f32)> {
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        self.search(0, self.points.len(), q, k, &mut best);
        best.into_iter().map(|(d, i)| (self.units[i], d)).collect()
    }

    fn search(
        &self,
        lo: usize,
        hi: usize,
        q: &[f32; POSE_DIMS],
        k: usize,
        best: &mut Vec<(f32, usize)>,
    ) {
        if lo >= hi {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = &self.points[mid];
        let d: f32 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
        if best.len() < k || d < best[best.len() - 1].0 {
            let at = best.partition_point(|&(bd, _)| bd <= d);
            best.insert(at, (d, mid));
            best.truncate(k);
        }
        let dim = self.split_dims[mid] as usize;
        let diff = q[dim] - p[dim];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, k, best);
        if best.len() < k || diff * diff < best[best.len() - 1].0 {
            self.search(far.0, far.1, q, k, best);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gng::SplitMix;

    #[test]
    fn the_pose_index_finds_what_a_scan_finds() {
        let mut units = Units::new(1, 2);
        let mut rng = SplitMix(8);
        for _ in 0..300 {
            let mut x = vec![0.0f32; 2];
            x.extend((0..POSE_DIMS).map(|_| 5.0 * rng.signed_unit()));
            units.push(&x);
        }
        let index = PoseIndex::build(&units);
        for _ in 0..200 {
            let q: [f32; POSE_DIMS] = std::array::from_fn(|_| 6.0 * rng.signed_unit());
            let mut scan: Vec<(f32, usize)> = (0..units.len())
                .map(|u| (crate::gng::squared_distance(units.pose(u), &q), u))
                .collect();
            scan.sort_by(|a, b| a.0.total_cmp(&b.0));
            let got = index.nearest(&q, 3);
            assert_eq!(got.len(), 3);
            for (k, &(u, d)) in got.iter().enumerate() {
                assert!(
                    (d - scan[k].0).abs() < 1e-4,
                    "rank {k}: {u} {d} vs {:?}",
                    scan[k]
                );
            }
            assert_eq!(got[0].0, scan[0].1);
        }
    }
}
