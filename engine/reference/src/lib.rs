//! CPU reference renderer (f64): the accuracy oracle that GPU frames are
//! compared against.
//!
//! Where the data comes from: the ECS [`World`]: the active camera (through
//! [`View::from_world`]), every entity with [`Mesh`], [`PhongMaterial`] and
//! [`GlobalTransform`], every enabled [`Light`] with a [`GlobalTransform`],
//! and the [`SceneSettings`] resource. Transforms are read as they are (the
//! caller runs propagation first). Where it goes: a [`ReferenceImage`] of
//! final linear colours, a coverage map and a discontinuity mask, used by the
//! image tests (and written to PNG for debugging with
//! [`ReferenceImage::to_srgb8`] and [`ReferenceImage::mask_rgba8`]).
//!
//! The renderer follows the lighting model of `docs/lighting-model.md`
//! directly, in f64 throughout; it shares no code with the shaders. It
//! rasterises with the same conventions as the GPU pass: homogeneous near/far
//! clipping with reversed depth, pixel centres at `(i + 0.5, j + 0.5)`, a
//! top-left-style tie rule on shared edges, depth test "greater" (ties keep
//! the first fragment drawn), perspective-correct interpolation, back-face
//! culling by NDC winding (flipped for mirrored transforms), opaque and
//! alpha-masked objects in entity order, then blended objects sorted back to
//! front.
//!
//! ## Shading methods
//! Each object is shaded with [`effective_shading`] of the [`RenderSettings`]
//! resource and its [`Shading`] component ([`render_reference_with`] can
//! force one method for all). Phong evaluates the model per fragment.
//! Gouraud evaluates the light-only sums `D = sum_m D_m` and `S = sum_m S_m`
//! at each vertex (vertex normal, the material's shininess n, both sides for
//! two-sided materials) and interpolates them perspective-correctly; flat
//! evaluates them once per triangle at its first vertex (index order, the
//! WebGPU provoking vertex) with the face normal. Both then combine them per
//! fragment with the maps: `emission*tex_e + c_a'*A + c_d'*D + c_s'*S`.
//!
//! ## The discontinuity mask
//! A GPU rasteriser snaps vertices to a sub-pixel grid, so a pixel centre that
//! lies within a fraction of a pixel of a place where the shaded function is
//! discontinuous may land on either side. [`ReferenceImage::mask`] marks the
//! pixels that comparisons must skip:
//! - both pixels of every 8-neighbour pair whose fragment stacks differ: a
//!   different number of fragments (geometry vs background, blended
//!   coverage), a different object or facing, two triangles of one object
//!   that share no vertex (self-occlusion, interpenetration), or a different
//!   discrete lighting state (inside/outside an exponent spot cone, inside or
//!   beyond a hard range, either side of the specular gate `N.L > 1e-4`)
//!   where that state changes the colour by more than [`JUMP_EPS`] (Phong
//!   only: Gouraud and flat lighting has no per-pixel states);
//! - every pixel within [`EDGE_RADIUS`] pixels of a drawn triangle edge that
//!   is not shared (by vertex indices, with the same facing) with exactly one
//!   other drawn triangle of the same object: creases, UV seams, silhouettes
//!   and mesh borders, where attributes need not be continuous; for
//!   flat-shaded objects, every drawn triangle edge;
//! - pixels where an alpha-masked fragment lies within [`ALPHA_EPS`] of its
//!   cutoff and is not hidden by nearer geometry, and pixels where the
//!   interpolated normal is almost zero (its direction is ill-conditioned;
//!   Phong only).

#![deny(missing_docs)]

use std::collections::HashMap;
use std::sync::Arc;

use bevy_ecs::prelude::*;

use glam::{DMat3, DVec2, DVec3, DVec4};
use phong_core::lightmap::LayerWeights;
use rayon::prelude::*;

use phong_core::components::{
    AlphaMode, FilterMode, GlobalTransform, Light, Mesh, MeshData, PhongMaterial, RenderSettings,
    SamplerSettings, SceneSettings, Shading, ShadingMethod, TextureData, TextureRef, ToneMapping,
    WrapMode, effective_shading,
};
pub use phong_core::light_model::{ATTENUATION_FLOOR, SPEC_GATE};
use phong_core::light_model::{ModelLight, Reach, max_channel, v3};
use phong_core::mesh::MeshError;
use phong_core::texture::{linear_to_srgb8, mip_chain, srgb_to_linear};
use phong_core::transform::normal_from_local;
use phong_core::view::View;

/// A discrete lighting state (cone, hard range, specular gate) enters the
/// mask only where flipping it changes a channel of the exposed colour by more
/// than this.
pub const JUMP_EPS: f64 = 1.0 / 2048.0;
/// Alpha-masked fragments this close to their cutoff are masked (GPU texture
/// filtering is not exact).
pub const ALPHA_EPS: f64 = 2.0 / 255.0;
/// Pixels whose centre is within this many pixels of a discontinuity edge are
/// masked (more than the sqrt(2) reach of an 8-neighbour pair).
pub const EDGE_RADIUS: f64 = 1.5;
/// Interpolated normals shorter than this are ill-conditioned: masked.
const SHORT_NORMAL: f64 = 1e-3;
/// Rows per parallel band.
const BAND: usize = 4;
/// "No object / triangle".
const NONE: u32 = u32::MAX;

/// The result of [`render_reference`].
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Final linear RGB per pixel, row-major top to bottom: exposure applied,
    /// tone mapped, clamped to `[0, 1]`. Background pixels hold
    /// `SceneSettings.background` (clamped, no exposure).
    pub color: Vec<[f64; 3]>,
    /// true where comparisons must skip the pixel (within 1 pixel of a
    /// discontinuity of the shaded function; see the module docs).
    pub mask: Vec<bool>,
    /// true where some geometry was drawn (not background).
    pub covered: Vec<bool>,
}

impl ReferenceImage {
    /// The colours as RGBA8 (sRGB-encoded through
    /// [`phong_core::texture::linear_to_srgb8`], alpha 255), row-major.
    pub fn to_srgb8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.color.len() * 4);
        for c in &self.color {
            out.extend_from_slice(&[
                linear_to_srgb8(c[0]),
                linear_to_srgb8(c[1]),
                linear_to_srgb8(c[2]),
                255,
            ]);
        }
        out
    }

    /// The mask as RGBA8: white where masked, black elsewhere (for debugging
    /// PNGs).
    pub fn mask_rgba8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.mask.len() * 4);
        for &m in &self.mask {
            let v = if m { 255 } else { 0 };
            out.extend_from_slice(&[v, v, v, 255]);
        }
        out
    }

    /// The fraction of all pixels that are masked.
    pub fn masked_fraction(&self) -> f64 {
        if self.mask.is_empty() {
            return 0.0;
        }
        self.mask.iter().filter(|&&m| m).count() as f64 / self.mask.len() as f64
    }

    /// The colour of pixel `(x, y)` (x right, y down).
    pub fn pixel(&self, x: u32, y: u32) -> [f64; 3] {
        self.color[(y * self.width + x) as usize]
    }
}

/// Why a reference frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// No active camera with a `GlobalTransform`.
    #[error("no active camera with a GlobalTransform in the world")]
    NoCamera,
    /// A drawn entity's mesh failed validation.
    #[error("mesh of entity {entity}: {source}")]
    Mesh {
        /// The entity, as text.
        entity: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}

// ---------------------------------------------------------------------------
// Textures

/// One mip level decoded to linear f64 RGBA.
struct Level {
    w: usize,
    h: usize,
    texels: Vec<DVec4>,
}

/// A mip chain decoded to linear values.
struct Mips {
    levels: Vec<Level>,
}

impl Mips {
    fn new(data: &TextureData, srgb: bool) -> Self {
        let lut: Vec<f64> = (0..256)
            .map(|i| {
                let c = i as f64 / 255.0;
                if srgb { srgb_to_linear(c) } else { c }
            })
            .collect();
        let levels = mip_chain(data, srgb)
            .into_iter()
            .map(|l| Level {
                w: l.width as usize,
                h: l.height as usize,
                texels: l
                    .rgba8
                    .chunks_exact(4)
                    .map(|c| {
                        DVec4::new(
                            lut[c[0] as usize],
                            lut[c[1] as usize],
                            lut[c[2] as usize],
                            c[3] as f64 / 255.0,
                        )
                    })
                    .collect(),
            })
            .collect();
        Mips { levels }
    }

    /// One filtered sample of one level, texel centres at `(i + 0.5) / w`:
    /// `Linear` is bilinear between the four texels around the point,
    /// `Nearest` the texel containing it (`floor(u * w)`); texel indices
    /// outside the level are wrapped per axis.
    fn filtered(
        &self,
        level: usize,
        uv: DVec2,
        filter: FilterMode,
        wrap_u: WrapMode,
        wrap_v: WrapMode,
    ) -> DVec4 {
        let l = &self.levels[level];
        let t = |i: usize, j: usize| l.texels[j * l.w + i];
        match filter {
            FilterMode::Nearest => {
                let i = wrap_index((uv.x * l.w as f64).floor(), l.w, wrap_u);
                let j = wrap_index((uv.y * l.h as f64).floor(), l.h, wrap_v);
                t(i, j)
            }
            FilterMode::Linear => {
                let x = uv.x * l.w as f64 - 0.5;
                let y = uv.y * l.h as f64 - 0.5;
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                let (i0, i1) = (
                    wrap_index(x0, l.w, wrap_u),
                    wrap_index(x0 + 1.0, l.w, wrap_u),
                );
                let (j0, j1) = (
                    wrap_index(y0, l.h, wrap_v),
                    wrap_index(y0 + 1.0, l.h, wrap_v),
                );
                let top = t(i0, j0) * (1.0 - fx) + t(i1, j0) * fx;
                let bottom = t(i0, j1) * (1.0 - fx) + t(i1, j1) * fx;
                top * (1.0 - fy) + bottom * fy
            }
        }
    }

    /// Filtered sample with the level of detail `lambda` from the
    /// screen-space UV derivatives (`d(uv)/dx`, `d(uv)/dy`, one pixel
    /// apart). `lambda <= 0` magnifies (level 0, `mag_filter`); otherwise
    /// `min_filter` within a level, and levels chosen by `mipmap_filter`:
    /// `Linear` blends `floor(lambda)` and the next, `Nearest` takes
    /// `floor(lambda + 0.5)`; both clamp to the last level.
    fn sample(&self, uv: DVec2, duv_dx: DVec2, duv_dy: DVec2, s: &SamplerSettings) -> DVec4 {
        let size = DVec2::new(self.levels[0].w as f64, self.levels[0].h as f64);
        let rho = (duv_dx * size).length().max((duv_dy * size).length());
        let lambda = rho.log2();
        let at = |level: usize, filter| self.filtered(level, uv, filter, s.wrap_u, s.wrap_v);
        if lambda.is_nan() || lambda <= 0.0 {
            return at(0, s.mag_filter);
        }
        let f = s.min_filter;
        let last = (self.levels.len() - 1) as f64;
        if s.mipmap_filter == FilterMode::Nearest {
            return at((lambda + 0.5).floor().min(last) as usize, f);
        }
        if lambda >= last {
            return at(self.levels.len() - 1, f);
        }
        let l0 = lambda.floor();
        let t = lambda - l0;
        let a = at(l0 as usize, f);
        if t == 0.0 {
            return a;
        }
        let b = at(l0 as usize + 1, f);
        a * (1.0 - t) + b * t
    }
}

/// Wraps an integer texel coordinate `i` (as f64) into `[0, n)` per the
/// Vulkan/WebGPU address modes: repeat `i mod n`; mirrored repeat
/// `(n - 1) - mirror((i mod 2n) - n)` with `mirror(a) = a >= 0 ? a : -(1 + a)`,
/// i.e. `0..n` forwards then `n..2n` backwards; clamp-to-edge `clamp(i, 0, n - 1)`.
fn wrap_index(i: f64, n: usize, mode: WrapMode) -> usize {
    let nf = n as f64;
    match mode {
        WrapMode::Repeat => {
            let r = i.rem_euclid(nf);
            // rem_euclid of a huge value may round to n.
            if r >= nf { 0 } else { r as usize }
        }
        WrapMode::MirroredRepeat => {
            let r = i.rem_euclid(2.0 * nf);
            let r = if r >= 2.0 * nf { 0.0 } else { r };
            if r < nf {
                r as usize
            } else {
                (2.0 * nf - 1.0 - r) as usize
            }
        }
        WrapMode::ClampToEdge => {
            if i.is_nan() {
                0
            } else {
                i.clamp(0.0, nf - 1.0) as usize
            }
        }
    }
}

/// A texture slot ready to sample.
struct SlotTex {
    mips: Arc<Mips>,
    uv_set: u8,
    /// `(u, v, 1)` -> transformed UV (KHR_texture_transform).
    transform: DMat3,
    sampler: SamplerSettings,
}

/// Decoded mip chains shared by every slot that uses the same data and
/// colour space.
#[derive(Default)]
struct TextureCache(HashMap<(usize, bool), Arc<Mips>>);

impl TextureCache {
    fn slot(&mut self, t: &Option<TextureRef>) -> Option<SlotTex> {
        let t = t.as_ref()?;
        let key = (Arc::as_ptr(&t.data) as usize, t.srgb);
        let mips = self
            .0
            .entry(key)
            .or_insert_with(|| Arc::new(Mips::new(&t.data, t.srgb)))
            .clone();
        let m = t.transform.to_mat3().to_cols_array().map(|x| x as f64);
        Some(SlotTex {
            mips,
            uv_set: t.uv_set,
            transform: DMat3::from_cols_array(&m),
            sampler: t.sampler,
        })
    }
}

// ---------------------------------------------------------------------------
/// Bit sets per pixel layer: for each light, (state, relevant) for the
/// exponent cone, the hard range and the specular gate.
#[derive(Clone, Copy)]
struct BitLayout {
    words: usize,
}

impl BitLayout {
    const SETS: usize = 6;
    fn len(self) -> usize {
        self.words * Self::SETS
    }
    fn set(self, bits: &mut [u64], set: usize, light: usize) {
        bits[set * self.words + light / 64] |= 1u64 << (light % 64);
    }
    /// Whether two layers' discrete states differ where either says the
    /// difference matters.
    fn differ(self, a: &[u64], b: &[u64]) -> bool {
        let w = self.words;
        (0..3).any(|cat| {
            (0..w).any(|k| {
                let s = (2 * cat) * w + k;
                let r = (2 * cat + 1) * w + k;
                (a[s] ^ b[s]) & (a[r] | b[r]) != 0
            })
        })
    }
}

/// The lit surface point.
struct Surface {
    p: DVec3,
    n: DVec3,
    v: DVec3,
    c_a: DVec3,
    c_d: DVec3,
    c_s: DVec3,
    emission: DVec3,
    shininess: f64,
    alpha: f64,
    short_normal: bool,
}

/// `I_tot` of the model at a surface point; records the discrete states in
/// `bits` (when given).
fn shade(
    lights: &[ModelLight],
    ambient: DVec3,
    exposure: f64,
    s: &Surface,
    layout: BitLayout,
    mut bits: Option<&mut [u64]>,
) -> DVec3 {
    let mut total = s.emission + s.c_a * ambient;
    let relevant = |jump: f64| (exposure.abs() * jump) > JUMP_EPS;
    for (m, light) in lights.iter().enumerate() {
        let g = Reach::new(light, s.p, s.n);
        if g.dark() {
            // No light here. Only the states are recorded: wherever a state
            // flips, the pixel on the lit side decides whether it matters.
            if let Some(bits) = bits.as_deref_mut() {
                if g.exp_cone && g.cone_inside {
                    layout.set(bits, 0, m);
                }
                if g.hard && g.in_range {
                    layout.set(bits, 2, m);
                }
            }
            continue;
        }
        let (diff, spec_raw, spec_on) = g.terms(s.n, s.v, s.shininess);
        let spec = if spec_on { spec_raw } else { 0.0 };
        let (base, spot) = (g.base, g.spot);
        let k = base * spot;
        let dcol = s.c_d * light.i_d * diff;
        let scol = s.c_s * light.i_s * spec;
        total += k * (dcol + scol);
        if let Some(bits) = bits.as_deref_mut() {
            if g.exp_cone {
                if g.cone_inside {
                    layout.set(bits, 0, m);
                }
                if relevant(base * g.cone_value * max_channel(dcol + scol)) {
                    layout.set(bits, 1, m);
                }
            }
            if g.hard {
                if g.in_range {
                    layout.set(bits, 2, m);
                }
                if relevant(base * spot * max_channel(dcol + scol)) {
                    layout.set(bits, 3, m);
                }
            }
            if spec_on {
                layout.set(bits, 4, m);
            }
            let jump = k * max_channel(s.c_s * light.i_s) * spec_raw;
            if relevant(jump) {
                layout.set(bits, 5, m);
            }
        }
    }
    total
}

/// The light-only sums `(D, S) = (sum_m D_m, sum_m S_m)` of the model at `p`
/// with unit normal `n`, unit view vector `v` and shininess `n_shininess`
/// (Gouraud and flat shading: per vertex / per triangle).
fn light_sums(lights: &[ModelLight], p: DVec3, n: DVec3, v: DVec3, shininess: f64) -> [DVec3; 2] {
    let (mut dsum, mut ssum) = (DVec3::ZERO, DVec3::ZERO);
    for light in lights {
        let g = Reach::new(light, p, n);
        if g.dark() {
            continue;
        }
        let (diff, spec_raw, spec_on) = g.terms(n, v, shininess);
        let spec = if spec_on { spec_raw } else { 0.0 };
        let k = g.base * g.spot;
        dsum += k * (light.i_d * diff);
        ssum += k * (light.i_s * spec);
    }
    [dsum, ssum]
}

// ---------------------------------------------------------------------------
// Objects and triangles

/// A material in f64 with its texture slots.
struct PMat {
    c_a: DVec3,
    c_d: DVec3,
    c_s: DVec3,
    emission: DVec3,
    shininess: f64,
    alpha: f64,
    mode: AlphaMode,
    diffuse: Option<SlotTex>,
    specular: Option<SlotTex>,
    emissive: Option<SlotTex>,
    /// The ambient map (c_a from it instead of the diffuse map).
    ambient: Option<SlotTex>,
    gloss_from_specular_alpha: bool,
}

impl PMat {
    fn textured(&self) -> bool {
        self.diffuse.is_some()
            || self.specular.is_some()
            || self.emissive.is_some()
            || self.ambient.is_some()
    }
}

/// Per-triangle screen setup.
#[derive(Clone)]
struct Tri {
    idx: [u32; 3],
    /// `u_k(px, py) = rows[k] . (px, py, 1)`: unnormalised perspective-correct
    /// barycentrics at a pixel position.
    rows: [DVec3; 3],
    /// Clip z and w of the three vertices.
    z: DVec3,
    w: DVec3,
    /// World face normal (flipped on a back face), or zero if degenerate.
    face: DVec3,
    back: bool,
    /// The clipped polygon in pixel coordinates.
    poly: [DVec2; 5],
    npoly: usize,
    /// Inclusive pixel bounding box.
    x0: i64,
    x1: i64,
    y0: i64,
    y1: i64,
}

impl Tri {
    fn bary(&self, px: f64, py: f64) -> DVec3 {
        let q = DVec3::new(px, py, 1.0);
        let u = DVec3::new(
            self.rows[0].dot(q),
            self.rows[1].dot(q),
            self.rows[2].dot(q),
        );
        let s = u.x + u.y + u.z;
        if s != 0.0 {
            u / s
        } else {
            DVec3::splat(1.0 / 3.0)
        }
    }

    fn depth(&self, b: DVec3) -> f64 {
        b.dot(self.z) / b.dot(self.w)
    }

    /// Whether the pixel centre is inside the clipped polygon (tie rule on
    /// edges so that a shared edge belongs to exactly one triangle).
    fn covers(&self, p: DVec2) -> bool {
        let a = self.poly[0];
        for k in 1..self.npoly - 1 {
            let (b, c) = (self.poly[k], self.poly[k + 1]);
            let area = edge(a, b, c);
            if area == 0.0 {
                continue;
            }
            let sigma = area.signum();
            if inside_edge(a, b, p, sigma)
                && inside_edge(b, c, p, sigma)
                && inside_edge(c, a, p, sigma)
            {
                return true;
            }
        }
        false
    }
}

fn edge(a: DVec2, b: DVec2, p: DVec2) -> f64 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

/// Edge test with the endpoints in a canonical order, so that the two
/// triangles sharing an edge compute exactly opposite values; a point on the
/// edge belongs to the triangle lying on the positive side of the canonical
/// edge function (a half-plane of edge directions: a top-left-style rule).
fn inside_edge(a: DVec2, b: DVec2, p: DVec2, sigma: f64) -> bool {
    let (c0, c1, flip) = if (a.x, a.y) < (b.x, b.y) {
        (a, b, 1.0)
    } else {
        (b, a, -1.0)
    };
    let e = edge(c0, c1, p) * flip * sigma;
    e > 0.0 || (e == 0.0 && flip * sigma > 0.0)
}

/// A clip-space vertex carrying nothing else (attributes come from the
/// original triangle's barycentrics).
fn lerp4(a: DVec4, b: DVec4, da: f64, db: f64) -> DVec4 {
    // Canonical order so that a shared edge is cut at exactly the same point.
    let (a, b, da, db) = if a.to_array() <= b.to_array() {
        (a, b, da, db)
    } else {
        (b, a, db, da)
    };
    let t = da / (da - db);
    a + (b - a) * t
}

/// Clips a convex polygon against `dist(v) >= 0`.
fn clip_plane(poly: &[DVec4], dist: impl Fn(DVec4) -> f64, out: &mut Vec<DVec4>) {
    out.clear();
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let (da, db) = (dist(a), dist(b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out.push(lerp4(a, b, da, db));
        }
    }
}

/// Near (`z <= w`) and far (`z >= 0`) clipping of a triangle.
fn clip_near_far(tri: [DVec4; 3]) -> Vec<DVec4> {
    let near = |v: DVec4| v.w - v.z;
    let far = |v: DVec4| v.z;
    if tri.iter().all(|&v| near(v) >= 0.0 && far(v) >= 0.0) {
        return tri.to_vec();
    }
    let mut a = Vec::with_capacity(5);
    let mut b = Vec::with_capacity(5);
    clip_plane(&tri, near, &mut a);
    clip_plane(&a, far, &mut b);
    b
}

/// Maps a clip-space position to pixel coordinates.
struct Screen {
    w: f64,
    h: f64,
}

impl Screen {
    fn to_pixel(&self, c: DVec4) -> DVec2 {
        let x = c.x / c.w;
        let y = c.y / c.w;
        DVec2::new((x * 0.5 + 0.5) * self.w, (0.5 - y * 0.5) * self.h)
    }

    /// `(x_ndc, y_ndc, 1)` from `(px, py, 1)`.
    fn ndc_from_pixel(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(2.0 / self.w, 0.0, 0.0),
            DVec3::new(0.0, -2.0 / self.h, 0.0),
            DVec3::new(-1.0, 1.0, 1.0),
        )
    }
}

/// Light-only sums `[D, S]` per vertex or triangle (Gouraud, flat).
type Sums = [DVec3; 2];

/// How an object's lighting is evaluated.
enum Lighting {
    /// Per fragment.
    Phong,
    /// Per vertex, `[front, back]` sums (back only for two-sided materials),
    /// interpolated.
    Gouraud(Vec<[Sums; 2]>),
    /// Per drawn triangle, at its first vertex with the face normal (facing
    /// already applied), constant over the triangle.
    Flat(Vec<Sums>),
}

/// An entity ready to rasterise.
struct Obj {
    entity: Entity,
    mesh: Arc<MeshData>,
    mat: PMat,
    /// The effective shading method.
    method: ShadingMethod,
    /// Filled by [`Ctx::light_object`] once the lights are known.
    lighting: Lighting,
    two_sided: bool,
    pos: Vec<DVec3>,
    nrm: Vec<DVec3>,
    /// Drawn triangles (`None`: culled, degenerate or clipped away).
    tris: Vec<Option<Tri>>,
    /// View depth of the bounding sphere's centre (blend sorting).
    sort_depth: f64,
}

impl Obj {
    #[allow(clippy::too_many_arguments)]
    fn prepare(
        entity: Entity,
        mesh: Arc<MeshData>,
        method: ShadingMethod,
        material: &PhongMaterial,
        global: &GlobalTransform,
        view: &View,
        textures: &mut TextureCache,
        screen: &Screen,
    ) -> Obj {
        let affine = global.0;
        let normal_matrix = normal_from_local(&affine);
        let mirrored = affine.matrix3.determinant() < 0.0;
        let cam = view.camera_position;
        let pos: Vec<DVec3> = mesh
            .positions
            .iter()
            .map(|p| affine.transform_point3(DVec3::from(p.map(f64::from))) - cam)
            .collect();
        let nrm: Vec<DVec3> = mesh
            .normals
            .iter()
            .map(|n| (normal_matrix * DVec3::from(n.map(f64::from))).normalize_or_zero())
            .collect();
        let clip: Vec<DVec4> = pos
            .iter()
            .map(|p| view.clip_from_relative * p.extend(1.0))
            .collect();
        let ndc_from_pixel = screen.ndc_from_pixel();
        let tris = mesh
            .indices
            .chunks_exact(3)
            .map(|t| {
                let idx = [t[0], t[1], t[2]];
                let c = idx.map(|i| clip[i as usize]);
                let poly4 = clip_near_far(c);
                if poly4.len() < 3 {
                    return None;
                }
                let mut poly = [DVec2::ZERO; 5];
                let npoly = poly4.len().min(5);
                for (k, v) in poly4.iter().take(5).enumerate() {
                    poly[k] = screen.to_pixel(*v);
                }
                let mut area = 0.0;
                for k in 0..npoly {
                    let (a, b) = (poly[k], poly[(k + 1) % npoly]);
                    area += a.x * b.y - b.x * a.y;
                }
                if area == 0.0 || !area.is_finite() {
                    return None;
                }
                // Pixel y points down: counter-clockwise in NDC is a negative
                // pixel-space area.
                let ccw = area < 0.0;
                let front = ccw != mirrored;
                if !front && !material.two_sided {
                    return None;
                }
                let m = DMat3::from_cols(
                    DVec3::new(c[0].x, c[0].y, c[0].w),
                    DVec3::new(c[1].x, c[1].y, c[1].w),
                    DVec3::new(c[2].x, c[2].y, c[2].w),
                );
                if m.determinant() == 0.0 {
                    return None;
                }
                let a = m.inverse() * ndc_from_pixel;
                let rows = [a.row(0), a.row(1), a.row(2)];
                let lp = idx.map(|i| DVec3::from(mesh.positions[i as usize].map(f64::from)));
                let face_local = (lp[1] - lp[0]).cross(lp[2] - lp[0]).normalize_or_zero();
                let mut face = (normal_matrix * face_local).normalize_or_zero();
                if !front {
                    face = -face;
                }
                let (mut lo, mut hi) =
                    (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
                for p in &poly[..npoly] {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
                let clampi = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi) as i64;
                Some(Tri {
                    idx,
                    rows,
                    z: DVec3::new(c[0].z, c[1].z, c[2].z),
                    w: DVec3::new(c[0].w, c[1].w, c[2].w),
                    face,
                    back: !front,
                    poly,
                    npoly,
                    x0: clampi((lo.x - 0.5).ceil(), 0.0, screen.w),
                    x1: clampi((hi.x - 0.5).floor(), -1.0, screen.w - 1.0),
                    y0: clampi((lo.y - 0.5).ceil(), 0.0, screen.h),
                    y1: clampi((hi.y - 0.5).floor(), -1.0, screen.h - 1.0),
                })
            })
            .collect();
        let (centre, _) = mesh.bounding_sphere();
        let centre = affine.transform_point3(DVec3::from(centre.map(f64::from))) - cam;
        let mat = PMat {
            c_a: v3(material.ambient),
            c_d: v3(material.diffuse),
            c_s: v3(material.specular),
            emission: v3(material.emission),
            shininess: material.shininess as f64,
            alpha: material.alpha as f64,
            mode: material.alpha_mode,
            diffuse: textures.slot(&material.diffuse_map),
            specular: textures.slot(&material.specular_map),
            emissive: textures.slot(&material.emission_map),
            ambient: textures.slot(&material.ambient_map),
            gloss_from_specular_alpha: material.gloss_from_specular_alpha,
        };
        Obj {
            entity,
            mesh,
            mat,
            method,
            lighting: Lighting::Phong,
            two_sided: material.two_sided,
            pos,
            nrm,
            tris,
            sort_depth: centre.dot(view.forward),
        }
    }

    fn uv(&self, set: u8, idx: [u32; 3], b: DVec3) -> DVec2 {
        let uvs = match (&self.mesh.uv1, set) {
            (Some(uv1), 1) => uv1,
            _ => &self.mesh.uv0,
        };
        let t = idx.map(|i| DVec2::from(uvs[i as usize].map(f64::from)));
        t[0] * b.x + t[1] * b.y + t[2] * b.z
    }

    fn sample(&self, slot: &Option<SlotTex>, t: &Tri, bs: &[DVec3; 3]) -> DVec4 {
        let Some(slot) = slot else {
            return DVec4::ONE;
        };
        let uv = bs.map(|b| {
            let uv = self.uv(slot.uv_set, t.idx, b);
            (slot.transform * uv.extend(1.0)).truncate()
        });
        slot.mips
            .sample(uv[0], uv[1] - uv[0], uv[2] - uv[0], &slot.sampler)
    }

    /// The surface at pixel position `(px, py)` of triangle `t`. With
    /// `alpha_only`, only `alpha` is meaningful.
    fn surface(
        &self,
        t: &Tri,
        px: f64,
        py: f64,
        ortho_v: Option<DVec3>,
        alpha_only: bool,
    ) -> Surface {
        let b = t.bary(px, py);
        let bs = if self.mat.textured() {
            [b, t.bary(px + 1.0, py), t.bary(px, py + 1.0)]
        } else {
            [b; 3]
        };
        let vcol = match &self.mesh.colors {
            Some(c) => {
                let v = t.idx.map(|i| DVec4::from(c[i as usize].map(f64::from)));
                v[0] * b.x + v[1] * b.y + v[2] * b.z
            }
            None => DVec4::ONE,
        };
        let tex_d = self.sample(&self.mat.diffuse, t, &bs) * vcol;
        let alpha = self.mat.alpha * tex_d.w;
        let m = &self.mat;
        if alpha_only {
            return Surface {
                p: DVec3::ZERO,
                n: DVec3::ZERO,
                v: DVec3::ZERO,
                c_a: DVec3::ZERO,
                c_d: DVec3::ZERO,
                c_s: DVec3::ZERO,
                emission: DVec3::ZERO,
                shininess: 0.0,
                alpha,
                short_normal: false,
            };
        }
        let tex_s = self.sample(&m.specular, t, &bs);
        let tex_e = self.sample(&m.emissive, t, &bs);
        let tex_a = match &m.ambient {
            Some(_) => self.sample(&m.ambient, t, &bs).truncate() * vcol.truncate(),
            None => tex_d.truncate(),
        };
        let [i0, i1, i2] = t.idx.map(|i| i as usize);
        let p = self.pos[i0] * b.x + self.pos[i1] * b.y + self.pos[i2] * b.z;
        let v = match ortho_v {
            Some(v) => v,
            None => (-p).normalize_or_zero(),
        };
        let mut n = self.nrm[i0] * b.x + self.nrm[i1] * b.y + self.nrm[i2] * b.z;
        if t.back {
            n = -n;
        }
        let len = n.length();
        // Exactly zero (a vertex without a normal) is the consistent face
        // normal fallback; merely short is ill-conditioned.
        let short_normal = len > 0.0 && len < SHORT_NORMAL;
        let n = if len > 0.0 && len.is_finite() {
            n / len
        } else if t.face != DVec3::ZERO {
            t.face
        } else {
            v
        };
        Surface {
            p,
            n,
            v,
            c_a: m.c_a * tex_a,
            c_d: m.c_d * tex_d.truncate(),
            c_s: m.c_s * tex_s.truncate(),
            emission: m.emission * tex_e.truncate(),
            shininess: if m.gloss_from_specular_alpha {
                m.shininess * tex_s.w
            } else {
                m.shininess
            },
            alpha,
            short_normal,
        }
    }
}

/// Whether two triangles share at least one vertex index.
fn share_vertex(a: [u32; 3], b: [u32; 3]) -> bool {
    a.iter().any(|i| b.contains(i))
}

// ---------------------------------------------------------------------------
// Frame

/// One fragment in a pixel's stack (opaque first, then blended ones in draw
/// order), for the discontinuity mask.
#[derive(Clone, Debug)]
struct Layer {
    obj: u32,
    tri: u32,
    back: bool,
    bits: Vec<u64>,
}

/// Visits the pixels of one band (`rows`, image rows `y_base..=y_end`,
/// `w` wide) whose centres triangle `t` covers and whose depth test
/// ("greater", ties keep the first) it passes, with `(px, py, z, pixel)`.
fn raster(
    t: &Tri,
    rows: &mut [Px],
    w: usize,
    y_base: i64,
    y_end: i64,
    mut visit: impl FnMut(f64, f64, f64, &mut Px),
) {
    for y in t.y0.max(y_base)..=t.y1.min(y_end) {
        let pyf = y as f64 + 0.5;
        let row = &mut rows[((y - y_base) as usize) * w..][..w];
        for x in t.x0..=t.x1 {
            let pxf = x as f64 + 0.5;
            if !t.covers(DVec2::new(pxf, pyf)) {
                continue;
            }
            let z = t.depth(t.bary(pxf, pyf));
            let p = &mut row[x as usize];
            if z.is_nan() || z <= p.depth {
                continue;
            }
            visit(pxf, pyf, z, p);
        }
    }
}

#[derive(Clone)]
struct Px {
    depth: f64,
    obj: u32,
    tri: u32,
    /// Largest depth of an alpha-masked fragment near its cutoff.
    cut_depth: f64,
    color: DVec3,
    layers: Vec<Layer>,
    marked: bool,
}

/// Everything shading needs.
struct Ctx {
    lights: Vec<ModelLight>,
    ambient: DVec3,
    exposure: f64,
    tone: ToneMapping,
    ortho_v: Option<DVec3>,
    /// The camera's forward direction (camera-relative space).
    forward: DVec3,
    layout: BitLayout,
}

impl Ctx {
    fn output(&self, i_tot: DVec3) -> DVec3 {
        let c = i_tot * self.exposure;
        let c = match self.tone {
            ToneMapping::None => c,
            ToneMapping::Reinhard => {
                let c = c.max(DVec3::ZERO);
                c / (DVec3::ONE + c)
            }
        };
        c.clamp(DVec3::ZERO, DVec3::ONE)
    }

    /// The view vector of Gouraud and flat shading at camera-relative `p`:
    /// `-forward` for orthographic views and at the eye.
    fn vertex_view(&self, p: DVec3) -> DVec3 {
        match self.ortho_v {
            Some(v) => v,
            None => (-p).try_normalize().unwrap_or(-self.forward),
        }
    }

    /// The per-vertex (Gouraud) or per-triangle (flat) light-only sums of an
    /// object, with the material's shininess n.
    fn light_object(&self, o: &Obj) -> Lighting {
        let n = o.mat.shininess;
        match o.method {
            ShadingMethod::Phong => Lighting::Phong,
            ShadingMethod::Gouraud => Lighting::Gouraud(
                (0..o.pos.len())
                    .into_par_iter()
                    .map(|i| {
                        let p = o.pos[i];
                        let v = self.vertex_view(p);
                        let nv = if o.nrm[i] == DVec3::ZERO { v } else { o.nrm[i] };
                        let front = light_sums(&self.lights, p, nv, v, n);
                        let back = if o.two_sided {
                            light_sums(&self.lights, p, -nv, v, n)
                        } else {
                            [DVec3::ZERO; 2]
                        };
                        [front, back]
                    })
                    .collect(),
            ),
            ShadingMethod::Flat => Lighting::Flat(
                o.tris
                    .par_iter()
                    .map(|t| {
                        let Some(t) = t else {
                            return [DVec3::ZERO; 2];
                        };
                        // The provoking vertex: the first in index order.
                        let p = o.pos[t.idx[0] as usize];
                        let v = self.vertex_view(p);
                        let nf = if t.face == DVec3::ZERO { v } else { t.face };
                        light_sums(&self.lights, p, nf, v, n)
                    })
                    .collect(),
            ),
        }
    }

    /// Shades a fragment: the output colour, its alpha, its layer, and
    /// whether its normal is ill-conditioned.
    fn fragment(
        &self,
        o: &Obj,
        oi: u32,
        ti: u32,
        t: &Tri,
        px: f64,
        py: f64,
    ) -> (DVec3, f64, Layer, bool) {
        let s = o.surface(t, px, py, self.ortho_v, false);
        let mut bits = vec![0u64; self.layout.len()];
        let sums = match &o.lighting {
            Lighting::Phong => None,
            Lighting::Gouraud(per_vertex) => {
                let b = t.bary(px, py);
                let side = t.back as usize;
                let [a0, a1, a2] = t.idx.map(|i| per_vertex[i as usize][side]);
                Some([0, 1].map(|k| a0[k] * b.x + a1[k] * b.y + a2[k] * b.z))
            }
            Lighting::Flat(per_tri) => Some(per_tri[ti as usize]),
        };
        if let Some([dsum, ssum]) = sums {
            // Lighting per vertex / triangle: no per-pixel lighting states,
            // and the interpolated normal is not used.
            let i_tot = s.emission + s.c_a * self.ambient + s.c_d * dsum + s.c_s * ssum;
            let layer = Layer {
                obj: oi,
                tri: ti,
                back: t.back,
                bits,
            };
            return (self.output(i_tot), s.alpha, layer, false);
        }
        let i_tot = shade(
            &self.lights,
            self.ambient,
            self.exposure,
            &s,
            self.layout,
            Some(&mut bits),
        );
        let layer = Layer {
            obj: oi,
            tri: ti,
            back: t.back,
            bits,
        };
        (self.output(i_tot), s.alpha, layer, s.short_normal)
    }
}

/// Triangles (object, triangle) overlapping each band of rows, in draw order.
fn bin(objs: &[Obj], order: &[usize], bands: usize) -> Vec<Vec<(u32, u32)>> {
    let mut bins = vec![Vec::new(); bands];
    for &oi in order {
        for (ti, t) in objs[oi].tris.iter().enumerate() {
            let Some(t) = t else { continue };
            if t.x0 > t.x1 || t.y0 > t.y1 {
                continue;
            }
            let (b0, b1) = (t.y0 as usize / BAND, t.y1 as usize / BAND);
            for band in &mut bins[b0..=b1] {
                band.push((oi as u32, ti as u32));
            }
        }
    }
    bins
}

/// Renders the world on the CPU in f64 (see the module docs for what is read
/// and the conventions). `width` and `height` must be non-zero. Each object
/// is shaded with [`effective_shading`] of the [`RenderSettings`] resource
/// (default if absent) and its [`Shading`] component.
pub fn render_reference(
    world: &mut World,
    width: u32,
    height: u32,
) -> Result<ReferenceImage, ReferenceError> {
    render_reference_with(world, width, height, None)
}

/// [`render_reference`], with `Some(method)` shading every object with
/// `method` (whatever the settings and components say).
pub fn render_reference_with(
    world: &mut World,
    width: u32,
    height: u32,
    method: Option<ShadingMethod>,
) -> Result<ReferenceImage, ReferenceError> {
    render_frame(world, width, height, method).map(|(img, _)| img)
}

/// The renderer; also returns the (object, triangle) of the nearest opaque
/// fragment of each pixel (`NONE` where there is none), for tests.
fn render_frame(
    world: &mut World,
    width: u32,
    height: u32,
    method: Option<ShadingMethod>,
) -> Result<(ReferenceImage, Vec<(u32, u32)>), ReferenceError> {
    let view = View::from_world(world, width, height).ok_or(ReferenceError::NoCamera)?;
    let settings = world
        .get_resource::<SceneSettings>()
        .copied()
        .unwrap_or_default();
    let render_settings = world
        .get_resource::<RenderSettings>()
        .copied()
        .unwrap_or_default();
    let cam = view.camera_position;
    let weights = world
        .get_resource::<LayerWeights>()
        .cloned()
        .unwrap_or_default();

    // Lights (static ones scaled by their layer's run-time weight).
    let mut ambient = v3(settings.ambient);
    let mut lights = Vec::new();
    let mut light_query = world.query::<(Entity, &Light, &GlobalTransform)>();
    let mut found: Vec<_> = light_query
        .iter(world)
        // Invalid lights (only a host can spawn one: loaders reject them)
        // are not shaded, as light gathering skips them for the GPU.
        .filter(|(_, l, _)| l.enabled && phong_core::validate::light(l).is_ok())
        .map(|(e, l, g)| (e, l.clone(), *g))
        .collect();
    found.sort_by_key(|(e, _, _)| *e);
    for (_, l, g) in &found {
        let w = weights.weight_of(l) as f64;
        ambient += v3(l.ambient) * w;
        lights.push(ModelLight::new(l, g, cam, w));
    }

    // Objects, in entity order.
    let screen = Screen {
        w: width as f64,
        h: height as f64,
    };
    let mut object_query = world.query::<(
        Entity,
        &Mesh,
        &PhongMaterial,
        &GlobalTransform,
        Option<&Shading>,
    )>();
    let mut found: Vec<_> = object_query
        .iter(world)
        // An invalid material (a host's: loaders reject them) is not drawn,
        // as the renderer does not draw it.
        .filter(|(_, _, mat, _, _)| phong_core::validate::material(mat).is_ok())
        .map(|(e, m, mat, g, own)| {
            let how = method.unwrap_or_else(|| effective_shading(&render_settings, own));
            (e, m.0.clone(), mat.clone(), *g, how)
        })
        .collect();
    found.sort_by_key(|(e, ..)| *e);
    let mut textures = TextureCache::default();
    let mut objs = Vec::with_capacity(found.len());
    for (e, mesh, mat, g, how) in found {
        phong_core::validate::mesh(&mesh).map_err(|source| ReferenceError::Mesh {
            entity: format!("{e}"),
            source,
        })?;
        objs.push((e, mesh, mat, g, how));
    }
    let mut objs: Vec<Obj> = objs
        .into_iter()
        .map(|(e, mesh, mat, g, how)| {
            Obj::prepare(e, mesh, how, &mat, &g, &view, &mut textures, &screen)
        })
        .collect();

    let ctx = Ctx {
        layout: BitLayout {
            words: lights.len().div_ceil(64),
        },
        lights,
        ambient,
        exposure: settings.exposure as f64,
        tone: settings.tone_mapping,
        ortho_v: view.projection.is_orthographic().then_some(-view.forward),
        forward: view.forward,
    };
    for o in &mut objs {
        o.lighting = ctx.light_object(o);
    }

    let (w, h) = (width as usize, height as usize);
    let bands = h.div_ceil(BAND);
    let background = v3(settings.background).clamp(DVec3::ZERO, DVec3::ONE);
    let mut px = vec![
        Px {
            depth: 0.0,
            obj: NONE,
            tri: NONE,
            cut_depth: f64::NEG_INFINITY,
            color: background,
            layers: Vec::new(),
            marked: false,
        };
        w * h
    ];

    // Opaque and masked objects: visibility.
    let opaque: Vec<usize> = (0..objs.len())
        .filter(|&i| objs[i].mat.mode != AlphaMode::Blend)
        .collect();
    let bins = bin(&objs, &opaque, bands);
    px.par_chunks_mut(BAND * w)
        .zip(bins.par_iter())
        .enumerate()
        .for_each(|(band, (rows, list))| {
            let y_base = (band * BAND) as i64;
            let y_end = y_base + (rows.len() / w) as i64 - 1;
            for &(oi, ti) in list {
                let o = &objs[oi as usize];
                let t = o.tris[ti as usize].as_ref().unwrap();
                let cutoff = match o.mat.mode {
                    AlphaMode::Mask { cutoff } => Some(cutoff as f64),
                    _ => None,
                };
                raster(t, rows, w, y_base, y_end, |pxf, pyf, z, p| {
                    if let Some(cutoff) = cutoff {
                        let alpha = o.surface(t, pxf, pyf, ctx.ortho_v, true).alpha;
                        if (alpha - cutoff).abs() < ALPHA_EPS {
                            p.cut_depth = p.cut_depth.max(z);
                        }
                        if alpha < cutoff {
                            return;
                        }
                    }
                    p.depth = z;
                    p.obj = oi;
                    p.tri = ti;
                });
            }
        });

    // Opaque shading.
    px.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, p) in row.iter_mut().enumerate() {
            if p.cut_depth > f64::NEG_INFINITY && p.cut_depth >= p.depth {
                p.marked = true;
            }
            if p.obj == NONE {
                continue;
            }
            let o = &objs[p.obj as usize];
            let t = o.tris[p.tri as usize].as_ref().unwrap();
            let (c, _, layer, short) =
                ctx.fragment(o, p.obj, p.tri, t, x as f64 + 0.5, y as f64 + 0.5);
            p.color = c;
            p.layers.push(layer);
            p.marked |= short;
        }
    });

    // Blended objects, back to front.
    let mut blend: Vec<usize> = (0..objs.len())
        .filter(|&i| objs[i].mat.mode == AlphaMode::Blend)
        .collect();
    blend.sort_by(|&a, &b| {
        objs[b]
            .sort_depth
            .total_cmp(&objs[a].sort_depth)
            .then(objs[a].entity.cmp(&objs[b].entity))
    });
    for &oi in &blend {
        let bins = bin(&objs, &[oi], bands);
        let o = &objs[oi];
        px.par_chunks_mut(BAND * w)
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(band, (rows, list))| {
                let y_base = (band * BAND) as i64;
                let y_end = y_base + (rows.len() / w) as i64 - 1;
                for &(_, ti) in list {
                    let t = o.tris[ti as usize].as_ref().unwrap();
                    raster(t, rows, w, y_base, y_end, |pxf, pyf, _, p| {
                        let (src, alpha, layer, short) =
                            ctx.fragment(o, oi as u32, ti, t, pxf, pyf);
                        let a = alpha.clamp(0.0, 1.0);
                        p.color = src * a + p.color * (1.0 - a);
                        p.layers.push(layer);
                        p.marked |= short;
                    });
                }
            });
    }

    // Discontinuity edges: drawn edges not shared, with the same facing, by
    // exactly two drawn triangles of the object; every drawn edge of a
    // flat-shaded object (its lighting is constant per triangle).
    let mut segments: Vec<(u32, DVec2, DVec2)> = Vec::new();
    for (oi, o) in objs.iter().enumerate() {
        let mut edges: HashMap<(u32, u32), (u32, bool, bool)> = HashMap::new();
        let every_edge = o.method == ShadingMethod::Flat;
        for t in o.tris.iter().flatten() {
            // A vertex without a normal falls back to the face normal, which
            // differs between neighbours: such triangles share no edge.
            let flat = every_edge || t.idx.iter().any(|&i| o.nrm[i as usize] == DVec3::ZERO);
            for k in 0..3 {
                let (a, b) = (t.idx[k], t.idx[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                let e = edges.entry(key).or_insert((0, t.back, true));
                e.0 += 1;
                if e.1 != t.back || flat {
                    e.2 = false;
                }
            }
        }
        for (&(a, b), &(count, _, same_facing)) in &edges {
            if count == 2 && same_facing {
                continue;
            }
            let ca = view.clip_from_relative * o.pos[a as usize].extend(1.0);
            let cb = view.clip_from_relative * o.pos[b as usize].extend(1.0);
            let Some((ca, cb)) = clip_segment(ca, cb) else {
                continue;
            };
            let (pa, pb) = (screen.to_pixel(ca), screen.to_pixel(cb));
            if pa.is_finite() && pb.is_finite() {
                segments.push((oi as u32, pa, pb));
            }
        }
    }
    px.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let pyf = y as f64 + 0.5;
        for &(oi, a, b) in &segments {
            let Some((xa, xb)) = segment_row_span(a, b, pyf, EDGE_RADIUS) else {
                continue;
            };
            let x0 = (xa - 0.5).ceil().clamp(0.0, w as f64) as usize;
            let x1 = ((xb - 0.5).floor().clamp(-1.0, w as f64 - 1.0) + 1.0) as usize;
            for (x, p) in row.iter_mut().enumerate().take(x1).skip(x0) {
                if p.marked || !p.layers.iter().any(|l| l.obj == oi) {
                    continue;
                }
                if distance_to_segment(DVec2::new(x as f64 + 0.5, pyf), a, b) <= EDGE_RADIUS {
                    p.marked = true;
                }
            }
        }
    });

    // Pairs of 8-neighbours with different fragment stacks.
    let layout = ctx.layout;
    let compatible = |a: &[Layer], b: &[Layer]| -> bool {
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| {
                x.obj == y.obj
                    && x.back == y.back
                    && (x.tri == y.tri || {
                        let o = &objs[x.obj as usize];
                        if o.method == ShadingMethod::Flat {
                            return false;
                        }
                        let tx = o.tris[x.tri as usize].as_ref().unwrap().idx;
                        let ty = o.tris[y.tri as usize].as_ref().unwrap().idx;
                        share_vertex(tx, ty)
                    })
                    && !layout.differ(&x.bits, &y.bits)
            })
    };
    let mask: Vec<bool> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let p = &px[i];
            if p.marked {
                return true;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64
                    {
                        continue;
                    }
                    let q = &px[ny as usize * w + nx as usize];
                    if !compatible(&p.layers, &q.layers) {
                        return true;
                    }
                }
            }
            false
        })
        .collect();

    let image = ReferenceImage {
        width,
        height,
        color: px.iter().map(|p| p.color.to_array()).collect(),
        covered: px.iter().map(|p| !p.layers.is_empty()).collect(),
        mask,
    };
    Ok((image, px.iter().map(|p| (p.obj, p.tri)).collect()))
}

/// Clips a clip-space segment to `0 <= z <= w`.
fn clip_segment(a: DVec4, b: DVec4) -> Option<(DVec4, DVec4)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for dist in [|v: DVec4| v.w - v.z, |v: DVec4| v.z] {
        let (da, db) = (dist(a), dist(b));
        if da < 0.0 && db < 0.0 {
            return None;
        }
        if da < 0.0 {
            t0 = t0.max(da / (da - db));
        } else if db < 0.0 {
            t1 = t1.min(da / (da - db));
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((a + (b - a) * t0, a + (b - a) * t1))
}

/// The x range of points within `r` of segment `ab` on the row `y` (a
/// superset), or `None`.
fn segment_row_span(a: DVec2, b: DVec2, y: f64, r: f64) -> Option<(f64, f64)> {
    if y < a.y.min(b.y) - r || y > a.y.max(b.y) + r {
        return None;
    }
    let dy = b.y - a.y;
    let (xa, xb) = if dy.abs() < 1e-12 {
        (a.x.min(b.x), a.x.max(b.x))
    } else {
        let t0 = ((y - r - a.y) / dy).clamp(0.0, 1.0);
        let t1 = ((y + r - a.y) / dy).clamp(0.0, 1.0);
        let (x0, x1) = (a.x + (b.x - a.x) * t0, a.x + (b.x - a.x) * t1);
        (x0.min(x1), x0.max(x1))
    };
    Some((xa - r, xb + r))
}

fn distance_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, Vec3};
    use phong_core::components::RangeWindow;
    use phong_core::components::{
        Attenuation, Camera, LightRange, Projection, TextureData, Transform, UvTransform,
    };
    use phong_core::light_model::{Kind, pow0};
    use phong_core::mesh::{cube, plane, uv_sphere};

    /// 0.1 as the renderer sees it (an f32 input).
    const A01: f64 = 0.1f32 as f64;

    fn settings(ambient: f32) -> SceneSettings {
        SceneSettings {
            ambient: Vec3::splat(ambient),
            ..SceneSettings::default()
        }
    }

    fn world(s: SceneSettings) -> World {
        let mut w = World::new();
        w.insert_resource(s);
        w
    }

    fn ortho_camera(world: &mut World, eye: DVec3, up: DVec3, height: f64) {
        world.spawn((
            Camera {
                projection: Projection::Orthographic {
                    height,
                    near: 0.1,
                    far: 100.0,
                },
                active: true,
            },
            Transform::from_translation(eye).looking_at(DVec3::ZERO, up),
        ));
    }

    fn perspective_camera(world: &mut World, eye: DVec3, target: DVec3, up: DVec3) {
        world.spawn((
            Camera::perspective(60f64.to_radians(), 0.1, 100.0),
            Transform::from_translation(eye).looking_at(target, up),
        ));
    }

    fn render(world: &mut World, w: u32, h: u32) -> ReferenceImage {
        let mut schedule = Schedule::default();
        schedule.add_systems(phong_core::transform::propagate_transforms);
        schedule.run(world);
        render_reference(world, w, h).unwrap()
    }

    fn material() -> PhongMaterial {
        PhongMaterial {
            ambient: Vec3::new(0.2, 0.3, 0.4),
            diffuse: Vec3::new(0.5, 0.4, 0.3),
            specular: Vec3::new(0.3, 0.25, 0.2),
            shininess: 8.0,
            ..PhongMaterial::default()
        }
    }

    fn d(v: Vec3) -> DVec3 {
        v.as_dvec3()
    }

    fn assert_close(got: [f64; 3], want: DVec3, tol: f64, what: &str) {
        let g = DVec3::from(got);
        assert!(
            (g - want).abs().max_element() <= tol,
            "{what}: got {g:?}, want {want:?}"
        );
    }

    /// World point on the y = 0 plane seen at pixel centre (x, y) by the
    /// orthographic camera above the origin with screen-up = -Z.
    fn ortho_down_point(x: u32, y: u32, w: u32, h: u32, height: f64) -> DVec3 {
        let half_h = height * 0.5;
        let half_w = half_h * w as f64 / h as f64;
        let xn = 2.0 * (x as f64 + 0.5) / w as f64 - 1.0;
        let yn = 1.0 - 2.0 * (y as f64 + 0.5) / h as f64;
        DVec3::new(xn * half_w, 0.0, -yn * half_h)
    }

    fn pixel_of(view: &View, p: DVec3) -> (u32, u32) {
        let c = view.clip_from_relative * (p - view.camera_position).extend(1.0);
        let (w, h) = (view.size.0 as f64, view.size.1 as f64);
        let x = (c.x / c.w * 0.5 + 0.5) * w;
        let y = (0.5 - c.y / c.w * 0.5) * h;
        (x as u32, y as u32)
    }

    #[test]
    fn orthographic_plane_under_directional_light_matches_hand_computation() {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 6.0);
        w.spawn((Mesh::new(plane(4.0, 2)), material(), Transform::default()));
        let dir = Vec3::new(0.3, -1.0, 0.5);
        w.spawn((
            Light {
                ambient: Vec3::splat(0.05),
                diffuse: Vec3::new(0.9, 0.8, 0.7),
                ..Light::directional(dir)
            },
            Transform::default(),
        ));
        let img = render(&mut w, 64, 48);
        let m = material();
        let l = -d(dir.normalize()).normalize();
        let ndl = l.y; // N = +Y
        let r = 2.0 * ndl * DVec3::Y - l;
        let spec = r.dot(DVec3::Y).powf(8.0); // V = +Y
        let want = d(m.ambient) * (A01 + 0.05f32 as f64)
            + d(m.diffuse) * d(Vec3::new(0.9, 0.8, 0.7)) * ndl
            + d(m.specular) * spec;
        let covered = img.covered.iter().filter(|&&c| c).count();
        assert_eq!(covered, 32 * 32, "the plane covers 32 x 32 pixels");
        let mut checked = 0;
        for i in 0..img.color.len() {
            if img.covered[i] && !img.mask[i] {
                assert_close(img.color[i], want, 1e-12, "lit plane");
                checked += 1;
            } else if !img.covered[i] && !img.mask[i] {
                assert_close(img.color[i], DVec3::ZERO, 0.0, "background");
            }
        }
        // Pixels within a pixel of the plane's border (x in 16..48, y in
        // 8..40) are masked, those 2 px inside are not: the internal edges of
        // the subdivided plane are continuous.
        for y in 0..48u32 {
            for x in 0..64u32 {
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                let inside = (cx - 16.0).min(48.0 - cx).min(cy - 8.0).min(40.0 - cy);
                let i = (y * 64 + x) as usize;
                if inside.abs() <= 1.0 {
                    assert!(img.mask[i], "border pixel {x},{y} masked");
                } else if inside >= 2.0 {
                    assert!(!img.mask[i], "interior pixel {x},{y} not masked");
                }
            }
        }
        assert!(checked >= 28 * 28, "{checked}");
    }

    #[test]
    fn point_light_attenuation_matches_hand_computation() {
        let mut w = world(settings(0.1));
        perspective_camera(
            &mut w,
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::ZERO,
            DVec3::NEG_Z,
        );
        w.spawn((Mesh::new(plane(20.0, 3)), material(), Transform::default()));
        let pos = DVec3::new(0.0, 2.0, 0.0);
        let (kc, kl, kq) = (0.5, 0.25, 1.0);
        w.spawn((
            Light {
                attenuation: Attenuation {
                    constant: kc as f32,
                    linear: kl as f32,
                    quadratic: kq as f32,
                },
                ..Light::point()
            },
            Transform::from_translation(pos),
        ));
        let img = render(&mut w, 65, 65);
        let view = View::from_world(&mut w, 65, 65).unwrap();
        let m = material();
        // Directly under the light: d = 2, N.L = 1, R = N = V: spec = 1.
        let att = 1.0 / (kc + kl * 2.0 + kq * 4.0);
        let want = d(m.ambient) * A01 + att * (d(m.diffuse) + d(m.specular));
        let i = 32 * 65 + 32;
        assert!(img.covered[i] && !img.mask[i]);
        assert_close(img.color[i], want, 1e-9, "under the light");
        // Elsewhere: intersect the pixel's ray with the plane by hand.
        let inv = view.clip_from_relative.inverse();
        for (x, y) in [(5u32, 9u32), (50, 20), (12, 60), (40, 33)] {
            let xn = 2.0 * (x as f64 + 0.5) / 65.0 - 1.0;
            let yn = 1.0 - 2.0 * (y as f64 + 0.5) / 65.0;
            let a = inv * DVec4::new(xn, yn, 1.0, 1.0);
            let b = inv * DVec4::new(xn, yn, 0.5, 1.0);
            let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
            let t = (-10.0 - a.y) / (b.y - a.y);
            let p = a + (b - a) * t + view.camera_position;
            let to = pos - p;
            let dist = to.length();
            let l = to / dist;
            let v = (view.camera_position - p).normalize();
            let r = 2.0 * l.y * DVec3::Y - l;
            let att = 1.0 / (kc + kl * dist + kq * dist * dist);
            let want = d(m.ambient) * A01
                + att * (d(m.diffuse) * l.y + d(m.specular) * r.dot(v).max(0.0).powf(8.0));
            let i = (y * 65 + x) as usize;
            assert!(img.covered[i] && !img.mask[i]);
            assert_close(img.color[i], want, 1e-9, "off-centre pixel");
        }
    }

    #[test]
    fn back_faces_are_culled_unless_two_sided_and_then_lit_with_the_flipped_normal() {
        let build = |two_sided: bool, mirror: bool| {
            let mut w = world(settings(0.1));
            ortho_camera(&mut w, DVec3::new(0.0, -10.0, 0.0), DVec3::Z, 6.0);
            let scale = if mirror {
                DVec3::new(1.0, -1.0, 1.0)
            } else {
                DVec3::ONE
            };
            w.spawn((
                Mesh::new(plane(4.0, 1)),
                PhongMaterial {
                    two_sided,
                    ..material()
                },
                Transform {
                    scale,
                    ..Transform::default()
                },
            ));
            // Travels up: lights the underside.
            w.spawn((Light::directional(Vec3::Y), Transform::default()));
            render(&mut w, 32, 32)
        };
        let one_sided = build(false, false);
        assert!(one_sided.covered.iter().all(|&c| !c), "back face culled");
        let m = material();
        // N flipped to -Y, L = -Y, V = -Y: diff = 1, spec = 1.
        let want = d(m.ambient) * A01 + d(m.diffuse) + d(m.specular);
        for img in [build(true, false), build(false, true)] {
            let i = 16 * 32 + 16;
            assert!(img.covered[i] && !img.mask[i]);
            assert_close(img.color[i], want, 1e-12, "underside");
        }
    }

    #[test]
    fn hard_range_leaves_only_ambient_beyond_the_radius() {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 8.0);
        w.spawn((Mesh::new(plane(8.0, 4)), material(), Transform::default()));
        let r = 2.0;
        w.spawn((
            Light {
                range: Some(LightRange {
                    radius: r as f32,
                    window: RangeWindow::Hard,
                }),
                ..Light::point()
            },
            Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
        ));
        let (iw, ih) = (96, 96);
        let img = render(&mut w, iw, ih);
        let ambient = d(material().ambient) * A01;
        let (mut outside, mut inside, mut ring_masked) = (0, 0, 0);
        for y in 0..ih {
            for x in 0..iw {
                let i = (y * iw + x) as usize;
                let p = ortho_down_point(x, y, iw, ih, 8.0);
                let dist = (p - DVec3::Y).length();
                if (dist - r).abs() < 0.02 && img.mask[i] {
                    ring_masked += 1;
                }
                if img.mask[i] || !img.covered[i] {
                    continue;
                }
                if dist > r + 0.02 {
                    assert_close(img.color[i], ambient, 1e-12, "beyond the range");
                    outside += 1;
                } else if dist < r - 0.02 {
                    let c = DVec3::from(img.color[i]);
                    assert!(c.x > ambient.x + 0.01, "inside the range is lit: {c:?}");
                    inside += 1;
                }
            }
        }
        assert!(outside > 1000 && inside > 500, "{outside} {inside}");
        assert!(
            ring_masked > 20,
            "the range boundary is masked: {ring_masked}"
        );
    }

    #[test]
    fn mask_covers_cube_silhouette_and_creases_but_not_face_centres() {
        let mut w = world(settings(0.2));
        perspective_camera(&mut w, DVec3::new(3.0, 2.5, 4.0), DVec3::ZERO, DVec3::Y);
        w.spawn((Mesh::new(cube(1.0)), material(), Transform::default()));
        w.spawn((
            Light::directional(Vec3::new(-0.4, -1.0, -0.3)),
            Transform::default(),
        ));
        let (iw, ih) = (96u32, 96u32);
        let img = render(&mut w, iw, ih);
        let view = View::from_world(&mut w, iw, ih).unwrap();
        let (wi, hi) = (iw as i64, ih as i64);
        let mut silhouette = 0;
        for y in 0..hi {
            for x in 0..wi {
                let i = (y * wi + x) as usize;
                for (dx, dy) in [(1, 0), (0, 1), (1, 1), (-1, 1)] {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || nx >= wi || ny >= hi {
                        continue;
                    }
                    let j = (ny * wi + nx) as usize;
                    if img.covered[i] != img.covered[j] {
                        assert!(img.mask[i] && img.mask[j], "silhouette at {x},{y}");
                        silhouette += 1;
                    }
                }
            }
        }
        assert!(silhouette > 50);
        for centre in [DVec3::X * 0.5, DVec3::Y * 0.5, DVec3::Z * 0.5] {
            let (x, y) = pixel_of(&view, centre);
            let i = (y * iw + x) as usize;
            assert!(img.covered[i] && !img.mask[i], "face centre {centre:?}");
        }
        for crease in [DVec3::new(0.5, 0.0, 0.5), DVec3::new(0.0, 0.5, 0.5)] {
            let (x, y) = pixel_of(&view, crease);
            assert!(img.mask[(y * iw + x) as usize], "crease {crease:?}");
        }
        let f = img.masked_fraction();
        assert!(f > 0.01 && f < 0.2, "masked fraction {f}");
    }

    #[test]
    fn alpha_mask_discards_below_the_cutoff() {
        let mut w = world(settings(0.5));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        let mut mesh = plane(4.0, 1);
        // Alpha 0 at x = -2, 1 at x = +2.
        mesh.colors = Some(
            mesh.positions
                .iter()
                .map(|p| [1.0, 1.0, 1.0, if p[0] > 0.0 { 1.0 } else { 0.0 }])
                .collect(),
        );
        w.spawn((
            Mesh::new(mesh),
            PhongMaterial {
                alpha_mode: AlphaMode::Mask { cutoff: 0.5 },
                ..material()
            },
            Transform::default(),
        ));
        let (iw, ih) = (64, 64);
        let img = render(&mut w, iw, ih);
        let (mut kept, mut near_masked) = (0, 0);
        for y in 0..ih {
            for x in 0..iw {
                let i = (y * iw + x) as usize;
                let p = ortho_down_point(x, y, iw, ih, 4.0);
                if p.x < -0.05 {
                    assert!(!img.covered[i], "discarded at x = {}", p.x);
                } else if p.x > 0.05 {
                    assert!(img.covered[i]);
                    kept += 1;
                } else {
                    assert!(img.mask[i], "cutoff boundary masked at x = {}", p.x);
                    near_masked += 1;
                }
            }
        }
        assert!(kept > 1500 && near_masked > 0);
    }

    #[test]
    fn light_on_the_surface_with_shininess_zero_gives_no_nan() {
        let mut w = world(settings(0.1));
        perspective_camera(&mut w, DVec3::new(0.0, 5.0, 0.0), DVec3::ZERO, DVec3::NEG_Z);
        w.spawn((
            Mesh::new(plane(10.0, 2)),
            PhongMaterial {
                shininess: 0.0,
                ..material()
            },
            Transform::default(),
        ));
        w.spawn((Light::point(), Transform::default()));
        let img = render(&mut w, 33, 33);
        assert!(img.color.iter().flatten().all(|c| c.is_finite()));
        // Away from the light, N.L = 0: no diffuse, and the gate keeps the
        // n = 0 highlight (0^0 = 1) off.
        let ambient = d(material().ambient) * A01;
        assert_close(img.pixel(3, 5), ambient, 1e-12, "in the light's plane");

        // Exactly at the light (d == 0): L = N, so diffuse and specular are
        // full (spec = 0^0... = 1 with n = 0).
        let light = ModelLight {
            kind: Kind::Point,
            pos: DVec3::new(1.0, 2.0, 3.0),
            i_d: DVec3::ONE,
            i_s: DVec3::ONE,
            kc: 1.0,
            kl: 0.0,
            kq: 0.0,
            range: None,
        };
        let s = Surface {
            p: light.pos,
            n: DVec3::Y,
            v: DVec3::X,
            c_a: DVec3::splat(0.1),
            c_d: DVec3::splat(0.5),
            c_s: DVec3::splat(0.25),
            emission: DVec3::ZERO,
            shininess: 0.0,
            alpha: 1.0,
            short_normal: false,
        };
        let layout = BitLayout { words: 1 };
        let got = shade(&[light], DVec3::ONE, 1.0, &s, layout, None);
        assert_close(
            got.to_array(),
            DVec3::splat(0.1 + 0.5 + 0.25),
            1e-15,
            "d = 0",
        );
        assert_eq!(pow0(0.0, 0.0), 1.0);
        assert_eq!(pow0(0.0, 2.0), 0.0);
    }

    #[test]
    fn exponent_spot_cone_is_hard_and_its_edge_is_masked() {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 8.0);
        w.spawn((Mesh::new(plane(8.0, 2)), material(), Transform::default()));
        let cutoff = 30f64.to_radians();
        w.spawn((
            Light {
                specular: Vec3::ZERO,
                ..Light::spot(Vec3::NEG_Y, cutoff as f32, 2.0)
            },
            Transform::from_translation(DVec3::new(0.0, 2.0, 0.0)),
        ));
        let (iw, ih) = (80, 80);
        let img = render(&mut w, iw, ih);
        let m = material();
        let ambient = d(m.ambient) * A01;
        let (mut inside, mut edge_masked) = (0, 0);
        for y in 0..ih {
            for x in 0..iw {
                let i = (y * iw + x) as usize;
                let p = ortho_down_point(x, y, iw, ih, 8.0);
                let l = (DVec3::new(0.0, 2.0, 0.0) - p).normalize();
                let s = l.y; // dot(spot_dir, -L) with spot_dir = -Y
                let edge = (s.acos() - cutoff).abs() < 0.01;
                if edge && img.mask[i] {
                    edge_masked += 1;
                }
                if img.mask[i] || edge {
                    continue;
                }
                let want = if s > cutoff.cos() {
                    inside += 1;
                    ambient + d(m.diffuse) * s * s * l.y
                } else {
                    ambient
                };
                assert_close(img.color[i], want, 1e-9, "spot");
            }
        }
        assert!(inside > 200 && edge_masked > 10, "{inside} {edge_masked}");
    }

    #[test]
    fn blended_objects_draw_back_to_front_over_opaque() {
        let mut w = world(settings(1.0));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        let flat = |c: f32, alpha: f32, mode: AlphaMode| PhongMaterial {
            ambient: Vec3::splat(c),
            diffuse: Vec3::ZERO,
            specular: Vec3::ZERO,
            alpha,
            alpha_mode: mode,
            ..PhongMaterial::default()
        };
        w.spawn((
            Mesh::new(plane(4.0, 1)),
            flat(0.8, 1.0, AlphaMode::Opaque),
            Transform::default(),
        ));
        // Spawned nearest first: the sort must still draw the farther one first.
        w.spawn((
            Mesh::new(plane(2.0, 1)),
            flat(0.1, 0.5, AlphaMode::Blend),
            Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
        ));
        w.spawn((
            Mesh::new(plane(2.0, 1)),
            flat(0.6, 0.25, AlphaMode::Blend),
            Transform::from_translation(DVec3::new(0.0, 0.5, 0.0)),
        ));
        let img = render(&mut w, 32, 32);
        let f = |c: f32| c as f64;
        let under = 0.25 * f(0.6) + 0.75 * f(0.8);
        let want = 0.5 * f(0.1) + 0.5 * under;
        let i = 16 * 32 + 16;
        assert!(img.covered[i] && !img.mask[i]);
        assert_close(img.color[i], DVec3::splat(want), 1e-12, "blended");
        assert_close(img.pixel(2, 2), DVec3::splat(f(0.8)), 1e-12, "opaque only");
        // The blended quads' borders are masked.
        assert!(img.mask[8 * 32 + 16] || img.mask[7 * 32 + 16]);
    }

    fn texture(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Arc<TextureData> {
        let mut rgba8 = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgba8.extend_from_slice(&f(x, y));
            }
        }
        Arc::new(TextureData {
            label: "test".into(),
            width: w,
            height: h,
            rgba8,
        })
    }

    fn textured_plane_image(tex: Arc<TextureData>, srgb: bool, size: u32) -> ReferenceImage {
        let mut w = world(settings(1.0));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        w.spawn((
            Mesh::new(plane(4.0, 1)),
            PhongMaterial {
                ambient: Vec3::splat(0.5),
                diffuse_map: Some(TextureRef {
                    data: tex,
                    uv_set: 0,
                    transform: UvTransform::default(),
                    srgb,
                    sampler: Default::default(),
                }),
                ..PhongMaterial::default()
            },
            Transform::default(),
        ));
        render(&mut w, size, size)
    }

    #[test]
    fn textures_decode_srgb_filter_bilinear_and_use_mips() {
        // sRGB decoding.
        let img = textured_plane_image(texture(4, 4, |_, _| [128, 64, 200, 255]), true, 16);
        let lin = DVec3::new(128.0, 64.0, 200.0).map(|c| srgb_to_linear(c / 255.0));
        assert_close(img.pixel(8, 8), 0.5 * lin, 1e-12, "srgb texel");

        // Magnification: a 2 x 1 black/white linear texture, bilinear with
        // repeat. u = px / 64 across the plane.
        let img = textured_plane_image(
            texture(2, 1, |x, _| if x == 0 { [0, 0, 0, 255] } else { [255; 4] }),
            false,
            64,
        );
        for x in [20u32, 32, 40] {
            let u = (x as f64 + 0.5) / 64.0;
            let want = 0.5 * (u * 2.0 - 0.5);
            assert_close(img.pixel(x, 30), DVec3::splat(want), 1e-12, "bilinear");
        }
        // Repeat wrap at u < 0.25: between the wrapped white texel and black.
        let u = 4.5 / 64.0;
        assert_close(
            img.pixel(4, 30),
            DVec3::splat(0.5 * (0.5 - u * 2.0)),
            1e-12,
            "wrap",
        );

        // Minification: a 64 x 64 one-texel checker on 16 x 16 pixels:
        // lambda = 2, levels 1 and 2 are flat 128/255.
        let img = textured_plane_image(
            texture(64, 64, |x, y| {
                if (x + y) % 2 == 0 {
                    [0, 0, 0, 255]
                } else {
                    [255; 4]
                }
            }),
            false,
            16,
        );
        assert_close(
            img.pixel(8, 8),
            DVec3::splat(0.5 * 128.0 / 255.0),
            1e-12,
            "mip",
        );
    }

    /// A linear 4 x 1 ramp 0, 40, 120, 200 (/255) for the sampler tests.
    fn ramp() -> Mips {
        const V: [u8; 4] = [0, 40, 120, 200];
        Mips::new(
            &texture(4, 1, |x, _| {
                let v = V[x as usize];
                [v, v, v, 255]
            }),
            false,
        )
    }

    #[test]
    fn wrap_modes_map_texel_indices() {
        use WrapMode::*;
        let w = |i: f64, m| wrap_index(i, 4, m);
        // Repeat: i mod 4.
        assert_eq!(
            [-5.0, -1.0, 0.0, 3.0, 4.0, 9.0].map(|i| w(i, Repeat)),
            [3, 3, 0, 3, 0, 1]
        );
        // Mirrored repeat: 0 1 2 3 | 3 2 1 0 | 0 1 ...; -1 mirrors to 0.
        assert_eq!(
            [-8.0, -5.0, -2.0, -1.0, 0.0, 3.0, 4.0, 5.0, 7.0, 8.0, 9.0]
                .map(|i| w(i, MirroredRepeat)),
            [0, 3, 1, 0, 0, 3, 3, 2, 0, 0, 1]
        );
        // Clamp to edge.
        assert_eq!(
            [-3.0, -1.0, 0.0, 2.0, 4.0, 1e30].map(|i| w(i, ClampToEdge)),
            [0, 0, 0, 2, 3, 3]
        );
        assert_eq!(w(f64::NAN, ClampToEdge), 0);
    }

    #[test]
    fn samplers_wrap_and_filter_by_hand() {
        use FilterMode::*;
        use WrapMode::*;
        let m = ramp();
        let at = |u: f64, f, wrap| m.filtered(0, DVec2::new(u, 0.5), f, wrap, Repeat).x * 255.0;
        let close = |got: f64, want: f64, what: &str| {
            assert!((got - want).abs() < 1e-9, "{what}: {got} != {want}");
        };
        // Linear at u = 1.1: x = 3.9 -> texels 3 and 4 (wrapped), weight 0.9.
        close(
            at(1.1, Linear, Repeat),
            200.0 * 0.1 + 0.0 * 0.9,
            "repeat 1.1",
        );
        close(
            at(1.1, Linear, MirroredRepeat),
            200.0,
            "mirror 1.1 (4 -> 3)",
        );
        close(at(1.1, Linear, ClampToEdge), 200.0, "clamp 1.1");
        // u = -0.1: x = -0.9 -> texels -1 and 0, weight 0.1.
        close(
            at(-0.1, Linear, Repeat),
            200.0 * 0.9,
            "repeat -0.1 (-1 -> 3)",
        );
        close(
            at(-0.1, Linear, MirroredRepeat),
            0.0,
            "mirror -0.1 (-1 -> 0)",
        );
        close(at(-0.1, Linear, ClampToEdge), 0.0, "clamp -0.1");
        // u = 1.3: x = 4.7 -> texels 4 and 5, weight 0.7.
        close(
            at(1.3, Linear, Repeat),
            0.0 * 0.3 + 40.0 * 0.7,
            "repeat 1.3",
        );
        close(
            at(1.3, Linear, MirroredRepeat),
            200.0 * 0.3 + 120.0 * 0.7,
            "mirror 1.3 (5 -> 2)",
        );
        close(at(1.3, Linear, ClampToEdge), 200.0, "clamp 1.3");
        // v wraps independently of u.
        let v = m.filtered(
            0,
            DVec2::new(0.3, -7.3),
            Linear,
            ClampToEdge,
            MirroredRepeat,
        );
        close(
            v.x * 255.0,
            at(0.3, Linear, Repeat),
            "v wrap of a 1-texel height",
        );

        // Nearest: the texel containing u, floor(4 u).
        close(at(0.3, Nearest, Repeat), 40.0, "nearest 0.3");
        close(at(0.49, Nearest, Repeat), 40.0, "nearest 0.49");
        close(at(0.51, Nearest, Repeat), 120.0, "nearest 0.51");
        close(at(-0.1, Nearest, Repeat), 200.0, "nearest repeat -0.1");
        close(
            at(-0.1, Nearest, MirroredRepeat),
            0.0,
            "nearest mirror -0.1",
        );
        close(
            at(1.3, Nearest, MirroredRepeat),
            120.0,
            "nearest mirror 1.3 (5 -> 2)",
        );
        close(at(1.3, Nearest, ClampToEdge), 200.0, "nearest clamp 1.3");
    }

    #[test]
    fn samplers_pick_mag_min_and_mip_filters() {
        use FilterMode::*;
        let m = ramp();
        let uv = DVec2::new(0.3, 0.5);
        // rho = 4 * |du/dx|: lambda = log2(rho).
        let d = |lambda: f64| DVec2::new(2f64.powf(lambda) / 4.0, 0.0);
        let s = |mag, min, mip| SamplerSettings {
            mag_filter: mag,
            min_filter: min,
            mipmap_filter: mip,
            ..Default::default()
        };
        let f = |level, filter| m.filtered(level, uv, filter, WrapMode::Repeat, WrapMode::Repeat);
        // Magnified (lambda = -1): mag filter on level 0.
        let mag = m.sample(uv, d(-1.0), DVec2::ZERO, &s(Nearest, Linear, Linear));
        assert_eq!(mag, f(0, Nearest));
        assert_eq!(mag.x * 255.0, 40.0);
        let mag = m.sample(uv, d(-1.0), DVec2::ZERO, &s(Linear, Nearest, Nearest));
        assert_eq!(mag, f(0, Linear));
        // Minified (lambda = 0.25): min filter; linear mips blend 0 and 1,
        // nearest mips take floor(0.25 + 0.5) = level 0.
        let lin = m.sample(uv, d(0.25), DVec2::ZERO, &s(Linear, Nearest, Linear));
        let want = f(0, Nearest) * 0.75 + f(1, Nearest) * 0.25;
        assert!((lin - want).abs().max_element() < 1e-12, "{lin} != {want}");
        let near = m.sample(uv, d(0.25), DVec2::ZERO, &s(Linear, Nearest, Nearest));
        assert_eq!(near, f(0, Nearest));
        // lambda = 1.4 -> level 1; 1.6 -> level 2 (the last, 1 x 1).
        let near = m.sample(uv, d(1.4), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(1, Linear));
        let near = m.sample(uv, d(1.6), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(2, Linear));
        // Beyond the chain: the last level.
        let near = m.sample(uv, d(5.0), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(2, Linear));
        // Default settings: unchanged trilinear.
        let tri = m.sample(uv, d(0.5), DVec2::ZERO, &SamplerSettings::default());
        let want = f(0, Linear) * 0.5 + f(1, Linear) * 0.5;
        assert!((tri - want).abs().max_element() < 1e-12, "{tri} != {want}");
    }

    #[test]
    fn errors_name_the_problem() {
        let mut w = world(settings(0.1));
        assert!(matches!(
            render_reference(&mut w, 8, 8),
            Err(ReferenceError::NoCamera)
        ));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        let mut mesh = plane(1.0, 1);
        mesh.indices.push(0);
        w.spawn((Mesh::new(mesh), material(), Transform::default()));
        let e = render_reference(&mut w, 8, 8).unwrap_err();
        assert!(
            matches!(
                e,
                ReferenceError::Mesh {
                    source: MeshError::IndexCount(7),
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn sphere_and_plane_with_four_lights_at_320x240() {
        let mut w = world(settings(0.05));
        perspective_camera(
            &mut w,
            DVec3::new(0.0, 2.0, 5.0),
            DVec3::new(0.0, 0.5, 0.0),
            DVec3::Y,
        );
        w.spawn((
            Mesh::new(uv_sphere(1.0, 32, 16)),
            material(),
            Transform {
                translation: DVec3::new(0.0, 1.0, 0.0),
                rotation: DQuat::from_rotation_y(0.3),
                scale: DVec3::ONE,
            },
        ));
        w.spawn((Mesh::new(plane(10.0, 4)), material(), Transform::default()));
        w.spawn((
            Light::directional(Vec3::new(-0.3, -1.0, -0.2)),
            Transform::default(),
        ));
        w.spawn((
            Light {
                attenuation: Attenuation::INVERSE_SQUARE,
                diffuse: Vec3::splat(4.0),
                ..Light::point()
            },
            Transform::from_translation(DVec3::new(2.0, 2.0, 1.0)),
        ));
        w.spawn((
            Light::spot(Vec3::new(0.0, -1.0, -0.3), 25f32.to_radians(), 4.0),
            Transform::from_translation(DVec3::new(-1.5, 3.0, 1.0)),
        ));
        w.spawn((
            Light {
                range: Some(LightRange {
                    radius: 3.0,
                    window: RangeWindow::Hard,
                }),
                ..Light::point()
            },
            Transform::from_translation(DVec3::new(1.0, 0.5, 2.0)),
        ));
        let mut schedule = Schedule::default();
        schedule.add_systems(phong_core::transform::propagate_transforms);
        schedule.run(&mut w);
        let start = std::time::Instant::now();
        let img = render_reference(&mut w, 320, 240).unwrap();
        let elapsed = start.elapsed();
        eprintln!(
            "reference 320x240, sphere 32x16 + plane, 4 lights: {:?}, masked {:.3}",
            elapsed,
            img.masked_fraction()
        );
        assert!(
            img.color
                .iter()
                .flatten()
                .all(|c| c.is_finite() && (0.0..=1.0).contains(c))
        );
        let covered = img.covered.iter().filter(|&&c| c).count() as f64 / img.covered.len() as f64;
        assert!(covered > 0.5, "covered {covered}");
        let f = img.masked_fraction();
        assert!(f > 0.005 && f < 0.25, "masked fraction {f}");
        assert_eq!(img.to_srgb8().len(), 320 * 240 * 4);
        assert_eq!(img.mask_rgba8().len(), 320 * 240 * 4);
        if std::env::var_os("REFERENCE_PNG").is_some() {
            let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target");
            image::save_buffer(
                dir.join("reference.png"),
                &img.to_srgb8(),
                320,
                240,
                image::ColorType::Rgba8,
            )
            .unwrap();
            image::save_buffer(
                dir.join("reference_mask.png"),
                &img.mask_rgba8(),
                320,
                240,
                image::ColorType::Rgba8,
            )
            .unwrap();
        }
    }

    #[test]
    fn a_seam_of_duplicated_vertices_is_masked_even_where_triangles_share_a_vertex() {
        let mut w = world(settings(1.0));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        let white = [1.0, 1.0, 1.0, 1.0];
        let mesh = MeshData {
            positions: vec![
                [-1.0, 0.0, -1.0],
                [1.0, 0.0, -1.0],
                [1.0, 0.0, 1.0],
                [1.0, 0.0, 1.0],
                [-1.0, 0.0, 1.0],
            ],
            normals: vec![[0.0, 1.0, 0.0]; 5],
            uv0: vec![[0.0, 0.0]; 5],
            colors: Some(vec![
                white,
                white,
                [1.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 1.0, 1.0],
                white,
            ]),
            // Two triangles sharing only vertex 0; the diagonal 0-2 is a
            // colour seam (vertices 2 and 3 coincide).
            indices: vec![0, 2, 1, 0, 4, 3],
            ..MeshData::default()
        };
        w.spawn((
            Mesh::new(mesh),
            PhongMaterial {
                two_sided: true,
                ..material()
            },
            Transform::default(),
        ));
        let img = render(&mut w, 32, 32);
        // World (x, z) -> pixel: px = 8 x + 16, py = 8 z + 16.
        let (a, b) = (DVec2::new(8.0, 8.0), DVec2::new(24.0, 24.0));
        let mut near = 0;
        for y in 0..32u32 {
            for x in 0..32u32 {
                let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let i = (y * 32 + x) as usize;
                if distance_to_segment(p, a, b) <= 1.0 {
                    assert!(img.mask[i], "seam pixel {x},{y} masked");
                    near += 1;
                } else if distance_to_segment(p, a, b) > 2.0
                    && img.covered[i]
                    && p.x > 11.0
                    && p.x < 21.0
                    && p.y > 11.0
                    && p.y < 21.0
                {
                    assert!(!img.mask[i], "pixel {x},{y} away from the seam not masked");
                }
            }
        }
        assert!(near > 20);
    }

    #[test]
    fn a_pixel_centre_on_a_shared_edge_is_drawn_once() {
        // A blended quad whose diagonal passes exactly through pixel centres
        // (an unrotated camera keeps every coordinate exact): blending twice
        // there would darken the diagonal, missing it would leave a hole.
        let mut w = world(SceneSettings {
            ambient: Vec3::ONE,
            background: Vec3::splat(1.0),
            ..SceneSettings::default()
        });
        w.spawn((
            Camera {
                projection: Projection::Orthographic {
                    height: 4.0,
                    near: 0.1,
                    far: 100.0,
                },
                active: true,
            },
            Transform::from_translation(DVec3::new(0.0, 0.0, 10.0)),
        ));
        // Half a pixel (1/16 m) off the grid: corners at pixel centres.
        let o = 0.0625;
        let mesh = MeshData {
            positions: vec![
                [-1.0 + o, -1.0 + o, 0.0],
                [1.0 + o, -1.0 + o, 0.0],
                [-1.0 + o, 1.0 + o, 0.0],
                [1.0 + o, 1.0 + o, 0.0],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            uv0: vec![[0.0, 0.0]; 4],
            indices: vec![0, 1, 2, 1, 3, 2],
            ..MeshData::default()
        };
        w.spawn((
            Mesh::new(mesh),
            PhongMaterial {
                ambient: Vec3::ZERO,
                diffuse: Vec3::ZERO,
                specular: Vec3::ZERO,
                alpha: 0.5,
                alpha_mode: AlphaMode::Blend,
                ..PhongMaterial::default()
            },
            Transform::default(),
        ));
        let img = render(&mut w, 32, 32);
        for i in 0..img.color.len() {
            if img.covered[i] && !img.mask[i] {
                assert_close(img.color[i], DVec3::splat(0.5), 0.0, "blended once");
            }
        }
        // The shared edge runs from pixel centre (24.5, 23.5) to (8.5, 7.5):
        // x = y + 1. A pixel drawn twice or not at all would be masked.
        for y in 10..21 {
            let i = y * 32 + y + 1;
            assert!(img.covered[i] && !img.mask[i], "diagonal pixel {}", y + 1);
        }
    }

    /// Propagates transforms and renders with `method` forced (or not),
    /// with the (object, triangle) of each pixel.
    fn render_ids(
        world: &mut World,
        w: u32,
        h: u32,
        method: Option<ShadingMethod>,
    ) -> (ReferenceImage, Vec<(u32, u32)>) {
        let mut schedule = Schedule::default();
        schedule.add_systems(phong_core::transform::propagate_transforms);
        schedule.run(world);
        render_frame(world, w, h, method).unwrap()
    }

    fn shiny() -> PhongMaterial {
        PhongMaterial {
            shininess: 32.0,
            ..material()
        }
    }

    /// `(D, S)` of one point light without range or cone, by hand.
    fn point_sums(
        light: DVec3,
        (kc, kl, kq): (f64, f64, f64),
        p: DVec3,
        n: DVec3,
        v: DVec3,
        shininess: f64,
    ) -> (f64, f64) {
        let to = light - p;
        let dist = to.length();
        let l = to / dist;
        let att = 1.0 / (kc + kl * dist + kq * dist * dist);
        let ndl = n.dot(l);
        let r = 2.0 * ndl * n - l;
        let spec = if ndl > SPEC_GATE {
            r.dot(v).max(0.0).powf(shininess)
        } else {
            0.0
        };
        (att * ndl.max(0.0), att * spec)
    }

    #[test]
    fn flat_shading_is_constant_per_triangle_and_differs_from_phong() {
        let mut w = world(settings(0.1));
        perspective_camera(&mut w, DVec3::new(0.0, 1.0, 3.5), DVec3::ZERO, DVec3::Y);
        w.spawn((
            Mesh::new(uv_sphere(1.0, 12, 8)),
            shiny(),
            Transform {
                rotation: DQuat::from_rotation_y(0.2),
                ..Transform::default()
            },
        ));
        w.spawn((
            Light {
                attenuation: Attenuation {
                    constant: 1.0,
                    linear: 0.2,
                    quadratic: 0.05,
                },
                ..Light::point()
            },
            Transform::from_translation(DVec3::new(1.5, 2.0, 2.0)),
        ));
        w.spawn((
            Light::directional(Vec3::new(-0.3, -1.0, -0.2)),
            Transform::default(),
        ));
        let (iw, ih) = (128u32, 128u32);
        let (flat, ids) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Flat));
        let (phong, _) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Phong));
        let mut seen: HashMap<(u32, u32), (DVec3, u32)> = HashMap::new();
        let mut differ = 0;
        for (i, &id) in ids.iter().enumerate() {
            if !flat.covered[i] || flat.mask[i] {
                continue;
            }
            let c = DVec3::from(flat.color[i]);
            let e = seen.entry(id).or_insert((c, 0));
            assert_close(flat.color[i], e.0, 1e-12, "one value per triangle");
            e.1 += 1;
            if !phong.mask[i] && (c - DVec3::from(phong.color[i])).abs().max_element() > 0.02 {
                differ += 1;
            }
        }
        let multi = seen.values().filter(|(_, n)| *n >= 3).count();
        assert!(
            multi > 30,
            "triangles with several unmasked pixels: {multi}"
        );
        assert!(differ > 200, "flat differs from Phong at {differ} pixels");
        // Every pixel next to another triangle's pixel is masked.
        for y in 0..ih as usize {
            for x in 0..iw as usize - 1 {
                let (i, j) = (y * iw as usize + x, y * iw as usize + x + 1);
                if flat.covered[i] && flat.covered[j] && ids[i] != ids[j] {
                    assert!(flat.mask[i] && flat.mask[j], "flat edge at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn flat_shading_evaluates_the_first_vertex() {
        // One triangle, CCW seen from +Y; a point light near vertex 2 and
        // linear attenuation, so that every vertex sees a different value.
        let build = |indices: Vec<u32>| {
            let mut w = world(settings(0.1));
            ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
            let mesh = MeshData {
                positions: vec![[-1.0, 0.0, -1.0], [-1.0, 0.0, 1.0], [1.0, 0.0, -1.0]],
                // Tilted vertex normals: flat shading must not use them.
                normals: vec![[0.5, 1.0, 0.0], [0.0, 1.0, 0.5], [-0.5, 1.0, 0.0]],
                uv0: vec![[0.0, 0.0]; 3],
                indices,
                ..MeshData::default()
            };
            w.spawn((Mesh::new(mesh), shiny(), Transform::default()));
            w.spawn((
                Light {
                    attenuation: Attenuation {
                        constant: 1.0,
                        linear: 1.0,
                        quadratic: 0.0,
                    },
                    ..Light::point()
                },
                Transform::from_translation(DVec3::new(0.8, 0.7, -0.8)),
            ));
            render_ids(&mut w, 32, 32, Some(ShadingMethod::Flat)).0
        };
        let m = shiny();
        let light = DVec3::new(0.8, 0.7, -0.8);
        let at = |p: DVec3| {
            // Orthographic: V = -forward = +Y; N = the face normal +Y.
            let (dd, ss) = point_sums(light, (1.0, 1.0, 0.0), p, DVec3::Y, DVec3::Y, 32.0);
            d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss
        };
        let want0 = at(DVec3::new(-1.0, 0.0, -1.0));
        let want2 = at(DVec3::new(1.0, 0.0, -1.0));
        assert!((want0 - want2).abs().max_element() > 0.05);
        for (indices, want) in [(vec![0, 1, 2], want0), (vec![2, 0, 1], want2)] {
            let img = build(indices);
            let mut checked = 0;
            for i in 0..img.color.len() {
                if img.covered[i] && !img.mask[i] {
                    assert_close(img.color[i], want, 1e-12, "provoking vertex");
                    checked += 1;
                }
            }
            assert!(checked > 40, "{checked}");
        }
    }

    #[test]
    fn gouraud_misses_a_highlight_between_the_vertices() {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 6.0);
        w.spawn((Mesh::new(plane(4.0, 1)), shiny(), Transform::default()));
        let light = DVec3::new(0.0, 0.5, 0.0);
        w.spawn((Light::point(), Transform::from_translation(light)));
        let (gouraud, _) = render_ids(&mut w, 64, 64, Some(ShadingMethod::Gouraud));
        let (phong, _) = render_ids(&mut w, 64, 64, Some(ShadingMethod::Phong));
        let (g, p) = (
            DVec3::from(gouraud.pixel(32, 32)),
            DVec3::from(phong.pixel(32, 32)),
        );
        assert!(
            (g * 3.0).cmplt(p).all(),
            "Gouraud {g:?} is much darker than Phong {p:?}"
        );
        // All four corners see the same light: Gouraud is their value
        // everywhere.
        let m = shiny();
        let (dd, ss) = point_sums(
            light,
            (1.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 2.0),
            DVec3::Y,
            DVec3::Y,
            32.0,
        );
        let want = d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss;
        assert_close(gouraud.pixel(32, 32), want, 1e-12, "corner value");
        assert_close(gouraud.pixel(24, 40), want, 1e-12, "corner value");
    }

    #[test]
    fn gouraud_equals_phong_where_the_lighting_is_affine() {
        let mut w = world(SceneSettings {
            exposure: 0.9,
            ..settings(0.2)
        });
        perspective_camera(
            &mut w,
            DVec3::new(1.0, 3.0, 4.0),
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::Y,
        );
        let mut mesh = plane(4.0, 3);
        mesh.colors = Some(
            mesh.positions
                .iter()
                .map(|p| [0.5 + p[0] * 0.1, 0.7, 0.5 - p[2] * 0.1, 1.0])
                .collect(),
        );
        let tex = texture(4, 4, |x, y| {
            [40 * x as u8 + 60, 200, 50 * y as u8 + 30, 255]
        });
        w.spawn((
            Mesh::new(mesh),
            PhongMaterial {
                specular: Vec3::ZERO,
                emission: Vec3::new(0.05, 0.0, 0.1),
                diffuse_map: Some(TextureRef {
                    data: tex,
                    uv_set: 0,
                    transform: UvTransform::default(),
                    srgb: true,
                    sampler: Default::default(),
                }),
                ..material()
            },
            Transform::default(),
        ));
        w.spawn((
            Light {
                ambient: Vec3::splat(0.1),
                diffuse: Vec3::new(0.9, 0.8, 0.7),
                ..Light::directional(Vec3::new(0.3, -1.0, 0.5))
            },
            Transform::default(),
        ));
        let (gouraud, _) = render_ids(&mut w, 96, 96, Some(ShadingMethod::Gouraud));
        let (phong, _) = render_ids(&mut w, 96, 96, Some(ShadingMethod::Phong));
        let mut checked = 0;
        for i in 0..phong.color.len() {
            assert_eq!(gouraud.covered[i], phong.covered[i]);
            if phong.covered[i] && !phong.mask[i] && !gouraud.mask[i] {
                assert_close(
                    gouraud.color[i],
                    DVec3::from(phong.color[i]),
                    1e-12,
                    "affine",
                );
                checked += 1;
            }
        }
        assert!(checked > 2000, "{checked}");
    }

    #[test]
    fn gouraud_interpolates_vertex_sums_perspective_correctly() {
        let mut w = world(settings(0.1));
        let eye = DVec3::new(0.5, 2.0, 3.0);
        perspective_camera(&mut w, eye, DVec3::ZERO, DVec3::Y);
        let m = PhongMaterial {
            shininess: 3.0,
            ..material()
        };
        w.spawn((Mesh::new(plane(4.0, 1)), m.clone(), Transform::default()));
        let light = DVec3::new(0.3, 0.6, -0.4);
        let att = (0.5, 0.5, 0.25);
        w.spawn((
            Light {
                attenuation: Attenuation {
                    constant: att.0 as f32,
                    linear: att.1 as f32,
                    quadratic: att.2 as f32,
                },
                ..Light::point()
            },
            Transform::from_translation(light),
        ));
        let (iw, ih) = (64u32, 64u32);
        let (img, _) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Gouraud));
        let view = View::from_world(&mut w, iw, ih).unwrap();
        let corners = [
            DVec3::new(-2.0, 0.0, -2.0),
            DVec3::new(2.0, 0.0, -2.0),
            DVec3::new(-2.0, 0.0, 2.0),
            DVec3::new(2.0, 0.0, 2.0),
        ];
        let sums = corners.map(|p| point_sums(light, att, p, DVec3::Y, (eye - p).normalize(), 3.0));
        let inv = view.clip_from_relative.inverse();
        let mut checked = 0;
        for y in (0..ih).step_by(3) {
            for x in (0..iw).step_by(3) {
                let i = (y * iw + x) as usize;
                if !img.covered[i] || img.mask[i] {
                    continue;
                }
                let xn = 2.0 * (x as f64 + 0.5) / iw as f64 - 1.0;
                let yn = 1.0 - 2.0 * (y as f64 + 0.5) / ih as f64;
                let a = inv * DVec4::new(xn, yn, 1.0, 1.0);
                let b = inv * DVec4::new(xn, yn, 0.5, 1.0);
                let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
                let t = (-view.camera_position.y - a.y) / (b.y - a.y);
                let p = a + (b - a) * t + view.camera_position;
                // World barycentrics in triangle (0, 2, 1) or (1, 2, 3).
                let (u, v) = ((p.x + 2.0) / 4.0, (p.z + 2.0) / 4.0);
                let weights = if u + v <= 1.0 {
                    [1.0 - u - v, u, v, 0.0]
                } else {
                    [0.0, 1.0 - v, 1.0 - u, u + v - 1.0]
                };
                let (mut dd, mut ss) = (0.0, 0.0);
                for (wk, (dk, sk)) in weights.iter().zip(sums) {
                    dd += wk * dk;
                    ss += wk * sk;
                }
                let want = d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss;
                assert_close(img.color[i], want, 1e-9, "perspective-correct sums");
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn shading_override_and_per_object_shading_are_honoured() {
        let mut w = world(settings(0.1));
        perspective_camera(&mut w, DVec3::new(0.0, 0.5, 4.5), DVec3::ZERO, DVec3::Y);
        w.insert_resource(RenderSettings {
            shading: ShadingMethod::Gouraud,
            ..RenderSettings::default()
        });
        // Left sphere: its own Shading(Flat); right: the settings' Gouraud.
        let left = w
            .spawn((
                Mesh::new(uv_sphere(1.0, 12, 8)),
                shiny(),
                Shading(ShadingMethod::Flat),
                Transform::from_translation(DVec3::new(-1.5, 0.0, 0.0)),
            ))
            .id();
        w.spawn((
            Mesh::new(uv_sphere(1.0, 12, 8)),
            shiny(),
            Transform::from_translation(DVec3::new(1.5, 0.0, 0.0)),
        ));
        w.spawn((
            Light::point(),
            Transform::from_translation(DVec3::new(0.0, 1.5, 2.5)),
        ));
        let (iw, ih) = (192u32, 128u32);
        let forced = |w: &mut World, m: ShadingMethod| render_ids(w, iw, ih, Some(m)).0;
        let flat = forced(&mut w, ShadingMethod::Flat);
        let gouraud = forced(&mut w, ShadingMethod::Gouraud);
        let phong = forced(&mut w, ShadingMethod::Phong);
        let own = render_ids(&mut w, iw, ih, None).0;
        let (mut left_differs, mut right_differs) = (0, 0);
        for y in 0..ih {
            for x in 0..iw {
                let i = (y * iw + x) as usize;
                let (want, other) = if x < iw / 2 {
                    (&flat, &gouraud)
                } else {
                    (&gouraud, &phong)
                };
                assert_eq!(own.color[i], want.color[i], "pixel {x},{y}");
                assert_eq!(own.mask[i], want.mask[i], "mask {x},{y}");
                let dc = (DVec3::from(want.color[i]) - DVec3::from(other.color[i]))
                    .abs()
                    .max_element();
                if !want.mask[i] && !other.mask[i] && dc > 0.01 {
                    if x < iw / 2 {
                        left_differs += 1;
                    } else {
                        right_differs += 1;
                    }
                }
            }
        }
        assert!(
            left_differs > 50 && right_differs > 50,
            "{left_differs} {right_differs}"
        );
        // The settings' override beats both.
        w.resource_mut::<RenderSettings>().shading_override = Some(ShadingMethod::Phong);
        assert_eq!(render_ids(&mut w, iw, ih, None).0, phong);
        // Without settings or components: Phong.
        w.resource_mut::<RenderSettings>().shading_override = None;
        assert_ne!(render_ids(&mut w, iw, ih, None).0, phong);
        w.remove_resource::<RenderSettings>();
        w.entity_mut(left).remove::<Shading>();
        assert_eq!(render_ids(&mut w, iw, ih, None).0, phong);
        assert_eq!(render_reference(&mut w, iw, ih).unwrap(), phong);
    }

    #[test]
    fn gouraud_and_flat_light_two_sided_back_faces_with_the_back_side() {
        let build = |two_sided: bool, mirror: bool, method: ShadingMethod| {
            let mut w = world(settings(0.1));
            ortho_camera(&mut w, DVec3::new(0.0, -10.0, 0.0), DVec3::Z, 6.0);
            let scale = if mirror {
                DVec3::new(1.0, -1.0, 1.0)
            } else {
                DVec3::ONE
            };
            w.spawn((
                Mesh::new(plane(4.0, 2)),
                PhongMaterial {
                    two_sided,
                    ..material()
                },
                Transform {
                    scale,
                    ..Transform::default()
                },
            ));
            // Travels up: lights the underside.
            w.spawn((Light::directional(Vec3::Y), Transform::default()));
            render_ids(&mut w, 32, 32, Some(method)).0
        };
        let m = material();
        // N = -Y on the underside, L = -Y, V = -Y: diff = 1, spec = 1.
        let want = d(m.ambient) * A01 + d(m.diffuse) + d(m.specular);
        for method in [ShadingMethod::Gouraud, ShadingMethod::Flat] {
            assert!(build(false, false, method).covered.iter().all(|&c| !c));
            for img in [build(true, false, method), build(false, true, method)] {
                let mut checked = 0;
                for i in 0..img.color.len() {
                    if img.covered[i] && !img.mask[i] {
                        assert_close(img.color[i], want, 1e-12, "underside");
                        checked += 1;
                    }
                }
                assert!(checked > 50, "{method:?}: {checked}");
            }
        }
    }
}
