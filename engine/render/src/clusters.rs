//! Clustered light culling: the view frustum cut into screen tiles of
//! [`TILE_PIXELS`] pixels and [`SLICES`] depth slices (exponential in depth
//! for a perspective camera, even for an orthographic one), each cluster
//! listing the ranged live lights whose range sphere can reach it. A
//! fragment then loops over the unranged live lights and its own cluster's
//! list, not over every light: the lecture's "skip the lights too far
//! away", per region of the screen. (Mixed lights need no clusters: a
//! lightmapped texel names the four at most that reach it.)
//!
//! Data comes from the gathered light block (the ranged live lights,
//! `[unranged_count, dynamic_count)`, camera-relative) and the active view;
//! it goes to the frame's storage buffer (`Clusters` in `phong.wgsl`),
//! rebuilt only when those lights' spheres or the view change.
//!
//! The assignment is conservative: a light is listed in every cluster whose
//! bounding box (in view space, padded in depth) its sphere touches, and
//! that box holds every point the cluster's pixels can see, so culling
//! never removes a light from a pixel it reaches (tests: brute-force
//! sampling of cluster frusta; GPU frames against the reference with lights
//! on tile and slice boundaries and a sphere touching the frustum only at a
//! corner).

use bytemuck::{Pod, Zeroable};
use glam::{DVec3, DVec4};
use phong_core::components::Projection;
use phong_core::gather::GpuLight;
use phong_core::view::View;

/// Side of a screen tile, pixels.
pub const TILE_PIXELS: u32 = 32;
/// Depth slices.
pub const SLICES: u32 = 16;
/// Relative padding of a slice's depth range (the fragment computes its
/// slice in f32; a point on a slice boundary may land on either side).
const DEPTH_PAD: f64 = 1e-3;

/// The head of the cluster buffer (WGSL `ClusterHeader` in `phong.wgsl`);
/// the cells (offset, count per cluster) and the light indices follow as
/// one `u32` array.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub(crate) struct ClusterHeader {
    /// Tiles across, tiles down, slices, tile size in pixels.
    pub(crate) grid: [u32; 4],
    /// Perspective: near, slices / ln(far / near), 0, 0. Orthographic:
    /// near, slices / (far - near), 1, 0. Depth is the distance along the
    /// camera's forward axis.
    pub(crate) depth: [f32; 4],
}

/// The grid of one view.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Grid {
    tiles: (u32, u32),
    size: (u32, u32),
    near: f64,
    far: f64,
    orthographic: bool,
    /// `clip_from_view` x and y scales (perspective: focal lengths;
    /// orthographic: 1 / half extents).
    scale: (f64, f64),
}

impl Grid {
    fn of(view: &View) -> Self {
        let (near, far, orthographic) = match view.projection.projection {
            Projection::Perspective { near, far, .. } => (near, far, false),
            Projection::Orthographic { near, far, .. } => (near, far, true),
        };
        let size = (view.size.0.max(1), view.size.1.max(1));
        Self {
            tiles: (size.0.div_ceil(TILE_PIXELS), size.1.div_ceil(TILE_PIXELS)),
            size,
            near,
            far,
            orthographic,
            scale: (view.clip_from_view.x_axis.x, view.clip_from_view.y_axis.y),
        }
    }

    fn clusters(&self) -> usize {
        (self.tiles.0 * self.tiles.1 * SLICES) as usize
    }

    fn header(&self) -> ClusterHeader {
        let (a, b) = if self.orthographic {
            (self.near, SLICES as f64 / (self.far - self.near))
        } else {
            (self.near, SLICES as f64 / (self.far / self.near).ln())
        };
        ClusterHeader {
            grid: [self.tiles.0, self.tiles.1, SLICES, TILE_PIXELS],
            depth: [a as f32, b as f32, self.orthographic as u32 as f32, 0.0],
        }
    }

    /// The depth range `[d0, d1]` of slice `k`, padded; the first slice
    /// reaches down to the near plane, the last up to the far plane.
    fn slice_depths(&self, k: u32) -> (f64, f64) {
        let t = |k: u32| k as f64 / SLICES as f64;
        let at = |t: f64| {
            if self.orthographic {
                self.near + (self.far - self.near) * t
            } else {
                self.near * (self.far / self.near).powf(t)
            }
        };
        let (d0, d1) = (at(t(k)), at(t(k + 1)));
        let pad = (d1 - d0).abs() * DEPTH_PAD + d1.abs() * DEPTH_PAD;
        (d0 - pad, d1 + pad)
    }

    /// The slice of depth `d` (clamped to the grid).
    fn slice_of(&self, d: f64) -> u32 {
        let s = if self.orthographic {
            (d - self.near) / (self.far - self.near) * SLICES as f64
        } else {
            (d.max(self.near) / self.near).ln() / (self.far / self.near).ln() * SLICES as f64
        };
        (s.max(0.0) as u32).min(SLICES - 1)
    }

    /// View-space x (or y) at normalised device coordinate `ndc` and depth
    /// `d`.
    fn view_xy(&self, ndc: f64, d: f64, scale: f64) -> f64 {
        if self.orthographic {
            ndc / scale
        } else {
            ndc * d / scale
        }
    }

    /// NDC x of pixel column `px` (a tile edge), NDC y of pixel row `py`
    /// (rows go down, NDC y up).
    fn ndc(&self, px: u32, py: u32) -> (f64, f64) {
        (
            2.0 * px as f64 / self.size.0 as f64 - 1.0,
            1.0 - 2.0 * py as f64 / self.size.1 as f64,
        )
    }

    /// The view-space bounding box of tile (tx, ty) over depths [d0, d1]
    /// (view space looks down -z: z runs from -d1 to -d0).
    fn tile_box(&self, tx: u32, ty: u32, d0: f64, d1: f64) -> (DVec3, DVec3) {
        let (x0, y1) = self.ndc(tx * TILE_PIXELS, ty * TILE_PIXELS);
        let (x1, y0) = self.ndc(
            ((tx + 1) * TILE_PIXELS).min(self.size.0),
            ((ty + 1) * TILE_PIXELS).min(self.size.1),
        );
        let mut lo = DVec3::splat(f64::MAX);
        let mut hi = DVec3::splat(f64::MIN);
        for d in [d0, d1] {
            for (nx, ny) in [(x0, y0), (x1, y1)] {
                let p = DVec3::new(
                    self.view_xy(nx, d, self.scale.0),
                    self.view_xy(ny, d, self.scale.1),
                    -d,
                );
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        (lo, hi)
    }

    /// The tiles a view-space box `[lo, hi]` over depths [d0, d1] (d0 > 0
    /// for a perspective view) can project into: `(tx0, tx1, ty0, ty1)`
    /// inclusive, or `None` off screen.
    fn tile_range(&self, lo: DVec3, hi: DVec3, d0: f64, d1: f64) -> Option<(u32, u32, u32, u32)> {
        let project = |v: f64, scale: f64, d: f64| {
            if self.orthographic {
                v * scale
            } else {
                v * scale / d
            }
        };
        let (mut nx0, mut nx1, mut ny0, mut ny1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for d in [d0, d1] {
            for x in [lo.x, hi.x] {
                let n = project(x, self.scale.0, d);
                nx0 = nx0.min(n);
                nx1 = nx1.max(n);
            }
            for y in [lo.y, hi.y] {
                let n = project(y, self.scale.1, d);
                ny0 = ny0.min(n);
                ny1 = ny1.max(n);
            }
        }
        if nx1 < -1.0 || nx0 > 1.0 || ny1 < -1.0 || ny0 > 1.0 {
            return None;
        }
        let px =
            |n: f64| ((n + 1.0) * 0.5 * self.size.0 as f64).clamp(0.0, self.size.0 as f64 - 1.0);
        let py =
            |n: f64| ((1.0 - n) * 0.5 * self.size.1 as f64).clamp(0.0, self.size.1 as f64 - 1.0);
        let t = |p: f64| (p as u32) / TILE_PIXELS;
        Some((t(px(nx0)), t(px(nx1)), t(py(ny1)), t(py(ny0))))
    }
}

/// What one build of the clusters holds (for reports and tests).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClusterStats {
    /// Clusters in the grid.
    pub clusters: u32,
    /// Longest list (ranged live lights a fragment may loop over).
    pub live_max: u32,
    /// Light indices over all lists.
    pub entries: u32,
    /// Clusters whose list is not empty.
    pub occupied: u32,
    /// Whether the frame's fragments use these lists (under
    /// `LightCulling::Auto`, only when they cut enough).
    pub used: bool,
}

impl ClusterStats {
    /// The numbers of a cluster buffer made by [`build`].
    pub(crate) fn of(buf: &[u32]) -> Self {
        let head = std::mem::size_of::<ClusterHeader>() / 4;
        let h: ClusterHeader = bytemuck::cast_slice(&buf[..head])[0];
        let n = (h.grid[0] * h.grid[1] * h.grid[2]) as usize;
        let cells = &buf[head..head + CELL_WORDS * n];
        let mut s = Self {
            clusters: n as u32,
            ..Self::default()
        };
        for c in cells.chunks(CELL_WORDS) {
            s.live_max = s.live_max.max(c[1]);
            s.entries += c[1];
            s.occupied += u32::from(c[1] > 0);
        }
        s
    }
}

/// Squared distance from `p` to the box `[lo, hi]`.
fn box_distance_squared(p: DVec3, lo: DVec3, hi: DVec3) -> f64 {
    let d = (lo - p).max(DVec3::ZERO).max(p - hi);
    d.length_squared()
}

/// Words per cluster cell: offset and count of its list.
pub(crate) const CELL_WORDS: usize = 2;

/// The cluster buffer of a view: the header's bytes, then per cluster the
/// offset and count of its list in the index lists, then the lists
/// (indices into the light block). `lights` is the whole uploaded block;
/// `live` the ranged live lights to cull.
pub(crate) fn build(view: &View, lights: &[GpuLight], live: std::ops::Range<usize>) -> Vec<u32> {
    let grid = Grid::of(view);
    let n = grid.clusters();
    let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n];
    let view_from_relative = view.view_from_relative;
    for i in live {
        let Some(light) = lights.get(i) else { break };
        let c = view_from_relative * DVec4::from((DVec3::from(light.position.map(f64::from)), 1.0));
        let c = c.truncate();
        let r = light.range as f64 * (1.0 + DEPTH_PAD) + 1e-6;
        let (lo_d, hi_d) = (-c.z - r, -c.z + r);
        if hi_d < grid.near || lo_d > grid.far {
            continue;
        }
        for k in grid.slice_of(lo_d)..=grid.slice_of(hi_d) {
            let (s0, s1) = grid.slice_depths(k);
            let (d0, d1) = (s0.max(lo_d), s1.min(hi_d));
            if d0 > d1 {
                continue;
            }
            // Project the sphere's box within this slice to find the tiles
            // to test (perspective needs d > 0: the near plane is > 0).
            let near_d = if grid.orthographic {
                d0
            } else {
                d0.max(grid.near * 0.5)
            };
            let lo = DVec3::new(c.x - r, c.y - r, -d1);
            let hi = DVec3::new(c.x + r, c.y + r, -d0);
            let Some((tx0, tx1, ty0, ty1)) = grid.tile_range(lo, hi, near_d, d1.max(near_d)) else {
                continue;
            };
            for ty in ty0..=ty1 {
                for tx in tx0..=tx1 {
                    let (blo, bhi) = grid.tile_box(tx, ty, s0, s1);
                    if box_distance_squared(c, blo, bhi) <= r * r {
                        let cell = ((k * grid.tiles.1 + ty) * grid.tiles.0 + tx) as usize;
                        lists[cell].push(i as u32);
                    }
                }
            }
        }
    }
    let header = grid.header();
    let head_words = std::mem::size_of::<ClusterHeader>() / 4;
    let total: usize = lists.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(head_words + CELL_WORDS * n + total);
    out.extend_from_slice(bytemuck::cast_slice(&[header]));
    // Offsets count from the start of the array after the header.
    let mut offset = (CELL_WORDS * n) as u32;
    for l in &lists {
        out.push(offset);
        out.push(l.len() as u32);
        offset += l.len() as u32;
    }
    for l in &lists {
        out.extend_from_slice(l);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy_ecs::entity::Entity;
    use phong_core::components::{Camera, GlobalTransform, Transform};

    fn view(camera: Camera, eye: DVec3, target: DVec3, size: (u32, u32)) -> View {
        let t = Transform::from_translation(eye).looking_at(target, DVec3::Y);
        View::new(
            Entity::PLACEHOLDER,
            camera,
            &GlobalTransform(t.to_affine()),
            size.0,
            size.1,
        )
    }

    fn light(relative: DVec3, range: f32) -> GpuLight {
        GpuLight {
            position: relative.as_vec3().to_array(),
            range,
            range_mode: phong_core::gather::range_mode::HARD,
            ..Zeroable::zeroed()
        }
    }

    /// Decodes the cluster of pixel (x, y) at view depth d as the shader
    /// does, and returns its list.
    fn lights_at(buf: &[u32], x: f64, y: f64, d: f64) -> Vec<u32> {
        let h: ClusterHeader = bytemuck::cast_slice(&buf[..8])[0];
        let [tx_n, ty_n, slices, tile] = h.grid;
        let tx = ((x as u32) / tile).min(tx_n - 1);
        let ty = ((y as u32) / tile).min(ty_n - 1);
        let (a, b, ortho) = (h.depth[0] as f64, h.depth[1] as f64, h.depth[2] > 0.5);
        let s = if ortho {
            (d - a) * b
        } else {
            (d.max(a) / a).ln() * b
        };
        let k = (s.max(0.0) as u32).min(slices - 1);
        let cell = CELL_WORDS * ((k * ty_n + ty) * tx_n + tx) as usize;
        let data = &buf[8..];
        let (off, count) = (data[cell] as usize, data[cell + 1] as usize);
        data[off..off + count].to_vec()
    }

    /// Every visible point within a light's range finds the light in its
    /// cluster: points sampled over the screen and over depth (pixel
    /// centres and tile edges, slice boundaries), lights placed at tile and
    /// slice boundaries and one touching the frustum only at a corner.
    fn check(v: &View) {
        let size = v.size;
        let mut lights = vec![light(DVec3::ZERO, 1.0)];
        // Random spheres, some near slice boundaries and tile edges.
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let relative_from_view = v.view_from_relative.inverse();
        let at_view = |p: DVec3| (relative_from_view * DVec4::from((p, 1.0))).truncate();
        let grid = Grid::of(v);
        for _ in 0..60 {
            let d = grid.near + (grid.far.min(40.0) - grid.near) * rnd();
            let ndc = (rnd() * 2.4 - 1.2, rnd() * 2.4 - 1.2);
            let p = DVec3::new(
                grid.view_xy(ndc.0, d, grid.scale.0),
                grid.view_xy(ndc.1, d, grid.scale.1),
                -d,
            );
            lights.push(light(at_view(p), (0.05 + rnd() * 2.0) as f32));
        }
        // A sphere touching the frustum only at its top-right corner, at
        // depth 5: centre just outside both side planes.
        let d = 5.0;
        let corner = DVec3::new(
            grid.view_xy(1.0, d, grid.scale.0),
            grid.view_xy(1.0, d, grid.scale.1),
            -d,
        );
        lights.push(light(at_view(corner + DVec3::new(0.3, 0.3, 0.0)), 0.45));
        let buf = build(v, &lights, 0..lights.len());
        let mut checked = 0;
        for py in (0..size.1).step_by(3) {
            for px in (0..size.0).step_by(3) {
                for step in 0..64 {
                    let d = grid.near + (grid.far.min(45.0) - grid.near) * (step as f64 / 63.0);
                    let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
                    let (nx, ny) = grid.ndc(0, 0);
                    let ndc = (nx + 2.0 * x / size.0 as f64, ny - 2.0 * y / size.1 as f64);
                    let p = DVec3::new(
                        grid.view_xy(ndc.0, d, grid.scale.0),
                        grid.view_xy(ndc.1, d, grid.scale.1),
                        -d,
                    );
                    let rel = at_view(p);
                    let listed = lights_at(&buf, x, y, d);
                    for (i, l) in lights.iter().enumerate() {
                        let lp = DVec3::from(l.position.map(f64::from));
                        if (rel - lp).length() <= l.range as f64 {
                            checked += 1;
                            assert!(
                                listed.contains(&(i as u32)),
                                "light {i} reaches pixel ({px}, {py}) at depth {d} but its cluster does not list it"
                            );
                        }
                    }
                }
            }
        }
        assert!(checked > 1000, "too few reaching samples ({checked})");
        // The corner light is listed somewhere (it reaches the frustum).
        let last = lights.len() as u32 - 1;
        assert!(
            buf[8..]
                .iter()
                .skip(2 * grid.clusters())
                .any(|&i| i == last)
        );
    }

    #[test]
    fn culling_never_drops_a_light_that_reaches_a_point_perspective() {
        let v = view(
            Camera::perspective(60f64.to_radians(), 0.1, 50.0),
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::new(0.0, 0.0, -5.0),
            (100, 70),
        );
        check(&v);
    }

    #[test]
    fn culling_never_drops_a_light_that_reaches_a_point_orthographic() {
        let camera = Camera {
            projection: Projection::Orthographic {
                height: 6.0,
                near: 0.1,
                far: 50.0,
            },
            active: true,
        };
        let v = view(
            camera,
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::new(0.0, 0.0, -0.01),
            (90, 64),
        );
        check(&v);
    }

    #[test]
    fn a_small_light_is_listed_in_few_clusters() {
        let v = view(
            Camera::perspective(60f64.to_radians(), 0.1, 50.0),
            DVec3::ZERO,
            DVec3::new(0.0, 0.0, -1.0),
            (320, 240),
        );
        let grid = Grid::of(&v);
        let buf = build(&v, &[light(DVec3::new(0.0, 0.0, -4.0), 0.2)], 0..1);
        let listed = buf[8 + CELL_WORDS * grid.clusters()..].len();
        assert!(
            (1..=12).contains(&listed),
            "a 20 cm light listed in {listed} clusters"
        );
    }
}
