//! Packing: the groups of rectangles that must share an atlas (a shared
//! UV space, or one instance's generated charts), a skyline bottom-left
//! packer, and the packing of the groups into the smallest atlas, or into
//! several atlases of the largest size.
//!
//! Data comes from the planner: the [`Space`]s of [`super::authored`] and
//! the rectangles of [`super::generated`], in texels. Positions (and atlas
//! sizes) go back to [`super::plan_atlases`] for the final UVs (rules in the
//! module docs of [`super`]).

use super::authored::Space;
use super::generated::Generated;

/// What a packing group holds.
#[derive(Clone, Copy, Debug)]
pub(super) enum GroupKind {
    Space(usize),
    Generated(usize),
}

/// Rectangles that must share one atlas: a UV space, or one instance's
/// generated charts.
pub(super) struct Group {
    pub(super) kind: GroupKind,
    pub(super) rects: Vec<[u32; 2]>,
}

/// A group's (or an instance's) atlas and the content position of each of
/// its rectangles.
pub(super) type Placed = (u32, Vec<[u32; 2]>);

/// Result of packing groups: atlas sizes, and per group its atlas and the
/// content position of each of its rectangles.
pub(super) struct Packing {
    pub(super) atlases: Vec<u32>,
    pub(super) placed: Vec<Placed>,
}

/// A skyline bottom-left packer over a `width x height` bin.
#[derive(Clone, Debug)]
struct Skyline {
    width: u32,
    height: u32,
    /// `(x, y, w)`: the skyline is at height `y` over `[x, x + w)`;
    /// contiguous, ascending x, covering the whole width.
    segs: Vec<(u32, u32, u32)>,
}

impl Skyline {
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            segs: vec![(0, 0, width)],
        }
    }

    /// Places a `w x h` rectangle at the lowest top edge (then leftmost)
    /// position; `None` if it fits nowhere.
    fn insert(&mut self, w: u32, h: u32) -> Option<[u32; 2]> {
        if w == 0 || h == 0 {
            return Some([0, 0]);
        }
        let mut best: Option<(u32, u32, usize)> = None;
        for i in 0..self.segs.len() {
            let x = self.segs[i].0;
            if x.checked_add(w).is_none_or(|e| e > self.width) {
                break;
            }
            let mut y = 0;
            let mut covered = 0u32;
            let mut j = i;
            while covered < w {
                y = y.max(self.segs[j].1);
                covered += self.segs[j].2;
                j += 1;
            }
            if y.checked_add(h).is_none_or(|t| t > self.height) {
                continue;
            }
            if best.is_none_or(|(top, bx, _)| (y + h, x) < (top, bx)) {
                best = Some((y + h, x, i));
            }
        }
        let (top, x, i) = best?;
        let end = x + w;
        // Replace the segments under [x, end) with one at `top`.
        let mut j = i;
        while j < self.segs.len() && self.segs[j].0 < end {
            j += 1;
        }
        let last = self.segs[j - 1];
        let tail = (last.0 + last.2 > end).then(|| (end, last.1, last.0 + last.2 - end));
        self.segs
            .splice(i..j, std::iter::once((x, top, w)).chain(tail));
        // Merge equal neighbours.
        let mut merged: Vec<(u32, u32, u32)> = Vec::with_capacity(self.segs.len());
        for &s in &self.segs {
            match merged.last_mut() {
                Some(m) if m.1 == s.1 => m.2 += s.2,
                _ => merged.push(s),
            }
        }
        self.segs = merged;
        Some([x, top - h])
    }
}

/// Rectangle indices in packing order: height, then width, descending,
/// then index.
fn packing_order(rects: &[[u32; 2]]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by_key(|&i| {
        (
            std::cmp::Reverse(rects[i][1]),
            std::cmp::Reverse(rects[i][0]),
            i,
        )
    });
    order
}

/// Inserts content rectangles (padded by the gutter) into a skyline, in
/// packing order; returns the content positions in input order.
fn insert_all(sky: &mut Skyline, rects: &[[u32; 2]], gutter: u32) -> Option<Vec<[u32; 2]>> {
    let mut pos = vec![[0u32; 2]; rects.len()];
    for i in packing_order(rects) {
        let [w, h] = rects[i];
        let at = sky.insert(w.checked_add(gutter)?, h.checked_add(gutter)?)?;
        pos[i] = [at[0] + gutter, at[1] + gutter];
    }
    Some(pos)
}

/// Packs content rectangles into one `size`² atlas; content positions.
pub(super) fn pack_sorted(rects: &[[u32; 2]], size: u32, gutter: u32) -> Option<Vec<[u32; 2]>> {
    let bin = size.checked_sub(gutter)?;
    insert_all(&mut Skyline::new(bin, bin), rects, gutter)
}

/// The packing groups, in order of their first instance: one per shared
/// UV space, one per instance with generated charts.
pub(super) fn packing_groups(
    spaces: &[Space],
    space_of: &[Option<usize>],
    generated: &[Option<Generated>],
) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    let mut group_of_space = vec![usize::MAX; spaces.len()];
    for i in 0..space_of.len() {
        if let Some(s) = space_of[i] {
            if group_of_space[s] == usize::MAX {
                group_of_space[s] = groups.len();
                groups.push(Group {
                    kind: GroupKind::Space(s),
                    rects: vec![[spaces[s].side; 2]],
                });
            }
        } else {
            groups.push(Group {
                kind: GroupKind::Generated(i),
                rects: generated[i].as_ref().expect("generated").rects.clone(),
            });
        }
    }
    groups
}

/// Packs the groups into atlases (see the module docs).
pub(super) fn pack_groups(groups: &[Group], sizes: &[u32], gutter: u32) -> Packing {
    let split = |all: &[[u32; 2]]| {
        let mut at = 0;
        groups
            .iter()
            .map(|g| {
                let v = all[at..at + g.rects.len()].to_vec();
                at += g.rects.len();
                v
            })
            .collect::<Vec<_>>()
    };
    let all: Vec<[u32; 2]> = groups
        .iter()
        .flat_map(|g| g.rects.iter().copied())
        .collect();
    if all.is_empty() {
        return Packing {
            atlases: Vec::new(),
            placed: groups.iter().map(|_| (0, Vec::new())).collect(),
        };
    }
    for &size in sizes {
        if let Some(pos) = pack_sorted(&all, size, gutter) {
            return Packing {
                atlases: vec![size],
                placed: split(&pos).into_iter().map(|p| (0, p)).collect(),
            };
        }
    }
    // Several atlases of the largest size, first fit in group order.
    let max = *sizes.last().expect("sizes");
    let (open, mut placed) = first_fit(groups, max, gutter);
    let atlases = shrink_atlases(groups, sizes, gutter, &open, &mut placed);
    Packing { atlases, placed }
}

/// An atlas of the largest size being filled: its skyline, the footprint
/// area already in it, and its groups.
struct Open {
    sky: Skyline,
    area: u64,
    groups: Vec<usize>,
}

/// Assigns the groups first-fit, in group order, to atlases of `max`
/// texels (opening one when none has room); the atlases and each group's
/// atlas and content positions.
fn first_fit(groups: &[Group], max: u32, gutter: u32) -> (Vec<Open>, Vec<Placed>) {
    let bin = max - gutter;
    let footprint = |r: &[[u32; 2]]| -> u64 {
        r.iter()
            .map(|&[w, h]| (w + gutter) as u64 * (h + gutter) as u64)
            .sum()
    };
    let mut open: Vec<Open> = Vec::new();
    let mut placed: Vec<Placed> = Vec::with_capacity(groups.len());
    for (gi, g) in groups.iter().enumerate() {
        let area = footprint(&g.rects);
        let mut done = None;
        for (a, o) in open.iter_mut().enumerate() {
            if o.area + area > bin as u64 * bin as u64 {
                continue;
            }
            let mut sky = o.sky.clone();
            if let Some(pos) = insert_all(&mut sky, &g.rects, gutter) {
                o.sky = sky;
                o.area += area;
                o.groups.push(gi);
                done = Some((a as u32, pos));
                break;
            }
        }
        let entry = match done {
            Some(d) => d,
            None => {
                let mut sky = Skyline::new(bin, bin);
                let pos = insert_all(&mut sky, &g.rects, gutter)
                    .expect("every group fits the largest atlas alone");
                open.push(Open {
                    sky,
                    area,
                    groups: vec![gi],
                });
                ((open.len() - 1) as u32, pos)
            }
        };
        placed.push(entry);
    }
    (open, placed)
}

/// Shrinks each atlas to the smallest size that holds its groups,
/// repacking them there; the atlas sizes.
fn shrink_atlases(
    groups: &[Group],
    sizes: &[u32],
    gutter: u32,
    open: &[Open],
    placed: &mut [Placed],
) -> Vec<u32> {
    let max = *sizes.last().expect("sizes");
    let mut atlases = Vec::with_capacity(open.len());
    for (a, o) in open.iter().enumerate() {
        let rects: Vec<[u32; 2]> = o
            .groups
            .iter()
            .flat_map(|&g| groups[g].rects.iter().copied())
            .collect();
        let mut size = max;
        for &s in sizes {
            if let Some(pos) = pack_sorted(&rects, s, gutter) {
                let mut at = 0;
                for &g in &o.groups {
                    let n = groups[g].rects.len();
                    placed[g] = (a as u32, pos[at..at + n].to_vec());
                    at += n;
                }
                size = s;
                break;
            }
        }
        atlases.push(size);
    }
    atlases
}
