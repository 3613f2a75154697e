//! The on-disk lightmap cache: cache keys, the binary file format and
//! atomic file writes.
//!
//! Data path: the baker produces a [`BakeOutput`] for a [`BakeKey`] that it
//! computed with a [`KeyHasher`] over every input of the bake (geometry,
//! transforms, materials, lights, [`super::BakeSettings`] and
//! [`BAKER_VERSION`]). [`BakeCache::store`] [`encode`]s the output and
//! writes it atomically to `<dir>/<key hex>.lightmap`; on the next run the
//! same inputs give the same key, [`BakeCache::load`] [`decode`]s the file and
//! the runtime (`phong_core::lightmap`) uploads its layers instead of baking
//! again. A damaged, truncated, stale or mismatched file is never fatal: it
//! is reported with `log::warn!`, removed, and the caller rebakes.
//!
//! File layout (all integers little-endian; `len` is a `u64` element count):
//!
//! ```text
//! magic            8 bytes  "PHONGLM\x1a"
//! format version   u32      FORMAT_VERSION
//! baker version    u32      BAKER_VERSION
//! key              32 bytes
//! layers           len, then per layer: u8 0 (None) | u8 1, len, UTF-8 bytes
//! atlases          len, then per atlas:
//!                    width u32, height u32,
//!                    len, per layer: layer index u32, len (= w*h),
//!                                    RGBA16F texels as 4 x u16 bits
//!                    mask: u8 0 | u8 1, len (= w*h), RGBA8 texels,
//!                      then (with a mask) len (= w*h), per texel 4 x u16:
//!                      the Mixed light of each channel (index + 1, 0 none)
//! instances        len, then per instance:
//!                    object_hash 32 bytes, atlas u32, layer_mask u32,
//!                    len, uv as 2 x f32 bits,
//!                    remap: u8 0 | u8 1, len, u32 vertices, len, u32 indices
//! mixed            len, then per light: light_hash 32 bytes,
//!                    channel: u8 0 (None) | u8 1, u8 channel (0..=3)
//! stats            texels u64, shadow_rays u64, seconds f64 bits,
//!                    trace_seconds f64 bits,
//!                    triangles u64, len, occupancy as f64 bits
//! checksum         32 bytes: BLAKE3 of every byte before it
//! ```

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use half::f16;
use phong_core::files::write_atomic;

use super::{
    BAKER_VERSION, BakeKey, BakeOutput, BakeStats, BakedAtlas, BakedInstance, BakedLayer,
    MixedChannel,
};

/// First bytes of every cache file.
pub const MAGIC: [u8; 8] = *b"PHONGLM\x1a";

/// Version of the file layout above; bumped whenever it changes.
pub const FORMAT_VERSION: u32 = 3;

/// File name extension of cache files.
pub const EXTENSION: &str = "lightmap";

const HEADER_LEN: usize = MAGIC.len() + 4 + 4 + 32;
const CHECKSUM_LEN: usize = 32;

/// Errors of the lightmap cache. Every variant that concerns a file names it.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// Reading, writing, renaming or creating a file or directory failed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// The data is not a well-formed cache file (bad magic, checksum
    /// mismatch, truncation, inconsistent lengths or indices).
    #[error("{}corrupt lightmap cache data: {reason}", at(.path))]
    Corrupt {
        /// The file, when the data came from one.
        path: Option<PathBuf>,
        /// What is wrong, for the message.
        reason: String,
    },
    /// The file was written by another file format or baker version.
    #[error("{}lightmap cache {what} version is {found}, this build reads {expected}", at(.path))]
    Version {
        /// The file, when the data came from one.
        path: Option<PathBuf>,
        /// Which version: `"format"` or `"baker"`.
        what: &'static str,
        /// The version in the file.
        found: u32,
        /// The version this build writes and reads.
        expected: u32,
    },
    /// The file is well formed but holds the bake of another key (it was
    /// renamed or copied).
    #[error("{}: holds the bake for key {}, expected key {}", .path.display(), .found.hex(), .expected.hex())]
    KeyMismatch {
        /// The file.
        path: PathBuf,
        /// The key the file name (and the caller) asked for.
        expected: BakeKey,
        /// The key stored inside the file.
        found: BakeKey,
    },
}

fn at(path: &Option<PathBuf>) -> String {
    match path {
        Some(p) => format!("{}: ", p.display()),
        None => String::new(),
    }
}

impl CacheError {
    /// Attaches the file the data came from to a [`decode`] error.
    fn in_file(self, file: &Path) -> Self {
        match self {
            CacheError::Corrupt { path: None, reason } => CacheError::Corrupt {
                path: Some(file.to_path_buf()),
                reason,
            },
            CacheError::Version {
                path: None,
                what,
                found,
                expected,
            } => CacheError::Version {
                path: Some(file.to_path_buf()),
                what,
                found,
                expected,
            },
            other => other,
        }
    }
}

fn corrupt(reason: impl Into<String>) -> CacheError {
    CacheError::Corrupt {
        path: None,
        reason: reason.into(),
    }
}

// ---------------------------------------------------------------------------
// Key hashing
// ---------------------------------------------------------------------------

// One type tag byte precedes every item fed to a KeyHasher, so that values of
// different types (or a sequence and its elements fed one by one) never feed
// the same byte stream.
const TAG_U32: u8 = 1;
const TAG_U64: u8 = 2;
const TAG_F32: u8 = 3;
const TAG_F64: u8 = 4;
const TAG_BYTES: u8 = 5;
const TAG_STR: u8 = 6;
const TAG_F32S: u8 = 7;
const TAG_VEC3S: u8 = 8;
const TAG_VEC2S: u8 = 9;
const TAG_U32S: u8 = 10;
const TAG_BOOL: u8 = 11;

/// Bits hashed for an `f32`: `-0.0` is hashed as `0.0` and every NaN as the
/// one quiet NaN, so values that compare (or behave) the same hash the same.
fn canonical_f32(x: f32) -> u32 {
    if x == 0.0 {
        0
    } else if x.is_nan() {
        0x7fc0_0000
    } else {
        x.to_bits()
    }
}

/// As [`canonical_f32`], for `f64`.
fn canonical_f64(x: f64) -> u64 {
    if x == 0.0 {
        0
    } else if x.is_nan() {
        0x7ff8_0000_0000_0000
    } else {
        x.to_bits()
    }
}

/// Computes a [`BakeKey`] from typed values fed in a fixed order.
///
/// Every item is fed with a type tag; strings, byte strings and slices are
/// length-prefixed, so `("ab", "c")` and `("a", "bc")` hash differently;
/// floats are hashed by bit pattern after mapping `-0.0` to `0.0` and every
/// NaN to one pattern. The hasher starts with a domain string and
/// [`BAKER_VERSION`], so a new baker version invalidates every key. Feeding
/// methods return `&mut Self` for chaining.
#[derive(Clone, Debug)]
pub struct KeyHasher {
    hasher: blake3::Hasher,
}

impl KeyHasher {
    /// A hasher for keys of one kind (`domain`, e.g. `"phong.bake"` or
    /// `"phong.bake.object"`); already fed the domain and [`BAKER_VERSION`].
    pub fn new(domain: &str) -> Self {
        let mut h = Self {
            hasher: blake3::Hasher::new(),
        };
        h.hasher.update(b"phong-engine key\0");
        h.str(domain);
        h.u32(BAKER_VERSION);
        h
    }

    fn tag(&mut self, tag: u8) {
        self.hasher.update(&[tag]);
    }

    fn seq(&mut self, tag: u8, len: usize) {
        self.tag(tag);
        self.hasher.update(&(len as u64).to_le_bytes());
    }

    /// Feeds fixed-size words through a stack buffer (one `update` per
    /// kilobyte rather than per word).
    fn words<const N: usize>(&mut self, words: impl Iterator<Item = [u8; N]>) {
        let mut buf = [0u8; 1024];
        let mut n = 0;
        for w in words {
            if n + N > buf.len() {
                self.hasher.update(&buf[..n]);
                n = 0;
            }
            buf[n..n + N].copy_from_slice(&w);
            n += N;
        }
        self.hasher.update(&buf[..n]);
    }

    /// Feeds a `bool`.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.tag(TAG_BOOL);
        self.hasher.update(&[u8::from(v)]);
        self
    }

    /// Feeds a `u32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.tag(TAG_U32);
        self.hasher.update(&v.to_le_bytes());
        self
    }

    /// Feeds a `u64`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.tag(TAG_U64);
        self.hasher.update(&v.to_le_bytes());
        self
    }

    /// Feeds an `f32` (canonical bits: `-0.0` as `0.0`, one NaN).
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.tag(TAG_F32);
        self.hasher.update(&canonical_f32(v).to_le_bytes());
        self
    }

    /// Feeds an `f64` (canonical bits: `-0.0` as `0.0`, one NaN).
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.tag(TAG_F64);
        self.hasher.update(&canonical_f64(v).to_le_bytes());
        self
    }

    /// Feeds a byte string, length-prefixed.
    pub fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.seq(TAG_BYTES, v.len());
        self.hasher.update(v);
        self
    }

    /// Feeds a string (its UTF-8 bytes), length-prefixed.
    pub fn str(&mut self, v: &str) -> &mut Self {
        self.seq(TAG_STR, v.len());
        self.hasher.update(v.as_bytes());
        self
    }

    /// Feeds a slice of `f32`, length-prefixed, each canonical.
    pub fn f32s(&mut self, v: &[f32]) -> &mut Self {
        self.seq(TAG_F32S, v.len());
        self.words(v.iter().map(|&x| canonical_f32(x).to_le_bytes()));
        self
    }

    /// Feeds a slice of 3-vectors, prefixed with the number of vectors,
    /// each component canonical.
    pub fn vec3s(&mut self, v: &[[f32; 3]]) -> &mut Self {
        self.seq(TAG_VEC3S, v.len());
        self.words(v.iter().flatten().map(|&x| canonical_f32(x).to_le_bytes()));
        self
    }

    /// Feeds a slice of 2-vectors, prefixed with the number of vectors,
    /// each component canonical.
    pub fn vec2s(&mut self, v: &[[f32; 2]]) -> &mut Self {
        self.seq(TAG_VEC2S, v.len());
        self.words(v.iter().flatten().map(|&x| canonical_f32(x).to_le_bytes()));
        self
    }

    /// Feeds a slice of `u32` (e.g. triangle indices), length-prefixed.
    pub fn u32s(&mut self, v: &[u32]) -> &mut Self {
        self.seq(TAG_U32S, v.len());
        self.words(v.iter().map(|&x| x.to_le_bytes()));
        self
    }

    /// The 256-bit hash of everything fed so far (the hasher can go on).
    pub fn finish(&self) -> [u8; 32] {
        *self.hasher.finalize().as_bytes()
    }

    /// [`Self::finish`] as a [`BakeKey`].
    pub fn finish_key(&self) -> BakeKey {
        BakeKey(self.finish())
    }
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

fn put_u32(w: &mut Vec<u8>, v: u32) {
    w.extend_from_slice(&v.to_le_bytes());
}

fn put_u64(w: &mut Vec<u8>, v: u64) {
    w.extend_from_slice(&v.to_le_bytes());
}

fn put_len(w: &mut Vec<u8>, len: usize) {
    put_u64(w, len as u64);
}

fn put_u32s(w: &mut Vec<u8>, v: &[u32]) {
    put_len(w, v.len());
    for &x in v {
        put_u32(w, x);
    }
}

/// Rough size of the encoding, to reserve the buffer once.
fn encoded_len_hint(out: &BakeOutput) -> usize {
    let mut n = HEADER_LEN + CHECKSUM_LEN + 256;
    n += out
        .layers
        .iter()
        .map(|l| 9 + l.as_ref().map_or(0, String::len))
        .sum::<usize>();
    for a in &out.atlases {
        n += 17 + a.mask.as_ref().map_or(0, |m| 8 + 4 * m.len());
        n += a.mask_lights.as_ref().map_or(0, |m| 8 + 8 * m.len());
        n += a
            .layers
            .iter()
            .map(|l| 12 + 8 * l.texels.len())
            .sum::<usize>();
    }
    for i in &out.instances {
        n += 49 + 8 * i.uv.len();
        n += i
            .remap
            .as_ref()
            .map_or(0, |(v, t)| 16 + 4 * (v.len() + t.len()));
    }
    n + 34 * out.mixed.len() + 8 * out.stats.occupancy.len()
}

/// Encodes a bake as the cache file's bytes (layout in the module docs),
/// checksum included.
///
/// The output is written as given; [`decode`] checks its consistency
/// (indices in range, texel counts matching sizes), so an inconsistent
/// [`BakeOutput`] encodes but does not decode.
pub fn encode(out: &BakeOutput) -> Vec<u8> {
    let mut w = Vec::with_capacity(encoded_len_hint(out));
    w.extend_from_slice(&MAGIC);
    put_u32(&mut w, FORMAT_VERSION);
    put_u32(&mut w, BAKER_VERSION);
    w.extend_from_slice(&out.key.0);

    put_len(&mut w, out.layers.len());
    for name in &out.layers {
        match name {
            None => w.push(0),
            Some(s) => {
                w.push(1);
                put_len(&mut w, s.len());
                w.extend_from_slice(s.as_bytes());
            }
        }
    }

    put_len(&mut w, out.atlases.len());
    for atlas in &out.atlases {
        encode_atlas(&mut w, atlas);
    }

    put_len(&mut w, out.instances.len());
    for inst in &out.instances {
        encode_instance(&mut w, inst);
    }

    put_len(&mut w, out.mixed.len());
    for m in &out.mixed {
        w.extend_from_slice(&m.light_hash);
        match m.channel {
            None => w.push(0),
            Some(c) => {
                w.push(1);
                w.push(c);
            }
        }
    }

    encode_stats(&mut w, &out.stats);

    let sum = blake3::hash(&w);
    w.extend_from_slice(sum.as_bytes());
    w
}

/// One atlas: size, layers, then the optional mask and its light indices.
fn encode_atlas(w: &mut Vec<u8>, atlas: &BakedAtlas) {
    put_u32(w, atlas.size[0]);
    put_u32(w, atlas.size[1]);
    put_len(w, atlas.layers.len());
    for layer in &atlas.layers {
        put_u32(w, layer.layer);
        put_len(w, layer.texels.len());
        for t in &layer.texels {
            for c in t {
                w.extend_from_slice(&c.to_bits().to_le_bytes());
            }
        }
    }
    match &atlas.mask {
        None => w.push(0),
        Some(mask) => {
            w.push(1);
            put_len(w, mask.len());
            for t in mask {
                w.extend_from_slice(t);
            }
            let none = vec![[0u16; 4]; mask.len()];
            let lights = atlas.mask_lights.as_ref().unwrap_or(&none);
            put_len(w, lights.len());
            for t in lights {
                for id in t {
                    w.extend_from_slice(&id.to_le_bytes());
                }
            }
        }
    }
}

/// One instance: object hash, atlas, layer mask, UVs, optional remap.
fn encode_instance(w: &mut Vec<u8>, inst: &BakedInstance) {
    w.extend_from_slice(&inst.object_hash);
    put_u32(w, inst.atlas);
    put_u32(w, inst.layer_mask);
    put_len(w, inst.uv.len());
    for uv in &inst.uv {
        put_u32(w, uv[0].to_bits());
        put_u32(w, uv[1].to_bits());
    }
    match &inst.remap {
        None => w.push(0),
        Some((vertices, indices)) => {
            w.push(1);
            put_u32s(w, vertices);
            put_u32s(w, indices);
        }
    }
}

/// The stats block.
fn encode_stats(w: &mut Vec<u8>, s: &BakeStats) {
    put_u64(w, s.texels);
    put_u64(w, s.shadow_rays);
    put_u64(w, s.seconds.to_bits());
    put_u64(w, s.trace_seconds.to_bits());
    put_u64(w, s.triangles);
    put_len(w, s.occupancy.len());
    for &o in &s.occupancy {
        put_u64(w, o.to_bits());
    }
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

/// A bounds-checked cursor over the bytes between the header's magic and
/// the checksum. Every read checks the remaining length first.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CacheError> {
        if n > self.remaining() {
            return Err(corrupt(format!(
                "data ends at byte {} while reading {what} (needs {n} bytes, {} left)",
                self.pos,
                self.remaining()
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CacheError> {
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn u8(&mut self, what: &str) -> Result<u8, CacheError> {
        Ok(self.array::<1>(what)?[0])
    }

    fn u32(&mut self, what: &str) -> Result<u32, CacheError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    fn u64(&mut self, what: &str) -> Result<u64, CacheError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    fn f64(&mut self, what: &str) -> Result<f64, CacheError> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    /// An option tag: 0 (None) or 1 (Some).
    fn flag(&mut self, what: &str) -> Result<bool, CacheError> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            t => Err(corrupt(format!(
                "{what}: option tag {t} at byte {} (expected 0 or 1)",
                self.pos - 1
            ))),
        }
    }

    /// Checks that `n` elements of at least `min_size` bytes each can still
    /// be in the data, before anything is allocated for them.
    fn check_len(&self, n: u64, min_size: usize, what: &str) -> Result<usize, CacheError> {
        let max = (self.remaining() / min_size.max(1)) as u64;
        if n > max {
            return Err(corrupt(format!(
                "{what}: count {n} at byte {} exceeds what the remaining {} bytes can hold",
                self.pos.saturating_sub(8),
                self.remaining()
            )));
        }
        // n <= remaining bytes, so it fits in usize.
        Ok(n as usize)
    }

    /// A `u64` element count, checked with [`Self::check_len`].
    fn count(&mut self, min_size: usize, what: &str) -> Result<usize, CacheError> {
        let n = self.u64(what)?;
        self.check_len(n, min_size, what)
    }

    fn u32s(&mut self, what: &str) -> Result<Vec<u32>, CacheError> {
        let n = self.count(4, what)?;
        let bytes = self.take(n * 4, what)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// A texel count that must equal `expected`, checked against the data.
    fn texel_count(
        &mut self,
        expected: u64,
        texel_size: usize,
        what: &str,
    ) -> Result<usize, CacheError> {
        let n = self.u64(what)?;
        if n != expected {
            return Err(corrupt(format!(
                "{what}: {n} texels, the atlas size needs {expected}"
            )));
        }
        self.check_len(n, texel_size, what)
    }
}

// Smallest encoded size of each element, for the length checks.
const MIN_LAYER_NAME: usize = 1;
const MIN_ATLAS: usize = 4 + 4 + 8 + 1;
const MIN_BAKED_LAYER: usize = 4 + 8;
const MIN_INSTANCE: usize = 32 + 4 + 4 + 8 + 1;
const MIN_MIXED: usize = 32 + 1;

/// Decodes a cache file's bytes into the bake they hold.
///
/// Checks, in order: the magic bytes, the format and baker versions, the
/// trailing checksum, then the structure: every length against the bytes
/// left (before allocating), texel counts against `width * height`, layer
/// indices (`< layers.len()`, unique per atlas), layer masks, atlas indices,
/// remaps (as many UVs as output vertices, whole triangles, indices in
/// range), mask channels (`<= 3`), and that no bytes are left over. Never
/// panics; any failure is an `Err` (`Corrupt` or `Version`, without a path).
pub fn decode(bytes: &[u8]) -> Result<BakeOutput, CacheError> {
    let mut r = open_checked(bytes)?;
    let key = BakeKey(r.array("key")?);
    let layers = decode_layer_names(&mut r)?;

    let n_atlases = r.count(MIN_ATLAS, "atlases")?;
    let mut atlases = Vec::with_capacity(n_atlases);
    for a in 0..n_atlases {
        atlases.push(decode_atlas(&mut r, a, layers.len())?);
    }

    let n_instances = r.count(MIN_INSTANCE, "instances")?;
    let mut instances = Vec::with_capacity(n_instances);
    for i in 0..n_instances {
        instances.push(decode_instance(&mut r, i, layers.len(), atlases.len())?);
    }

    let mixed = decode_mixed(&mut r)?;
    let stats = decode_stats(&mut r)?;

    if r.remaining() != 0 {
        return Err(corrupt(format!(
            "{} unexpected bytes after the stats",
            r.remaining()
        )));
    }
    check_mask_lights(&atlases, mixed.len())?;

    Ok(BakeOutput {
        key,
        layers,
        atlases,
        instances,
        mixed,
        stats,
    })
}

/// Checks the magic bytes, the format and baker versions and the trailing
/// checksum, in that order; a reader over the body, at the key.
fn open_checked(bytes: &[u8]) -> Result<Reader<'_>, CacheError> {
    if bytes.len() < MAGIC.len() {
        return Err(if MAGIC.starts_with(bytes) {
            corrupt(format!("truncated: {} bytes", bytes.len()))
        } else {
            corrupt("not a lightmap cache file (bad magic bytes)")
        });
    }
    if bytes[..MAGIC.len()] != MAGIC {
        return Err(corrupt("not a lightmap cache file (bad magic bytes)"));
    }
    if bytes.len() < HEADER_LEN + CHECKSUM_LEN {
        return Err(corrupt(format!(
            "truncated: {} bytes, shorter than the header and checksum",
            bytes.len()
        )));
    }
    let (body, sum) = bytes.split_at(bytes.len() - CHECKSUM_LEN);
    let mut r = Reader {
        buf: body,
        pos: MAGIC.len(),
    };
    let format = r.u32("format version")?;
    if format != FORMAT_VERSION {
        return Err(CacheError::Version {
            path: None,
            what: "format",
            found: format,
            expected: FORMAT_VERSION,
        });
    }
    let baker = r.u32("baker version")?;
    if baker != BAKER_VERSION {
        return Err(CacheError::Version {
            path: None,
            what: "baker",
            found: baker,
            expected: BAKER_VERSION,
        });
    }
    if blake3::hash(body).as_bytes()[..] != *sum {
        return Err(corrupt(
            "checksum mismatch (the file is damaged or truncated)",
        ));
    }
    Ok(r)
}

/// The layer names (`None` for the base layer).
fn decode_layer_names(r: &mut Reader<'_>) -> Result<Vec<Option<String>>, CacheError> {
    let n_layers = r.count(MIN_LAYER_NAME, "layer names")?;
    let mut layers = Vec::with_capacity(n_layers);
    for _ in 0..n_layers {
        if r.flag("layer name")? {
            let len = r.count(1, "layer name")?;
            let s = r.take(len, "layer name")?;
            let s = std::str::from_utf8(s)
                .map_err(|e| corrupt(format!("layer {} name is not UTF-8: {e}", layers.len())))?;
            layers.push(Some(s.to_owned()));
        } else {
            layers.push(None);
        }
    }
    Ok(layers)
}

/// The Mixed lights and their mask channels (`<= 3`).
fn decode_mixed(r: &mut Reader<'_>) -> Result<Vec<MixedChannel>, CacheError> {
    let n_mixed = r.count(MIN_MIXED, "mixed lights")?;
    let mut mixed = Vec::with_capacity(n_mixed);
    for m in 0..n_mixed {
        let light_hash = r.array("mixed light hash")?;
        let channel = if r.flag("mixed light channel")? {
            let c = r.u8("mixed light channel")?;
            if c > 3 {
                return Err(corrupt(format!(
                    "mixed light {m}: mask channel {c} (expected 0..=3)"
                )));
            }
            Some(c)
        } else {
            None
        };
        mixed.push(MixedChannel {
            light_hash,
            channel,
        });
    }
    Ok(mixed)
}

/// The stats block.
fn decode_stats(r: &mut Reader<'_>) -> Result<BakeStats, CacheError> {
    let texels = r.u64("stats.texels")?;
    let shadow_rays = r.u64("stats.shadow_rays")?;
    let seconds = r.f64("stats.seconds")?;
    let trace_seconds = r.f64("stats.trace_seconds")?;
    let triangles = r.u64("stats.triangles")?;
    let n_occ = r.count(8, "stats.occupancy")?;
    let occupancy = r
        .take(n_occ * 8, "stats.occupancy")?
        .chunks_exact(8)
        .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))))
        .collect();
    Ok(BakeStats {
        texels,
        shadow_rays,
        seconds,
        trace_seconds,
        triangles,
        occupancy,
    })
}

/// Checks that every atlas's mask names only Mixed lights that exist.
fn check_mask_lights(atlases: &[BakedAtlas], n_mixed: usize) -> Result<(), CacheError> {
    for (a, atlas) in atlases.iter().enumerate() {
        let worst = atlas.mask_lights.iter().flatten().flatten().max().copied();
        if let Some(id) = worst.filter(|&id| id as usize > n_mixed) {
            return Err(corrupt(format!(
                "atlas {a}: mask names Mixed light {id} of {n_mixed}"
            )));
        }
    }
    Ok(())
}

fn decode_atlas(r: &mut Reader<'_>, a: usize, n_layers: usize) -> Result<BakedAtlas, CacheError> {
    let size = [r.u32("atlas width")?, r.u32("atlas height")?];
    // u32 * u32 always fits in u64.
    let texel_count = u64::from(size[0]) * u64::from(size[1]);
    let what = format!("atlas {a}");
    let n = r.count(MIN_BAKED_LAYER, &format!("{what} layers"))?;
    let mut seen = vec![false; n_layers];
    let mut baked = Vec::with_capacity(n);
    for _ in 0..n {
        let layer = r.u32(&format!("{what} layer index"))?;
        match seen.get_mut(layer as usize) {
            None => {
                return Err(corrupt(format!(
                    "{what}: layer index {layer} out of range ({n_layers} layers)"
                )));
            }
            Some(true) => {
                return Err(corrupt(format!("{what}: layer {layer} appears twice")));
            }
            Some(s) => *s = true,
        }
        let lw = format!("{what} layer {layer}");
        let count = r.texel_count(texel_count, 8, &lw)?;
        let texels = r
            .take(count * 8, &lw)?
            .chunks_exact(8)
            .map(|c| {
                let h = |i: usize| f16::from_bits(u16::from_le_bytes([c[2 * i], c[2 * i + 1]]));
                [h(0), h(1), h(2), h(3)]
            })
            .collect();
        baked.push(BakedLayer { layer, texels });
    }
    let (mask, mask_lights) = if r.flag(&format!("{what} mask"))? {
        let mw = format!("{what} mask");
        let count = r.texel_count(texel_count, 4, &mw)?;
        let mask = r
            .take(count * 4, &mw)?
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect();
        let lw = format!("{what} mask lights");
        let count = r.texel_count(texel_count, 8, &lw)?;
        let lights = r
            .take(count * 8, &lw)?
            .chunks_exact(8)
            .map(|c| {
                let id = |i: usize| u16::from_le_bytes([c[2 * i], c[2 * i + 1]]);
                [id(0), id(1), id(2), id(3)]
            })
            .collect();
        (Some(mask), Some(lights))
    } else {
        (None, None)
    };
    Ok(BakedAtlas {
        size,
        layers: baked,
        mask,
        mask_lights,
    })
}

fn decode_instance(
    r: &mut Reader<'_>,
    i: usize,
    n_layers: usize,
    n_atlases: usize,
) -> Result<BakedInstance, CacheError> {
    let what = format!("instance {i}");
    let object_hash = r.array(&format!("{what} object hash"))?;
    let atlas = r.u32(&format!("{what} atlas"))?;
    if atlas as usize >= n_atlases {
        return Err(corrupt(format!(
            "{what}: atlas index {atlas} out of range ({n_atlases} atlases)"
        )));
    }
    let layer_mask = r.u32(&format!("{what} layer mask"))?;
    if n_layers < 32 && layer_mask >> n_layers != 0 {
        return Err(corrupt(format!(
            "{what}: layer mask {layer_mask:#x} names layers beyond the {n_layers} that exist"
        )));
    }
    let uw = format!("{what} uv");
    let n_uv = r.count(8, &uw)?;
    let uv: Vec<[f32; 2]> = r
        .take(n_uv * 8, &uw)?
        .chunks_exact(8)
        .map(|c| {
            [
                f32::from_bits(u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                f32::from_bits(u32::from_le_bytes([c[4], c[5], c[6], c[7]])),
            ]
        })
        .collect();
    let remap = if r.flag(&format!("{what} remap"))? {
        let vertices = r.u32s(&format!("{what} remap vertices"))?;
        let indices = r.u32s(&format!("{what} remap indices"))?;
        if vertices.len() != uv.len() {
            return Err(corrupt(format!(
                "{what}: {} UVs but the remap has {} output vertices",
                uv.len(),
                vertices.len()
            )));
        }
        if indices.len() % 3 != 0 {
            return Err(corrupt(format!(
                "{what}: remap has {} indices, not whole triangles",
                indices.len()
            )));
        }
        if let Some(bad) = indices.iter().find(|&&x| x as usize >= vertices.len()) {
            return Err(corrupt(format!(
                "{what}: remap index {bad} out of range ({} vertices)",
                vertices.len()
            )));
        }
        Some((vertices, indices))
    } else {
        None
    };
    Ok(BakedInstance {
        object_hash,
        atlas,
        layer_mask,
        uv,
        remap,
    })
}

// ---------------------------------------------------------------------------
// The cache directory (files written with `phong_core::files::write_atomic`)
// ---------------------------------------------------------------------------

/// A directory of cache files, one `<key hex>.lightmap` per bake.
#[derive(Clone, Debug)]
pub struct BakeCache {
    dir: PathBuf,
}

impl BakeCache {
    /// A cache in `dir` (created by the first [`Self::store`]).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The cache directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file that holds the bake of `key`: `<dir>/<key hex>.lightmap`.
    pub fn path_for(&self, key: &BakeKey) -> PathBuf {
        self.dir.join(format!("{}.{EXTENSION}", key.hex()))
    }

    /// The cached bake of `key`, or `Ok(None)` when the caller has to bake.
    ///
    /// A missing file is `Ok(None)` silently. A file that cannot be read is
    /// `Ok(None)` with a warning (it is left in place: the error may be
    /// transient, and the next [`Self::store`] replaces it). A file that is
    /// corrupt, truncated, of another format or baker version, or holds
    /// another key is `Ok(None)` with a `log::warn!` naming the file and the
    /// reason, and is removed (removal errors are ignored). A bad cache file
    /// is never fatal; this returns no `Err` at present.
    pub fn load(&self, key: &BakeKey) -> Result<Option<BakeOutput>, CacheError> {
        let path = self.path_for(key);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                let err = CacheError::Io { path, source };
                log::warn!("cannot read lightmap cache file {err}; rebaking");
                return Ok(None);
            }
        };
        let err = match decode(&bytes) {
            Ok(out) if out.key == *key => return Ok(Some(out)),
            Ok(out) => CacheError::KeyMismatch {
                path: path.clone(),
                expected: *key,
                found: out.key,
            },
            Err(e) => e.in_file(&path),
        };
        log::warn!("discarding lightmap cache file {err}; removing it and rebaking");
        let _ = fs::remove_file(&path);
        Ok(None)
    }

    /// Stores `out` under its key (replacing any earlier file atomically)
    /// and returns the file's path. Creates the directory when needed.
    pub fn store(&self, out: &BakeOutput) -> Result<PathBuf, CacheError> {
        fs::create_dir_all(&self.dir).map_err(|source| CacheError::Io {
            path: self.dir.clone(),
            source,
        })?;
        let path = self.path_for(&out.key);
        write_atomic(&path, &encode(out)).map_err(|source| CacheError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::{Duration, Instant};

    // -- helpers ------------------------------------------------------------

    /// A unique temporary directory, removed on drop.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(name: &str) -> Self {
            static N: AtomicU64 = AtomicU64::new(0);
            let n = N.fetch_add(1, Ordering::Relaxed);
            let dir = std::env::temp_dir().join(format!(
                "phong-bake-cache-{name}-{}-{n}",
                std::process::id()
            ));
            let _ = fs::remove_dir_all(&dir);
            Self(dir)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn dir_entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// Captures this thread's warnings (when no other logger was installed
    /// first in this test binary).
    struct Capture;

    thread_local! {
        static WARNINGS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
    }

    impl log::Log for Capture {
        fn enabled(&self, m: &log::Metadata) -> bool {
            m.level() <= log::Level::Warn
        }
        fn log(&self, record: &log::Record) {
            if self.enabled(record.metadata()) {
                WARNINGS.with(|w| w.borrow_mut().push(record.args().to_string()));
            }
        }
        fn flush(&self) {}
    }

    static CAPTURE: Capture = Capture;

    /// Installs the capturing logger; false when another one was first.
    fn capture_warnings() -> bool {
        static INSTALLED: OnceLock<bool> = OnceLock::new();
        let ok = *INSTALLED.get_or_init(|| {
            let ok = log::set_logger(&CAPTURE).is_ok();
            if ok {
                log::set_max_level(log::LevelFilter::Warn);
            }
            ok
        });
        WARNINGS.with(|w| w.borrow_mut().clear());
        ok
    }

    fn take_warnings() -> Vec<String> {
        WARNINGS.with(|w| std::mem::take(&mut *w.borrow_mut()))
    }

    /// Loads `key` expecting a discarded file: Ok(None), the file removed,
    /// and (when capturing works) one warning naming the file and `reason`.
    fn expect_discarded(cache: &BakeCache, key: &BakeKey, reason: &str) {
        let capturing = capture_warnings();
        let path = cache.path_for(key);
        assert!(path.exists());
        assert_eq!(cache.load(key).unwrap(), None);
        assert!(!path.exists(), "the bad file must be removed");
        if capturing {
            let w = take_warnings();
            assert_eq!(w.len(), 1, "{w:?}");
            assert!(w[0].contains(&path.display().to_string()), "{}", w[0]);
            assert!(w[0].contains(reason), "{} lacks {reason:?}", w[0]);
        }
    }

    fn h(v: &[f32]) -> [f16; 4] {
        [
            f16::from_f32(v[0]),
            f16::from_f32(v[1]),
            f16::from_f32(v[2]),
            f16::from_f32(v[3]),
        ]
    }

    /// Two atlases (one with a mask, HDR values and -0.0), three layers,
    /// instances with and without remap, a demoted Mixed light.
    fn sample() -> BakeOutput {
        let key = KeyHasher::new("test").str("sample").finish_key();
        let a0_base: Vec<[f16; 4]> = (0..12)
            .map(|i| {
                h(&[
                    i as f32 * 0.75,
                    3.5,
                    -0.0,
                    if i % 3 == 0 { 0.0 } else { 1.0 },
                ])
            })
            .collect();
        let a0_lamp: Vec<[f16; 4]> = (0..12)
            .map(|i| h(&[0.0, i as f32 * 10.0, 1.0, 1.0]))
            .collect();
        let a1_base: Vec<[f16; 4]> = (0..4).map(|i| h(&[1.0, 2.0, 65504.0, i as f32])).collect();
        BakeOutput {
            key,
            layers: vec![None, Some("hall".into()), Some("lamp ü".into())],
            atlases: vec![
                BakedAtlas {
                    size: [4, 3],
                    layers: vec![
                        BakedLayer {
                            layer: 0,
                            texels: a0_base,
                        },
                        BakedLayer {
                            layer: 2,
                            texels: a0_lamp,
                        },
                    ],
                    mask: Some((0..12).map(|i| [i as u8 * 20, 255, 0, 7]).collect()),
                    mask_lights: Some((0..12).map(|i| [1, 0, (i % 2) as u16, 0]).collect()),
                },
                BakedAtlas {
                    size: [2, 2],
                    layers: vec![BakedLayer {
                        layer: 0,
                        texels: a1_base,
                    }],
                    mask: None,
                    mask_lights: None,
                },
            ],
            instances: vec![
                BakedInstance {
                    object_hash: [7; 32],
                    atlas: 0,
                    layer_mask: 0b101,
                    uv: vec![[0.125, 0.5], [0.75, -0.0], [1.0, 0.25]],
                    remap: None,
                },
                BakedInstance {
                    object_hash: [9; 32],
                    atlas: 1,
                    layer_mask: 0b001,
                    uv: vec![[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]],
                    remap: Some((vec![0, 1, 2, 1], vec![0, 1, 2, 2, 3, 0])),
                },
            ],
            mixed: vec![
                MixedChannel {
                    light_hash: [1; 32],
                    channel: Some(0),
                },
                MixedChannel {
                    light_hash: [2; 32],
                    channel: Some(3),
                },
                MixedChannel {
                    light_hash: [3; 32],
                    channel: None,
                },
            ],
            stats: BakeStats {
                texels: 16,
                shadow_rays: 1234,
                seconds: 0.0625,
                trace_seconds: 0.03125,
                triangles: 4,
                occupancy: vec![0.75, 1.0],
            },
        }
    }

    /// A small output, for the exhaustive truncation and flip loops.
    fn small() -> BakeOutput {
        BakeOutput {
            key: BakeKey([0xab; 32]),
            layers: vec![None, Some("g".into())],
            atlases: vec![BakedAtlas {
                size: [2, 1],
                layers: vec![BakedLayer {
                    layer: 1,
                    texels: vec![h(&[2.0, -0.0, 0.5, 1.0]), h(&[0.0; 4])],
                }],
                mask: Some(vec![[255, 0, 0, 0], [0, 0, 0, 0]]),
                mask_lights: Some(vec![[1, 0, 0, 0], [0, 0, 0, 0]]),
            }],
            instances: vec![BakedInstance {
                object_hash: [5; 32],
                atlas: 0,
                layer_mask: 0b10,
                uv: vec![[0.25, 0.5]; 3],
                remap: Some((vec![0, 1, 2], vec![0, 1, 2])),
            }],
            mixed: vec![MixedChannel {
                light_hash: [6; 32],
                channel: None,
            }],
            stats: BakeStats::default(),
        }
    }

    /// Replaces the trailing checksum, so that structural checks are reached.
    fn reseal(bytes: &mut Vec<u8>) {
        bytes.truncate(bytes.len() - CHECKSUM_LEN);
        let sum = blake3::hash(bytes);
        bytes.extend_from_slice(sum.as_bytes());
    }

    fn reason(e: CacheError) -> String {
        match e {
            CacheError::Corrupt { reason, .. } => reason,
            other => panic!("expected Corrupt, got {other:?}"),
        }
    }

    fn texel_bits(out: &BakeOutput) -> Vec<u16> {
        out.atlases
            .iter()
            .flat_map(|a| &a.layers)
            .flat_map(|l| &l.texels)
            .flatten()
            .map(|x| x.to_bits())
            .collect()
    }

    fn uv_bits(out: &BakeOutput) -> Vec<u32> {
        out.instances
            .iter()
            .flat_map(|i| &i.uv)
            .flatten()
            .map(|x| x.to_bits())
            .collect()
    }

    // -- KeyHasher ----------------------------------------------------------

    #[test]
    fn key_hasher_is_deterministic_and_domain_separated() {
        let a = KeyHasher::new("d").u32(1).str("x").f64(2.5).finish();
        let b = KeyHasher::new("d").u32(1).str("x").f64(2.5).finish();
        assert_eq!(a, b);
        assert_ne!(a, KeyHasher::new("e").u32(1).str("x").f64(2.5).finish());
        assert_ne!(
            KeyHasher::new("d").finish(),
            KeyHasher::new("").finish(),
            "domain is fed"
        );
        let mut k = KeyHasher::new("d");
        k.u64(3);
        assert_eq!(k.finish(), k.finish(), "finish does not consume");
        assert_eq!(k.finish_key(), BakeKey(k.finish()));
        let mut manual = blake3::Hasher::new();
        manual.update(b"phong-engine key\0");
        manual.update(&[TAG_STR]);
        manual.update(&1u64.to_le_bytes());
        manual.update(b"d");
        manual.update(&[TAG_U32]);
        manual.update(&BAKER_VERSION.to_le_bytes());
        assert_eq!(
            KeyHasher::new("d").finish(),
            *manual.finalize().as_bytes(),
            "BAKER_VERSION is fed"
        );
    }

    #[test]
    fn key_hasher_sequences_are_length_prefixed() {
        let s = |a: &str, b: &str| KeyHasher::new("t").str(a).str(b).finish();
        assert_ne!(s("ab", "c"), s("a", "bc"));
        assert_ne!(s("", "abc"), s("abc", ""));
        let b = |a: &[u8], c: &[u8]| KeyHasher::new("t").bytes(a).bytes(c).finish();
        assert_ne!(b(b"ab", b"c"), b(b"a", b"bc"));
        let f = |a: &[f32], c: &[f32]| KeyHasher::new("t").f32s(a).f32s(c).finish();
        assert_ne!(f(&[1.0, 2.0], &[3.0]), f(&[1.0], &[2.0, 3.0]));
        let u = |a: &[u32], c: &[u32]| KeyHasher::new("t").u32s(a).u32s(c).finish();
        assert_ne!(u(&[1, 2], &[3]), u(&[1], &[2, 3]));
        assert_ne!(u(&[], &[0]), u(&[0], &[]));
        let v3 = |a: &[[f32; 3]], c: &[[f32; 3]]| KeyHasher::new("t").vec3s(a).vec3s(c).finish();
        assert_ne!(v3(&[[1.0; 3], [2.0; 3]], &[]), v3(&[[1.0; 3]], &[[2.0; 3]]));
        let v2 = |a: &[[f32; 2]], c: &[[f32; 2]]| KeyHasher::new("t").vec2s(a).vec2s(c).finish();
        assert_ne!(v2(&[[1.0; 2], [2.0; 2]], &[]), v2(&[[1.0; 2]], &[[2.0; 2]]));
    }

    #[test]
    fn key_hasher_types_do_not_collide() {
        let k = |f: &dyn Fn(&mut KeyHasher)| {
            let mut h = KeyHasher::new("t");
            f(&mut h);
            h.finish()
        };
        let all = [
            k(&|h| {
                h.u32(1).u32(0);
            }),
            k(&|h| {
                h.u64(1);
            }),
            k(&|h| {
                h.f32(1.0).f32(0.0);
            }),
            k(&|h| {
                h.f64(1.0);
            }),
            k(&|h| {
                h.f32s(&[1.0, 2.0, 3.0]);
            }),
            k(&|h| {
                h.vec3s(&[[1.0, 2.0, 3.0]]);
            }),
            k(&|h| {
                h.f32(1.0).f32(2.0).f32(3.0);
            }),
            k(&|h| {
                h.vec2s(&[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]);
            }),
            k(&|h| {
                h.vec3s(&[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
            }),
            k(&|h| {
                h.str("ab");
            }),
            k(&|h| {
                h.bytes(b"ab");
            }),
            k(&|h| {
                h.u32s(&[1, 0]);
            }),
            k(&|h| {
                h.bool(true);
            }),
            k(&|h| {
                h.bool(false);
            }),
        ];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a, b, "item {i} collides");
            }
        }
    }

    #[test]
    fn key_hasher_floats_are_canonical() {
        let f = |x: f32| KeyHasher::new("t").f32(x).finish();
        assert_eq!(f(0.0), f(-0.0));
        let nans = [
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7fc0_0001),
            f32::from_bits(0xff80_0001),
            f32::from_bits(0x7f80_0001),
        ];
        for n in nans {
            assert!(n.is_nan());
            assert_eq!(f(n), f(f32::NAN));
        }
        assert_ne!(f(f32::NAN), f(f32::INFINITY));
        assert_ne!(f(f32::INFINITY), f(f32::NEG_INFINITY));
        assert_ne!(f(1.0), f(-1.0));
        assert_ne!(f(0.0), f(f32::from_bits(1)), "subnormals are kept");

        let d = |x: f64| KeyHasher::new("t").f64(x).finish();
        assert_eq!(d(0.0), d(-0.0));
        assert_eq!(d(f64::NAN), d(-f64::NAN));
        assert_eq!(d(f64::NAN), d(f64::from_bits(0x7ff0_0000_0000_0001)));
        assert_ne!(d(1.0), d(1.0 + f64::EPSILON));

        let s = |v: &[f32]| KeyHasher::new("t").f32s(v).finish();
        assert_eq!(s(&[-0.0, f32::NAN]), s(&[0.0, -f32::NAN]));
        let v3 = |v: [f32; 3]| KeyHasher::new("t").vec3s(&[v]).finish();
        assert_eq!(v3([-0.0, 1.0, f32::NAN]), v3([0.0, 1.0, -f32::NAN]));
        let v2 = |v: [f32; 2]| KeyHasher::new("t").vec2s(&[v]).finish();
        assert_eq!(v2([-0.0, f32::NAN]), v2([0.0, f32::NAN]));
    }

    #[test]
    fn key_hasher_long_slices_match_unbuffered_feeding() {
        // Longer than the 1 KiB buffer, with an odd element size (12 bytes).
        let v: Vec<[f32; 3]> = (0..1000)
            .map(|i| [i as f32, -(i as f32) * 0.5, if i == 3 { -0.0 } else { 1.0 }])
            .collect();
        let got = KeyHasher::new("t").vec3s(&v).finish();
        let mut reference = KeyHasher::new("t");
        reference.hasher.update(&[TAG_VEC3S]);
        reference.hasher.update(&1000u64.to_le_bytes());
        for x in v.iter().flatten() {
            reference.hasher.update(&canonical_f32(*x).to_le_bytes());
        }
        assert_eq!(got, reference.finish());
        let mut w = v.clone();
        w[999][2] = 2.0;
        assert_ne!(got, KeyHasher::new("t").vec3s(&w).finish());
        let u: Vec<u32> = (0..700).collect();
        let mut u2 = u.clone();
        u2[600] = 0;
        assert_ne!(
            KeyHasher::new("t").u32s(&u).finish(),
            KeyHasher::new("t").u32s(&u2).finish()
        );
    }

    // -- encode / decode ----------------------------------------------------

    #[test]
    fn round_trip_is_exact() {
        let out = sample();
        let bytes = encode(&out);
        assert_eq!(&bytes[..8], &MAGIC);
        let back = decode(&bytes).unwrap();
        assert_eq!(back, out);
        // PartialEq treats -0.0 == 0.0; the bits must survive too.
        assert_eq!(texel_bits(&back), texel_bits(&out));
        assert_eq!(uv_bits(&back), uv_bits(&out));
        assert!(texel_bits(&back).contains(&0x8000), "-0.0 kept");
        assert!(
            back.atlases[0].layers[1].texels[11][1].to_f32() > 1.0,
            "HDR values kept"
        );
        assert_eq!(back.mixed[2].channel, None);
        assert_eq!(encode(&back), bytes, "encoding is deterministic");
        // The empty output round-trips too.
        let empty = BakeOutput {
            key: BakeKey([0; 32]),
            layers: vec![],
            atlases: vec![],
            instances: vec![],
            mixed: vec![],
            stats: BakeStats::default(),
        };
        assert_eq!(decode(&encode(&empty)).unwrap(), empty);
    }

    #[test]
    fn every_truncation_is_an_error() {
        let bytes = encode(&small());
        assert!(decode(&bytes).is_ok());
        for len in 0..bytes.len() {
            assert!(
                decode(&bytes[..len]).is_err(),
                "prefix of {len} bytes decoded"
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(decode(&longer).is_err(), "a trailing byte is an error");
    }

    #[test]
    fn every_flipped_byte_is_an_error() {
        let bytes = encode(&small());
        for i in 0..bytes.len() {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut b = bytes.clone();
                b[i] ^= mask;
                assert!(decode(&b).is_err(), "flip {mask:#x} at byte {i} decoded");
            }
        }
        // A strided pass over the larger sample.
        let bytes = encode(&sample());
        for i in (0..bytes.len()).step_by(7) {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(decode(&b).is_err(), "flip at byte {i} decoded");
        }
    }

    #[test]
    fn header_errors_are_specific() {
        let bytes = encode(&small());
        assert!(reason(decode(b"").unwrap_err()).contains("truncated"));
        assert!(reason(decode(b"PNG\r\n\x1a\n\0\0\0").unwrap_err()).contains("magic"));
        let mut b = bytes.clone();
        b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        match decode(&b).unwrap_err() {
            CacheError::Version {
                what: "format",
                found,
                expected: FORMAT_VERSION,
                ..
            } if found == FORMAT_VERSION + 1 => {}
            other => panic!("{other:?}"),
        }
        let mut b = bytes.clone();
        b[12..16].copy_from_slice(&(BAKER_VERSION + 1).to_le_bytes());
        reseal(&mut b);
        let e = decode(&b).unwrap_err();
        assert!(
            matches!(e, CacheError::Version { what: "baker", .. }),
            "{e:?}"
        );
        assert!(e.to_string().contains("baker version"), "{e}");
        let mut b = bytes.clone();
        b[HEADER_LEN + 3] ^= 1;
        assert!(reason(decode(&b).unwrap_err()).contains("checksum"));
    }

    /// Offset of the first count after the key (the number of layer names).
    const LAYERS_COUNT_AT: usize = HEADER_LEN;

    #[test]
    fn hostile_lengths_fail_fast_without_allocating() {
        let base = encode(&small());
        let started = Instant::now();
        // Layer-name count, then the first name's length, then the atlas
        // count: each set to huge values with a valid checksum.
        let name_len_at = LAYERS_COUNT_AT + 8 + 1 + 1;
        let atlas_count_at = name_len_at + 8 + 1;
        for at in [LAYERS_COUNT_AT, name_len_at, atlas_count_at] {
            for huge in [u64::MAX, u64::MAX / 8 + 1, 1 << 40, base.len() as u64] {
                let mut b = base.clone();
                b[at..at + 8].copy_from_slice(&huge.to_le_bytes());
                reseal(&mut b);
                let r = reason(decode(&b).unwrap_err());
                assert!(r.contains("exceeds") || r.contains("data ends"), "{r}");
            }
        }
        // Texel count: must equal the size before anything else.
        let texel_count_at = atlas_count_at + 8 + 4 + 4 + 8 + 4;
        assert_eq!(
            u64::from_le_bytes(base[texel_count_at..texel_count_at + 8].try_into().unwrap()),
            2
        );
        let mut b = base.clone();
        b[texel_count_at..texel_count_at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        reseal(&mut b);
        assert!(reason(decode(&b).unwrap_err()).contains("texels"));
        // A huge atlas size with a matching (huge) texel count.
        let size_at = atlas_count_at + 8;
        let mut b = base.clone();
        b[size_at..size_at + 8].copy_from_slice(&[0xff; 8]);
        let n = u64::from(u32::MAX) * u64::from(u32::MAX);
        b[texel_count_at..texel_count_at + 8].copy_from_slice(&n.to_le_bytes());
        reseal(&mut b);
        assert!(reason(decode(&b).unwrap_err()).contains("exceeds"));
        assert!(started.elapsed() < Duration::from_secs(2));
    }

    #[test]
    fn inconsistent_outputs_do_not_decode() {
        let check = |f: &dyn Fn(&mut BakeOutput), want: &str| {
            let mut out = sample();
            f(&mut out);
            let r = reason(decode(&encode(&out)).unwrap_err());
            assert!(r.contains(want), "{r:?} lacks {want:?}");
        };
        check(
            &|o| o.atlases[0].layers[1].layer = 3,
            "layer index 3 out of range",
        );
        check(&|o| o.atlases[0].layers[1].layer = 0, "appears twice");
        check(
            &|o| {
                o.atlases[0].layers[0].texels.pop();
            },
            "atlas 0 layer 0: 11 texels, the atlas size needs 12",
        );
        check(&|o| o.atlases[0].size = [5, 3], "needs 15");
        check(&|o| o.atlases[0].size = [4, 4], "texels");
        check(
            &|o| o.atlases[0].mask.as_mut().unwrap().push([0; 4]),
            "mask",
        );
        check(&|o| o.instances[1].atlas = 2, "atlas index 2 out of range");
        check(&|o| o.instances[0].layer_mask = 0b1000, "layer mask");
        check(
            &|o| o.instances[1].remap.as_mut().unwrap().1[4] = 4,
            "remap index 4",
        );
        check(
            &|o| {
                o.instances[1].remap.as_mut().unwrap().1.pop();
            },
            "whole triangles",
        );
        check(&|o| o.instances[1].uv.push([0.0; 2]), "output vertices");
        check(&|o| o.mixed[0].channel = Some(4), "channel 4");
        check(
            &|o| o.atlases[0].mask_lights.as_mut().unwrap()[3] = [0, 4, 0, 0],
            "mask names Mixed light 4 of 3",
        );
        check(
            &|o| {
                o.atlases[0].mask_lights.as_mut().unwrap().pop();
            },
            "mask lights",
        );
        check(&|o| o.mixed[1].channel = Some(255), "channel 255");
        // An invalid UTF-8 name, patched into the bytes.
        let mut out = small();
        out.layers[1] = Some("\u{7f}".into());
        let mut b = encode(&out);
        let at = LAYERS_COUNT_AT + 8 + 1 + 1 + 8;
        assert_eq!(b[at], 0x7f);
        b[at] = 0xff;
        reseal(&mut b);
        assert!(reason(decode(&b).unwrap_err()).contains("UTF-8"));
        // An option tag other than 0 or 1.
        let mut b = encode(&small());
        b[LAYERS_COUNT_AT + 8] = 2;
        reseal(&mut b);
        assert!(reason(decode(&b).unwrap_err()).contains("option tag 2"));
    }

    // -- BakeCache and write_atomic -----------------------------------------

    #[test]
    fn store_then_load_and_replace_atomically() {
        let tmp = TempDir::new("store");
        let cache = BakeCache::new(tmp.0.join("nested").join("cache"));
        let out = sample();
        assert_eq!(cache.load(&out.key).unwrap(), None, "missing dir: a miss");
        let path = cache.store(&out).unwrap();
        assert_eq!(path, cache.path_for(&out.key));
        assert_eq!(
            path.file_name().unwrap().to_string_lossy(),
            format!("{}.lightmap", out.key.hex())
        );
        assert_eq!(cache.load(&out.key).unwrap(), Some(out.clone()));

        let mut second = out.clone();
        second.stats.shadow_rays = 99;
        second.atlases[1].layers[0].texels[0] = h(&[5.0, 5.0, 5.0, 1.0]);
        assert_eq!(cache.store(&second).unwrap(), path);
        assert_eq!(cache.load(&out.key).unwrap(), Some(second));
        assert_eq!(
            dir_entries(cache.dir()),
            vec![format!("{}.lightmap", out.key.hex())],
            "no temporary files are left"
        );
        let other = small();
        cache.store(&other).unwrap();
        assert_eq!(dir_entries(cache.dir()).len(), 2);
        assert_eq!(cache.load(&other.key).unwrap(), Some(other));
    }

    #[test]
    fn corrupt_files_are_discarded() {
        let tmp = TempDir::new("corrupt");
        let cache = BakeCache::new(&tmp.0);
        let out = sample();
        let path = cache.path_for(&out.key);

        // Truncated.
        cache.store(&out).unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        expect_discarded(&cache, &out.key, "checksum");

        // Bytes overwritten in the middle.
        cache.store(&out).unwrap();
        let mut b = bytes.clone();
        let mid = b.len() / 2;
        b[mid..mid + 4].copy_from_slice(&[0xde, 0xad, 0xbe, 0xef]);
        fs::write(&path, &b).unwrap();
        expect_discarded(&cache, &out.key, "corrupt");

        // Empty file, and a file that is not a cache file at all.
        fs::write(&path, b"").unwrap();
        expect_discarded(&cache, &out.key, "truncated");
        fs::write(
            &path,
            b"hello, this is not a lightmap at all.....................",
        )
        .unwrap();
        expect_discarded(&cache, &out.key, "magic");

        // Another format version.
        let mut b = bytes.clone();
        b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        reseal(&mut b);
        fs::write(&path, &b).unwrap();
        expect_discarded(&cache, &out.key, "format version");

        // After all that, a store and load work again.
        cache.store(&out).unwrap();
        assert_eq!(cache.load(&out.key).unwrap(), Some(out));
    }

    #[test]
    fn a_renamed_file_is_a_key_mismatch() {
        let tmp = TempDir::new("rename");
        let cache = BakeCache::new(&tmp.0);
        let out = sample();
        let stored = cache.store(&out).unwrap();
        let other = KeyHasher::new("test").str("other").finish_key();
        fs::rename(&stored, cache.path_for(&other)).unwrap();
        expect_discarded(&cache, &other, &out.key.hex());
        assert_eq!(cache.load(&out.key).unwrap(), None);
        assert!(dir_entries(&tmp.0).is_empty());
    }

    #[test]
    fn error_messages_name_the_file() {
        let p = PathBuf::from("cache/abc.lightmap");
        let e = corrupt("checksum mismatch").in_file(&p);
        assert_eq!(
            e.to_string(),
            "cache/abc.lightmap: corrupt lightmap cache data: checksum mismatch"
        );
        let e = CacheError::Version {
            path: None,
            what: "format",
            found: 9,
            expected: 1,
        }
        .in_file(&p);
        assert_eq!(
            e.to_string(),
            "cache/abc.lightmap: lightmap cache format version is 9, this build reads 1"
        );
        let e = CacheError::Io {
            path: p.clone(),
            source: io::Error::new(io::ErrorKind::PermissionDenied, "denied"),
        };
        assert_eq!(e.to_string(), "cache/abc.lightmap: denied");
        assert_eq!(corrupt("x").to_string(), "corrupt lightmap cache data: x");
    }

    #[test]
    fn write_atomic_replaces_and_cleans_up() {
        let tmp = TempDir::new("atomic");
        fs::create_dir_all(&tmp.0).unwrap();
        let path = tmp.0.join("frame.png");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second, longer").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second, longer");
        assert_eq!(dir_entries(&tmp.0), vec!["frame.png".to_string()]);

        // Renaming onto a directory fails: the temporary file is removed.
        let blocked = tmp.0.join("blocked");
        fs::create_dir(&blocked).unwrap();
        fs::write(blocked.join("inside"), b"x").unwrap();
        assert!(write_atomic(&blocked, b"data").is_err());
        assert_eq!(
            dir_entries(&tmp.0),
            vec!["blocked".to_string(), "frame.png".to_string()]
        );

        // A missing parent directory is an error, not a panic.
        assert!(write_atomic(&tmp.0.join("missing").join("x.bin"), b"x").is_err());

        // A store into a directory that is a file is an Io error naming it.
        let cache = BakeCache::new(path.clone());
        match cache.store(&small()) {
            Err(CacheError::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("{other:?}"),
        }
    }
}
