//! The shadow-ray acceleration structure of the CPU lightmap baker: a
//! bounding volume hierarchy over triangles.
//!
//! **Triangles** come from the baker's static geometry: every triangle of
//! every static mesh, transformed to world space (optionally relative to an
//! origin the baker chooses, which keeps f32 precision where the geometry
//! is) and concatenated in a fixed order. A triangle's index is its place in
//! that input; every query reports that index. Degenerate triangles (zero
//! area or non-finite vertices) are accepted and never hit.
//!
//! **Queries** come from the baker's shadow rays: from a texel's surface
//! point towards each light that reaches it ([`Bvh::occluded`], or
//! [`Bvh::occluded_hinted`] when neighbouring texels trace to the same
//! light and are likely blocked by the same triangle), and closest-hit
//! queries ([`Bvh::intersect`]) for tests and tools. The structure is
//! immutable after [`Bvh::build`] and is shared by reference across the
//! baker's rayon threads (`Bvh: Send + Sync`).
//!
//! Construction: a binary tree by the binned surface-area heuristic (16
//! bins on each axis, leaves of at most [`MAX_LEAF`] triangles, 32-byte
//! nodes), collapsed into a 4-wide tree: 128-byte nodes in depth-first
//! order that hold their four children's boxes in structure-of-arrays form,
//! so one SIMD slab test (glam's `Vec4`, SSE2 on x86-64) covers four boxes.
//! On the corridor that is about 1.5 times the binary tree's shadow-ray
//! throughput. Boxes are padded by a few ulps so triangles lie strictly
//! inside. Triangles are re-ordered into leaf order and stored as
//! `(v0, e1, e2)` for the Möller-Trumbore test.
//!
//! Traversal: a safe inverse direction (zero components become the largest
//! finite value of their sign, so no NaN), entry and exit planes picked by
//! the direction's signs; any-hit queries stop at the first hit,
//! closest-hit queries visit the nearest child first and skip nodes beyond
//! the best hit so far. A fixed stack of [`STACK_SIZE`] entries; a query
//! that would need more (only a pathological tree can) continues that
//! subtree by recursion.
//!
//! Self-intersection: a ray starting on a surface finds that surface again
//! at `t ~ 1e-7 * |origin| / (|dir| * cos θ)`, so pass a `t_min` well above
//! that. For a baker in metres within a few hundred metres of the origin,
//! offset the origin ~1e-3 m along the face normal and use
//! `t_min = 1e-4 / |dir|` (in units of `|dir|`); `dir = light - origin`
//! with `t_max = 1` then reaches exactly to the light.

use glam::{Vec3, Vec4};

/// Most triangles in one leaf.
pub const MAX_LEAF: usize = 4;
/// Entries of the fixed traversal stack (a query that needs more, which
/// takes a pathological tree, continues by recursion).
pub const STACK_SIZE: usize = 64;
/// SAH bins per axis.
const BINS: usize = 16;
/// Below this depth the builder uses SAH; from it on, median splits, which
/// bound the remaining depth by log2(n) <= 32 (so the builder's recursion
/// stays shallow whatever the input).
const MEDIAN_DEPTH: usize = 30;
/// Cost of visiting an inner node relative to one triangle test.
const TRAVERSAL_COST: f32 = 1.0;
/// Slack on a box's exit distance so rounding never culls a hit the
/// triangle test would find (about 2 * gamma(3) of PBRT, rounded up).
const BOX_SLACK: f32 = 1.0 + 4.0 * f32::EPSILON;

/// A node of the binary tree the builder makes: an axis-aligned box and
/// either two children or a triangle range.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
struct Node {
    min: [f32; 3],
    /// Inner node: index of the second child (the first one is the next
    /// node). Leaf: index of the first triangle in leaf order.
    index: u32,
    max: [f32; 3],
    /// 0 for an inner node, else the number of triangles of the leaf.
    count: u32,
}

impl Node {
    fn half_area(&self) -> f32 {
        let e = Vec3::from_array(self.max) - Vec3::from_array(self.min);
        e.x * e.y + e.y * e.z + e.z * e.x
    }
}

/// A node of the tree queries walk: the boxes of up to four children in
/// structure-of-arrays form, so one SIMD slab test covers all four.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node4 {
    /// Min x, min y, min z, max x, max y, max z of the four children.
    /// Unused slots hold an inverted box (min +inf, max -inf), which no
    /// ray meets.
    bounds: [Vec4; 6],
    /// Inner child: its node index. Leaf child: its first triangle in leaf
    /// order.
    child: [u32; 4],
    /// 0 for an inner child (or an unused slot), else the leaf's number of
    /// triangles.
    count: [u32; 4],
}

impl Node4 {
    const EMPTY: Node4 = Node4 {
        bounds: [
            Vec4::INFINITY,
            Vec4::INFINITY,
            Vec4::INFINITY,
            Vec4::NEG_INFINITY,
            Vec4::NEG_INFINITY,
            Vec4::NEG_INFINITY,
        ],
        child: [u32::MAX; 4],
        count: [0; 4],
    };

    /// Slab test of the four children: their entry distances and the mask
    /// of those the ray meets within (t_min, t_max). Per axis the ray
    /// enters through the plane its direction's sign picks (`Ray4::near`);
    /// an unused slot's inverted box (min +inf, max -inf) then always has
    /// entry +inf and exit -inf. Finite inputs give no NaN: every
    /// `(bound - origin) * inv` is finite or infinite.
    #[inline(always)]
    fn hit(&self, r: &Ray4, t_max: f32) -> (Vec4, u32) {
        let b = &self.bounds;
        let nx = (b[r.near[0]] - r.o[0]) * r.inv[0];
        let fx = (b[r.far[0]] - r.o[0]) * r.inv[0];
        let ny = (b[r.near[1]] - r.o[1]) * r.inv[1];
        let fy = (b[r.far[1]] - r.o[1]) * r.inv[1];
        let nz = (b[r.near[2]] - r.o[2]) * r.inv[2];
        let fz = (b[r.far[2]] - r.o[2]) * r.inv[2];
        let near = nx.max(ny).max(nz.max(r.t_min));
        let far = (fx.min(fy).min(fz) * BOX_SLACK).min(Vec4::splat(t_max));
        (near, near.cmple(far).bitmask())
    }
}

/// A ray splatted for [`Node4::hit`].
#[derive(Clone, Copy, Debug)]
struct Ray4 {
    o: [Vec4; 3],
    inv: [Vec4; 3],
    t_min: Vec4,
    /// Per axis, the index in [`Node4::bounds`] of the plane the ray enters
    /// through (min for a positive direction, max for a negative one,
    /// the sign of zero included) and of the one it leaves through.
    near: [usize; 3],
    far: [usize; 3],
}

impl Ray4 {
    fn new(r: &Ray) -> Self {
        Self {
            o: [0, 1, 2].map(|k| Vec4::splat(r.o[k])),
            inv: [0, 1, 2].map(|k| Vec4::splat(r.inv[k])),
            t_min: Vec4::splat(r.t_min),
            near: [0, 1, 2].map(|k| if r.inv[k] < 0.0 { k + 3 } else { k }),
            far: [0, 1, 2].map(|k| if r.inv[k] < 0.0 { k } else { k + 3 }),
        }
    }
}

/// Turns the binary subtree at `root` into 4-wide nodes (depth-first, each
/// node before its children) and returns its node index: a node's children
/// are the binary node's grandchildren, the widest inner ones opened first.
fn collapse(bin: &[Node], out: &mut Vec<Node4>, root: usize) -> u32 {
    let index = out.len();
    out.push(Node4::EMPTY);
    let mut kids = [root; 4];
    let mut n = 1;
    if bin[root].count == 0 {
        kids[0] = root + 1;
        kids[1] = bin[root].index as usize;
        n = 2;
    }
    while n < 4 {
        let widest = kids[..n]
            .iter()
            .enumerate()
            .filter(|(_, c)| bin[**c].count == 0)
            .max_by(|a, b| bin[*a.1].half_area().total_cmp(&bin[*b.1].half_area()));
        let Some((k, &c)) = widest else { break };
        kids[k] = c + 1;
        kids[n] = bin[c].index as usize;
        n += 1;
    }
    let mut node = Node4::EMPTY;
    for (slot, &c) in kids[..n].iter().enumerate() {
        let b = bin[c];
        for axis in 0..3 {
            node.bounds[axis][slot] = b.min[axis];
            node.bounds[axis + 3][slot] = b.max[axis];
        }
        if b.count > 0 {
            node.child[slot] = b.index;
            node.count[slot] = b.count;
        } else {
            node.child[slot] = collapse(bin, out, c);
        }
    }
    out[index] = node;
    index as u32
}

/// A triangle as the intersection test wants it.
#[derive(Clone, Copy, Debug)]
struct Tri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
}

impl Tri {
    fn new(t: &[Vec3; 3]) -> Self {
        Self {
            v0: t[0],
            e1: t[1] - t[0],
            e2: t[2] - t[0],
        }
    }

    /// Möller-Trumbore: the hit distance when the ray meets the triangle
    /// with t in (t_min, t_max). Never true for a NaN anywhere (every
    /// comparison is written so that NaN fails it).
    #[inline(always)]
    fn hit(&self, r: &Ray, t_max: f32) -> Option<f32> {
        let p = r.d.cross(self.e2);
        let det = self.e1.dot(p);
        let inv_det = 1.0 / det;
        let s = r.o - self.v0;
        let u = s.dot(p) * inv_det;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(self.e1);
        let v = r.d.dot(q) * inv_det;
        if !(v >= 0.0 && u + v <= 1.0) {
            return None;
        }
        let t = self.e2.dot(q) * inv_det;
        (t > r.t_min && t < t_max).then_some(t)
    }
}

/// A ray with what the box test needs precomputed.
#[derive(Clone, Copy, Debug)]
struct Ray {
    o: Vec3,
    d: Vec3,
    inv: Vec3,
    t_min: f32,
}

impl Ray {
    /// The ray and its `t_max`, or None when (t_min, t_max) is empty or
    /// NaN.
    fn new(o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<(Self, f32)> {
        if t_min.is_nan() || t_max.is_nan() || t_min >= t_max {
            return None;
        }
        let ray = Self {
            o,
            d,
            inv: Vec3::new(safe_inv(d.x), safe_inv(d.y), safe_inv(d.z)),
            t_min,
        };
        Some((ray, t_max))
    }
}

/// 1/x, with zero (or a tiny subnormal) mapped to the largest finite value
/// of the same sign: `(b - o) * inv` is then finite or infinite, never NaN
/// (0 only when the origin lies exactly on a padded box face, where no
/// triangle of the box can be).
#[inline]
fn safe_inv(x: f32) -> f32 {
    let inv = 1.0 / x;
    if inv.is_finite() {
        inv
    } else {
        f32::MAX.copysign(x)
    }
}

/// A bounding volume hierarchy over triangles for shadow and closest-hit
/// rays (see the module documentation).
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    /// 4-wide nodes, depth-first, the root first; empty when no triangle
    /// can be hit.
    nodes: Vec<Node4>,
    /// Hittable triangles in leaf order.
    tris: Vec<Tri>,
    /// Input index of each triangle in leaf order.
    ids: Vec<u32>,
    /// Leaf-order slot of each input triangle, `u32::MAX` for degenerate
    /// ones.
    slots: Vec<u32>,
}

/// What the builder keeps per triangle.
#[derive(Clone, Copy, Debug)]
struct Prim {
    min: Vec3,
    max: Vec3,
    centre: Vec3,
}

/// An axis-aligned box under construction.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    min: Vec3,
    max: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    fn grow(&mut self, min: Vec3, max: Vec3) {
        self.min = self.min.min(min);
        self.max = self.max.max(max);
    }

    /// Half the surface area (0 for an empty box).
    fn half_area(&self) -> f32 {
        let e = self.max - self.min;
        if e.x < 0.0 {
            0.0
        } else {
            e.x * e.y + e.y * e.z + e.z * e.x
        }
    }
}

/// A triangle counts when its vertices are finite and its computed area
/// is not zero.
fn hittable(t: &[Vec3; 3]) -> bool {
    t.iter().all(|v| v.is_finite()) && (t[1] - t[0]).cross(t[2] - t[0]) != Vec3::ZERO
}

struct Builder<'a> {
    prims: &'a [Prim],
    ids: Vec<u32>,
    nodes: Vec<Node>,
}

/// A chosen split: the axis and the first bin of the right side.
#[derive(Clone, Copy, Debug)]
struct Split {
    axis: usize,
    bin: usize,
    cost: f32,
}

impl Builder<'_> {
    /// Builds the subtree over `ids[start..end]` (not empty) and returns its
    /// node index.
    fn node(&mut self, start: usize, end: usize, depth: usize) -> usize {
        let index = self.nodes.len();
        self.nodes.push(Node::default());
        let mut bounds = Aabb::EMPTY;
        let mut centres = Aabb::EMPTY;
        for &i in &self.ids[start..end] {
            let p = &self.prims[i as usize];
            bounds.grow(p.min, p.max);
            centres.grow(p.centre, p.centre);
        }
        // Padded by a few ulps of the node's scale, so every triangle lies
        // strictly inside its boxes: a ray in the plane of a face (a zero
        // direction component, see `safe_inv`) then never grazes a
        // triangle, and rounding in the slab test cannot cull a hit.
        let scale = bounds.min.abs().max(bounds.max.abs()).max_element();
        let pad = Vec3::splat(scale * (8.0 * f32::EPSILON) + 1e-30);
        let node = &mut self.nodes[index];
        node.min = (bounds.min - pad).to_array();
        node.max = (bounds.max + pad).to_array();
        let n = end - start;
        let mid = if n == 1 || (depth >= MEDIAN_DEPTH && n <= MAX_LEAF) {
            None
        } else if depth >= MEDIAN_DEPTH {
            Some(self.median(start, end, &centres))
        } else {
            match self.sah(start, end, &centres) {
                Some(split) => {
                    let area = bounds.half_area();
                    let cost = if area > 0.0 {
                        TRAVERSAL_COST + split.cost / area
                    } else {
                        TRAVERSAL_COST
                    };
                    if n <= MAX_LEAF && cost >= n as f32 {
                        None
                    } else {
                        Some(self.partition(start, end, &centres, split))
                    }
                }
                // All centres coincide: any split is as good as another.
                None if n > MAX_LEAF => Some(start + n / 2),
                None => None,
            }
        };
        match mid {
            None => {
                let node = &mut self.nodes[index];
                node.index = start as u32;
                node.count = n as u32;
            }
            Some(mid) => {
                self.node(start, mid, depth + 1);
                let right = self.node(mid, end, depth + 1);
                self.nodes[index].index = right as u32;
            }
        }
        index
    }

    /// The bin of a centre coordinate (`scale` = BINS / extent, shrunk so
    /// the maximum lands in the last bin).
    #[inline]
    fn bin(c: f32, min: f32, scale: f32) -> usize {
        (((c - min) * scale) as usize).min(BINS - 1)
    }

    fn scale(centres: &Aabb, axis: usize) -> f32 {
        let extent = centres.max[axis] - centres.min[axis];
        BINS as f32 * (1.0 - 1e-6) / extent
    }

    /// The cheapest binned SAH split (cost = sum of half areas times
    /// counts), or None when the centres span no axis.
    fn sah(&self, start: usize, end: usize, centres: &Aabb) -> Option<Split> {
        let mut best: Option<Split> = None;
        for axis in 0..3 {
            let extent = centres.max[axis] - centres.min[axis];
            // NaN only when coordinates near f32::MAX overflow: no split.
            if extent.is_nan() || extent <= 0.0 {
                continue;
            }
            let scale = Self::scale(centres, axis);
            let mut boxes = [Aabb::EMPTY; BINS];
            let mut counts = [0u32; BINS];
            for &i in &self.ids[start..end] {
                let p = &self.prims[i as usize];
                let b = Self::bin(p.centre[axis], centres.min[axis], scale);
                boxes[b].grow(p.min, p.max);
                counts[b] += 1;
            }
            // right_cost[b]: cost of bins b.. as one child.
            let mut right_cost = [0f32; BINS];
            let mut acc = Aabb::EMPTY;
            let mut count = 0u32;
            for b in (1..BINS).rev() {
                acc.grow(boxes[b].min, boxes[b].max);
                count += counts[b];
                right_cost[b] = acc.half_area() * count as f32;
            }
            let mut acc = Aabb::EMPTY;
            let mut count = 0u32;
            for b in 1..BINS {
                acc.grow(boxes[b - 1].min, boxes[b - 1].max);
                count += counts[b - 1];
                let right = (end - start) as u32 - count;
                if count == 0 || right == 0 {
                    continue;
                }
                let cost = acc.half_area() * count as f32 + right_cost[b];
                if best.is_none_or(|s| cost < s.cost) {
                    best = Some(Split { axis, bin: b, cost });
                }
            }
        }
        best
    }

    /// Moves the triangles of bins below `split.bin` first; returns where
    /// the right side starts.
    fn partition(&mut self, start: usize, end: usize, centres: &Aabb, split: Split) -> usize {
        let axis = split.axis;
        let scale = Self::scale(centres, axis);
        let min = centres.min[axis];
        let prims = self.prims;
        let left = |i: u32| Self::bin(prims[i as usize].centre[axis], min, scale) < split.bin;
        let ids = &mut self.ids;
        let (mut i, mut j) = (start, end);
        while i < j {
            if left(ids[i]) {
                i += 1;
            } else {
                j -= 1;
                ids.swap(i, j);
            }
        }
        debug_assert!(i > start && i < end);
        i
    }

    /// Splits at the median centre along the widest axis.
    fn median(&mut self, start: usize, end: usize, centres: &Aabb) -> usize {
        let e = centres.max - centres.min;
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let mid = (end - start) / 2;
        let prims = self.prims;
        self.ids[start..end].select_nth_unstable_by(mid, |&a, &b| {
            prims[a as usize].centre[axis].total_cmp(&prims[b as usize].centre[axis])
        });
        start + mid
    }
}

impl Bvh {
    /// Builds over `triangles` (world space, relative to an origin of the
    /// caller's choice). Degenerate triangles (zero area, non-finite
    /// vertices) are allowed and never hit; indices reported by queries are
    /// positions in `triangles`.
    ///
    /// # Panics
    /// When there are `u32::MAX` triangles or more.
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        assert!(
            triangles.len() < u32::MAX as usize,
            "too many triangles for a Bvh"
        );
        let mut ids = Vec::with_capacity(triangles.len());
        let prims: Vec<Prim> = triangles
            .iter()
            .map(|t| {
                let min = t[0].min(t[1]).min(t[2]);
                let max = t[0].max(t[1]).max(t[2]);
                Prim {
                    min,
                    max,
                    centre: (min + max) * 0.5,
                }
            })
            .collect();
        for (i, t) in triangles.iter().enumerate() {
            if hittable(t) {
                ids.push(i as u32);
            }
        }
        let mut slots = vec![u32::MAX; triangles.len()];
        if ids.is_empty() {
            return Bvh {
                slots,
                ..Bvh::default()
            };
        }
        let mut builder = Builder {
            prims: &prims,
            ids,
            nodes: Vec::with_capacity(2 * triangles.len() / MAX_LEAF + 1),
        };
        builder.node(0, builder.ids.len(), 0);
        let Builder {
            ids, nodes: bin, ..
        } = builder;
        let mut nodes = Vec::with_capacity(bin.len() / 2 + 1);
        collapse(&bin, &mut nodes, 0);
        let tris = ids
            .iter()
            .map(|&i| Tri::new(&triangles[i as usize]))
            .collect();
        for (slot, &i) in ids.iter().enumerate() {
            slots[i as usize] = slot as u32;
        }
        Bvh {
            nodes,
            tris,
            ids,
            slots,
        }
    }

    /// Number of triangles given to [`Bvh::build`], degenerate ones
    /// included (valid hint indices are below it).
    pub fn triangle_count(&self) -> usize {
        self.slots.len()
    }

    /// Number of nodes of the 4-wide tree (each holds up to four children,
    /// inner nodes or leaves of at most [`MAX_LEAF`] triangles); 0 when
    /// nothing can be hit.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Whether any triangle is hit with t in (t_min, t_max), t measured
    /// along `dir` (not necessarily unit: t is in units of `|dir|`, so
    /// `dir = light - origin` with `t_max = 1` stops at the light).
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        Ray::new(origin, dir, t_min, t_max)
            .is_some_and(|(ray, t_max)| self.any_hit(&ray, t_max).is_some())
    }

    /// As [`Bvh::occluded`], but first tests triangle `*hint` (an index
    /// returned earlier; `u32::MAX` or any index out of range = none). On a
    /// hit `*hint` becomes the blocking triangle's index; on a miss it is
    /// left as it was, so the next ray tries it again. Shadow rays from
    /// neighbouring texels to one light are usually blocked by the same
    /// triangle: keep one hint per light per run of neighbouring texels.
    pub fn occluded_hinted(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        hint: &mut u32,
    ) -> bool {
        let Some((ray, t_max)) = Ray::new(origin, dir, t_min, t_max) else {
            return false;
        };
        if let Some(&slot) = self.slots.get(*hint as usize)
            && let Some(tri) = self.tris.get(slot as usize)
            && tri.hit(&ray, t_max).is_some()
        {
            return true;
        }
        match self.any_hit(&ray, t_max) {
            Some(slot) => {
                *hint = self.ids[slot as usize];
                true
            }
            None => false,
        }
    }

    /// The closest hit with t in (t_min, t_max): `(t, triangle index)`, t in
    /// units of `|dir|` as in [`Bvh::occluded`].
    pub fn intersect(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<(f32, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let (ray, t_max) = Ray::new(origin, dir, t_min, t_max)?;
        let mut best = (t_max, u32::MAX);
        self.closest_from::<STACK_SIZE>(0, &Ray4::new(&ray), &ray, &mut best);
        (best.1 != u32::MAX).then(|| (best.0, self.ids[best.1 as usize]))
    }

    /// Closest hit in the subtree at node `root`: shrinks `best` (t and
    /// leaf-order slot) on every nearer hit. `N` entries of stack; a
    /// subtree that finds it full is searched by a recursive call.
    fn closest_from<const N: usize>(&self, root: u32, r4: &Ray4, ray: &Ray, best: &mut (f32, u32)) {
        let mut stack = [(0u32, 0f32); N];
        let mut sp = 0;
        let mut index = root;
        loop {
            let node = &self.nodes[index as usize];
            let (near, mut mask) = node.hit(r4, best.0);
            let near = near.to_array();
            let base = sp;
            while mask != 0 {
                let k = mask.trailing_zeros() as usize & 3;
                mask &= mask - 1;
                let (child, count) = (node.child[k], node.count[k]);
                if count > 0 {
                    let first = child as usize;
                    for (i, tri) in self.tris[first..first + count as usize].iter().enumerate() {
                        if let Some(t) = tri.hit(ray, best.0) {
                            *best = (t, (first + i) as u32);
                        }
                    }
                } else if sp < N {
                    stack[sp] = (child, near[k]);
                    sp += 1;
                } else {
                    self.closest_from::<N>(child, r4, ray, best);
                }
            }
            // Nearest child on top.
            for i in base + 1..sp {
                let mut j = i;
                while j > base && stack[j - 1].1 < stack[j].1 {
                    stack.swap(j - 1, j);
                    j -= 1;
                }
            }
            // Pop the next node still nearer than the best hit.
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (i, t) = stack[sp];
                if t < best.0 {
                    index = i;
                    break;
                }
            }
        }
    }

    /// Any hit: the leaf-order slot of a blocking triangle.
    #[inline]
    fn any_hit(&self, ray: &Ray, t_max: f32) -> Option<u32> {
        if self.nodes.is_empty() {
            return None;
        }
        self.any_hit_from::<STACK_SIZE>(0, &Ray4::new(ray), ray, t_max)
    }

    /// Any hit in the subtree at node `root`, with `N` entries of stack (as
    /// [`Bvh::closest_from`]).
    fn any_hit_from<const N: usize>(
        &self,
        root: u32,
        r4: &Ray4,
        ray: &Ray,
        t_max: f32,
    ) -> Option<u32> {
        let mut stack = [0u32; N];
        let mut sp = 0;
        let mut index = root;
        loop {
            let node = &self.nodes[index as usize];
            let (_, mut mask) = node.hit(r4, t_max);
            while mask != 0 {
                let k = mask.trailing_zeros() as usize & 3;
                mask &= mask - 1;
                let (child, count) = (node.child[k], node.count[k]);
                if count > 0 {
                    let first = child as usize;
                    for (i, tri) in self.tris[first..first + count as usize].iter().enumerate() {
                        if tri.hit(ray, t_max).is_some() {
                            return Some((first + i) as u32);
                        }
                    }
                } else if sp < N {
                    stack[sp] = child;
                    sp += 1;
                } else if let Some(slot) = self.any_hit_from::<N>(child, r4, ray, t_max) {
                    return Some(slot);
                }
            }
            if sp == 0 {
                return None;
            }
            sp -= 1;
            index = stack[sp];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64: a tiny deterministic generator.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        fn f(&mut self) -> f32 {
            (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
        }

        /// Uniform in [lo, hi).
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.f()
        }

        fn vec(&mut self, lo: f32, hi: f32) -> Vec3 {
            Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
        }

        /// Uniform on the unit sphere.
        fn dir(&mut self) -> Vec3 {
            loop {
                let v = self.vec(-1.0, 1.0);
                let l = v.length_squared();
                if l > 1e-4 && l <= 1.0 {
                    return v / l.sqrt();
                }
            }
        }

        fn below(&mut self, n: usize) -> usize {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// A soup of `n` random triangles of varied size in a 10 m cube.
    fn soup(rng: &mut Rng, n: usize) -> Vec<[Vec3; 3]> {
        (0..n)
            .map(|_| {
                let c = rng.vec(-5.0, 5.0);
                let s = if rng.f() < 0.1 { 3.0 } else { 0.4 };
                [c + rng.vec(-s, s), c + rng.vec(-s, s), c + rng.vec(-s, s)]
            })
            .collect()
    }

    /// Brute force with the same triangle test (leaf culling is what the
    /// tests check): every hit with t in (t_min, t_max), input order.
    fn brute(tris: &[[Vec3; 3]], o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Vec<(f32, u32)> {
        let Some((ray, t_max)) = Ray::new(o, d, t_min, t_max) else {
            return Vec::new();
        };
        tris.iter()
            .enumerate()
            .filter(|(_, t)| hittable(t))
            .filter_map(|(i, t)| Tri::new(t).hit(&ray, t_max).map(|h| (h, i as u32)))
            .collect()
    }

    /// Checks every query against brute force for one ray.
    fn check(
        bvh: &Bvh,
        tris: &[[Vec3; 3]],
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
        rng: &mut Rng,
    ) {
        let hits = brute(tris, o, d, t_min, t_max);
        let closest = hits.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
        let got = bvh.intersect(o, d, t_min, t_max);
        match (closest, got) {
            (None, None) => {}
            (Some((t, _)), Some((gt, gi))) => {
                assert_eq!(t, gt, "closest t, ray {o} {d}");
                assert!(
                    hits.contains(&(gt, gi)),
                    "reported triangle {gi} is a hit at {gt}"
                );
            }
            _ => panic!("intersect {got:?} vs brute {closest:?}, ray {o} {d} ({t_min}, {t_max})"),
        }
        assert_eq!(bvh.occluded(o, d, t_min, t_max), !hits.is_empty());
        // A one-entry stack: overflowing subtrees are searched recursively.
        if let (Some((ray, t_max)), false) = (Ray::new(o, d, t_min, t_max), bvh.nodes.is_empty()) {
            let r4 = Ray4::new(&ray);
            let slot = bvh.any_hit_from::<1>(0, &r4, &ray, t_max);
            assert_eq!(slot.is_some(), !hits.is_empty());
            let mut best = (t_max, u32::MAX);
            bvh.closest_from::<1>(0, &r4, &ray, &mut best);
            assert_eq!(got.map(|g| g.0), (best.1 != u32::MAX).then_some(best.0));
        }
        // No hint, a right hint, a wrong hint, a degenerate or out-of-range one.
        let mut hints = vec![
            u32::MAX,
            rng.below(tris.len().max(1)) as u32,
            tris.len() as u32,
        ];
        if let Some(&(_, i)) = hits.first() {
            hints.push(i);
        }
        for h in hints {
            let mut hint = h;
            let occluded = bvh.occluded_hinted(o, d, t_min, t_max, &mut hint);
            assert_eq!(occluded, !hits.is_empty(), "hinted with {h}");
            if occluded {
                assert!(
                    hits.iter().any(|&(_, i)| i == hint),
                    "hint {hint} is a blocker"
                );
                if hits.iter().any(|&(_, i)| i == h) {
                    assert_eq!(hint, h, "a right hint is kept");
                }
            } else {
                assert_eq!(hint, h, "a miss keeps the hint");
            }
        }
    }

    #[test]
    fn matches_brute_force_on_random_soups() {
        let mut rng = Rng(1);
        for &n in &[1usize, 2, 3, 5, 17, 100, 1000, 3000] {
            let tris = soup(&mut rng, n);
            let bvh = Bvh::build(&tris);
            assert_eq!(bvh.triangle_count(), n);
            assert!(bvh.node_count() >= 1);
            for k in 0..2000 {
                let o = rng.vec(-7.0, 7.0);
                // Half of the rays aim at a triangle, so hits are common.
                let d = if k % 2 == 0 {
                    let t = &tris[rng.below(n)];
                    let (a, b) = (rng.f(), rng.f());
                    let (a, b) = if a + b > 1.0 {
                        (1.0 - a, 1.0 - b)
                    } else {
                        (a, b)
                    };
                    t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]) - o
                } else {
                    rng.dir() * rng.range(0.1, 20.0)
                };
                let (t_min, t_max) = match k % 4 {
                    0 => (0.0, f32::INFINITY),
                    1 => (1e-4, 1.0 + 1e-3),
                    2 => (rng.range(0.0, 0.5), rng.range(0.5, 1.5)),
                    _ => (1e-3, 0.7),
                };
                check(&bvh, &tris, o, d, t_min, t_max, &mut rng);
            }
        }
    }

    /// Checks the 4-wide tree: every hittable triangle is in exactly one
    /// leaf whose box holds it, every child's boxes lie in its slot's box,
    /// nodes come depth-first, leaves are small, unused slots are empty.
    /// Returns the number of nodes reached and the depth.
    fn check_tree(bvh: &Bvh, tris: &[[Vec3; 3]]) -> (usize, usize) {
        let mut seen = vec![false; tris.len()];
        fn walk(bvh: &Bvh, i: usize, seen: &mut [bool], tris: &[[Vec3; 3]]) -> (usize, usize) {
            let n = &bvh.nodes[i];
            let (mut nodes, mut depth) = (1, 1);
            let slot_box = |k: usize| {
                let b = n.bounds.map(|v| v[k]);
                (Vec3::new(b[0], b[1], b[2]), Vec3::new(b[3], b[4], b[5]))
            };
            for k in 0..4 {
                let (min, max) = slot_box(k);
                if min == Vec3::INFINITY && max == Vec3::NEG_INFINITY {
                    assert_eq!(n.count[k], 0);
                    continue;
                }
                assert!(min.cmple(max).all());
                let count = n.count[k] as usize;
                if count > 0 {
                    assert!(count <= MAX_LEAF);
                    for s in n.child[k]..n.child[k] + count as u32 {
                        let id = bvh.ids[s as usize] as usize;
                        assert!(!seen[id]);
                        seen[id] = true;
                        assert_eq!(bvh.slots[id], s);
                        for v in &tris[id] {
                            assert!(v.cmpge(min).all() && v.cmple(max).all());
                        }
                    }
                } else {
                    let c = n.child[k] as usize;
                    assert!(c > i);
                    let m = &bvh.nodes[c];
                    for j in 0..4 {
                        let b = m.bounds.map(|v| v[j]);
                        if b[0] != f32::INFINITY {
                            assert!(Vec3::new(b[0], b[1], b[2]).cmpge(min).all());
                            assert!(Vec3::new(b[3], b[4], b[5]).cmple(max).all());
                        }
                    }
                    let (cn, cd) = walk(bvh, c, seen, tris);
                    nodes += cn;
                    depth = depth.max(cd + 1);
                }
            }
            (nodes, depth)
        }
        let reached = walk(bvh, 0, &mut seen, tris);
        for (i, t) in tris.iter().enumerate() {
            assert_eq!(seen[i], hittable(t), "triangle {i}");
        }
        reached
    }

    #[test]
    fn tree_is_well_formed() {
        let mut rng = Rng(2);
        for n in [1, 2, 4, 5, 16, 17, 5000] {
            let tris = soup(&mut rng, n);
            let bvh = Bvh::build(&tris);
            let (nodes, _) = check_tree(&bvh, &tris);
            assert_eq!(nodes, bvh.node_count());
        }
        assert_eq!(std::mem::size_of::<Node>(), 32);
        assert_eq!(std::mem::size_of::<Node4>(), 128);
    }

    #[test]
    fn deep_unbalanced_trees() {
        // Triangles at exponentially growing distances make SAH split one
        // triangle off at a time, down to the median fallback; the query
        // still visits every hit region correctly.
        let tris: Vec<[Vec3; 3]> = (0..400)
            .map(|i| {
                let x = 1.05f32.powi(i);
                [
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                    Vec3::new(x, 0.0, 1.0),
                ]
            })
            .collect();
        let bvh = Bvh::build(&tris);
        let (_, depth) = check_tree(&bvh, &tris);
        assert!(depth > 10, "depth {depth}");
        let mut rng = Rng(9);
        for _ in 0..500 {
            let o = Vec3::new(-1.0, rng.range(0.0, 0.5), rng.range(0.0, 0.5));
            let d = Vec3::new(1.0, rng.range(-0.001, 0.001), rng.range(-0.001, 0.001));
            check(&bvh, &tris, o, d, 0.0, f32::INFINITY, &mut rng);
            check(
                &bvh,
                &tris,
                o,
                d,
                rng.range(0.0, 1e5),
                f32::INFINITY,
                &mut rng,
            );
        }
    }

    #[test]
    fn coincident_triangles_build_small_leaves() {
        // Identical triangles: no SAH split exists, the builder still
        // bounds leaf size and depth.
        let t = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let tris = vec![t; 1000];
        let bvh = Bvh::build(&tris);
        check_tree(&bvh, &tris);
        let d = Vec3::new(0.0, 0.0, -1.0);
        let o = Vec3::new(0.25, 0.25, 1.0);
        assert!(bvh.occluded(o, d, 0.0, 2.0));
        assert_eq!(bvh.intersect(o, d, 0.0, 2.0).map(|h| h.0), Some(1.0));
        assert!(!bvh.occluded(o, d, 0.0, 0.99));
    }

    #[test]
    fn degenerate_triangles_never_hit() {
        let p = Vec3::new(0.0, 0.0, 0.0);
        let tris = vec![
            [p, p, p],                                        // a point
            [p, Vec3::X, Vec3::X * 2.0],                      // collinear
            [p, Vec3::X, Vec3::X],                            // repeated vertex
            [p, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Y],      // NaN
            [p, Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::Y], // infinite
            [
                Vec3::new(0.0, 0.0, 5.0),
                Vec3::new(1.0, 0.0, 5.0),
                Vec3::new(0.0, 1.0, 5.0),
            ],
        ];
        let bvh = Bvh::build(&tris);
        assert_eq!(bvh.triangle_count(), 6);
        let mut rng = Rng(3);
        for _ in 0..2000 {
            let o = rng.vec(-2.0, 2.0);
            let d = rng.dir();
            if let Some((_, i)) = bvh.intersect(o, d, 0.0, f32::INFINITY) {
                assert_eq!(i, 5);
            }
            let mut hint = rng.below(6) as u32;
            if bvh.occluded_hinted(o, d, 0.0, f32::INFINITY, &mut hint) {
                assert_eq!(hint, 5);
            }
            check(&bvh, &tris, o, d, 0.0, f32::INFINITY, &mut rng);
        }
        // Rays along the degenerate ones' lines.
        for o in [Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.5, -1.0, 0.0)] {
            for d in [Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)] {
                assert!(!bvh.occluded(o, d, 0.0, 10.0));
            }
        }
        // Only degenerate triangles: an empty tree.
        let only = Bvh::build(&tris[..5]);
        assert_eq!(only.node_count(), 0);
        assert!(!only.occluded(Vec3::ZERO, Vec3::Z, 0.0, 1.0));
    }

    #[test]
    fn empty_input() {
        let bvh = Bvh::build(&[]);
        assert_eq!(bvh.triangle_count(), 0);
        assert_eq!(bvh.node_count(), 0);
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY));
        let mut hint = 7;
        assert!(!bvh.occluded_hinted(Vec3::ZERO, Vec3::X, 0.0, 1.0, &mut hint));
        assert_eq!(hint, 7);
        assert_eq!(bvh.intersect(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY), None);
    }

    /// An axis-aligned grid of unit quads (two triangles each) in the
    /// plane `axis = 0`, from -n to n on the other two axes.
    fn grid(axis: usize, n: i32) -> Vec<[Vec3; 3]> {
        let place = |a: f32, b: f32| {
            let mut v = [0.0; 3];
            v[(axis + 1) % 3] = a;
            v[(axis + 2) % 3] = b;
            Vec3::from_array(v)
        };
        let mut tris = Vec::new();
        for i in -n..n {
            for j in -n..n {
                let (a, b) = (i as f32, j as f32);
                tris.push([place(a, b), place(a + 1.0, b), place(a + 1.0, b + 1.0)]);
                tris.push([place(a, b), place(a + 1.0, b + 1.0), place(a, b + 1.0)]);
            }
        }
        tris
    }

    #[test]
    fn axis_parallel_rays() {
        let mut rng = Rng(4);
        let mut tris = grid(0, 4);
        tris.extend(
            grid(1, 4)
                .iter()
                .map(|t| t.map(|v| v + Vec3::new(0.0, 2.0, 0.0))),
        );
        tris.extend(soup(&mut rng, 200));
        let bvh = Bvh::build(&tris);
        let axes = [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z];
        for k in 0..3000 {
            // Origins on a coarse lattice hit box faces and edges exactly.
            let o = if k % 2 == 0 {
                rng.vec(-6.0, 6.0)
            } else {
                Vec3::new(
                    rng.below(13) as f32 - 6.0 + 0.5 * (rng.below(2) as f32),
                    rng.below(13) as f32 - 6.0,
                    rng.below(13) as f32 - 6.0 + 0.25,
                )
            };
            let mut d = axes[rng.below(6)] * rng.range(0.5, 3.0);
            if k % 3 == 0 {
                // Two zero components of the other kind: one axis zeroed.
                d = rng.dir();
                d[rng.below(3)] = if rng.f() < 0.5 { 0.0 } else { -0.0 };
            }
            check(&bvh, &tris, o, d, 0.0, f32::INFINITY, &mut rng);
            check(&bvh, &tris, o, d, 1e-4, 2.0, &mut rng);
        }
        // A known answer: straight down -X onto the x = 0 grid.
        let hit = bvh.intersect(Vec3::new(3.0, 0.3, 0.6), -Vec3::X, 0.0, f32::INFINITY);
        assert_eq!(hit.map(|h| h.0), Some(3.0));
        // Zero direction: never a hit, no panic.
        assert!(!bvh.occluded(Vec3::new(1.0, 0.3, 0.6), Vec3::ZERO, 0.0, 10.0));
        assert_eq!(
            bvh.intersect(Vec3::new(1.0, 0.3, 0.6), Vec3::ZERO, 0.0, 10.0),
            None
        );
    }

    #[test]
    fn t_limits() {
        // Three parallel quads at z = 1, 2, 3; the ray goes up +Z from 0.
        let mut tris = Vec::new();
        for z in [1.0f32, 2.0, 3.0] {
            tris.push([
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, -1.0, z),
                Vec3::new(1.0, 1.0, z),
            ]);
            tris.push([
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, 1.0, z),
                Vec3::new(-1.0, 1.0, z),
            ]);
        }
        let bvh = Bvh::build(&tris);
        let o = Vec3::new(0.1, 0.3, 0.0);
        let d = Vec3::new(0.0, 0.0, 2.0); // not unit: t = z / 2
        let t = |t_min, t_max| bvh.intersect(o, d, t_min, t_max).map(|h| h.0);
        assert_eq!(t(0.0, f32::INFINITY), Some(0.5));
        assert_eq!(t(0.5, f32::INFINITY), Some(1.0), "t_min is exclusive");
        assert_eq!(t(0.6, 1.0), None, "t_max is exclusive");
        assert_eq!(t(0.6, 1.01), Some(1.0));
        assert_eq!(t(1.2, 1.6), Some(1.5));
        assert_eq!(t(0.0, 0.5), None);
        assert!(!bvh.occluded(o, d, 0.51, 0.99));
        assert!(bvh.occluded(o, d, 0.51, 1.01));
        assert!(!bvh.occluded(o, d, 1.6, f32::INFINITY));
        assert!(
            !bvh.occluded(o, -d, 0.0, f32::INFINITY),
            "behind the origin"
        );
        // A hint outside the interval does not count.
        let mut hint = 0;
        assert!(!bvh.occluded_hinted(o, d, 0.6, 0.99, &mut hint));
        assert_eq!(hint, 0);
        assert!(bvh.occluded_hinted(o, d, 0.6, 1.01, &mut hint));
        assert!(hint == 2 || hint == 3);
    }

    #[test]
    fn surface_origin_does_not_self_hit() {
        let mut rng = Rng(5);
        for _ in 0..20_000 {
            let t = [rng.vec(-8.0, 8.0), rng.vec(-8.0, 8.0), rng.vec(-8.0, 8.0)];
            let bvh = Bvh::build(&[t]);
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            let (a, b) = (rng.f(), rng.f());
            let (a, b) = if a + b > 1.0 {
                (1.0 - a, 1.0 - b)
            } else {
                (a, b)
            };
            let o = t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]);
            // Away from the surface, not grazing; either side.
            let mut d = rng.dir();
            if d.dot(n).abs() < 0.05 {
                continue;
            }
            if rng.f() < 0.5 {
                d *= rng.range(0.5, 10.0);
            }
            let t_min = 1e-4 / d.length();
            assert!(!bvh.occluded(o, d, t_min, f32::INFINITY), "{t:?} {o} {d}");
            assert_eq!(bvh.intersect(o, d, t_min, f32::INFINITY), None);
            // With t_min = 0 the surface itself may or may not be found,
            // but nothing is NaN.
            if let Some((t, _)) = bvh.intersect(o, d, 0.0, f32::INFINITY) {
                assert!(t.is_finite() && t < 1e-4);
            }
        }
    }

    #[test]
    fn closed_box_blocks_every_ray_from_inside() {
        // A tessellated cube: rays from inside always hit it and never
        // escape through shared edges more often than rounding allows.
        let mut tris = Vec::new();
        for axis in 0..3 {
            for side in [-4.0f32, 4.0] {
                let mut off = Vec3::ZERO;
                off[axis] = side;
                tris.extend(grid(axis, 4).iter().map(|t| t.map(|v| v + off)));
            }
        }
        let bvh = Bvh::build(&tris);
        let mut rng = Rng(6);
        let mut escaped = 0;
        for _ in 0..20_000 {
            let o = rng.vec(-3.9, 3.9);
            let d = rng.dir();
            if bvh.intersect(o, d, 0.0, f32::INFINITY).is_none() {
                escaped += 1;
            }
            let hit = bvh.intersect(o, d, 0.0, f32::INFINITY);
            if let Some((t, _)) = hit {
                let p = o + t * d;
                assert!(p.abs().max_element() > 3.999 && p.abs().max_element() < 4.001);
            }
        }
        assert!(escaped <= 2, "{escaped} rays escaped");
    }

    #[test]
    fn bvh_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<Bvh>();
    }
}
