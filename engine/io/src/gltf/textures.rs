//! Images, texture slots and samplers: a glTF texture reference as a
//! [`TextureRef`] (decoded pixels, UV set, `KHR_texture_transform`, colour
//! encoding and [`SamplerSettings`]).
//!
//! Image bytes come from a buffer view (`buffers`), a `data:` URI or a file
//! beside the glTF file (at most [`MAX_IMAGE_FILE_BYTES`]) and are decoded by
//! [`phong_core::texture::decode_texture`], once per image; the texture refs
//! go to `materials`.

use std::sync::Arc;

use glam::Vec2;

use phong_core::components::{
    FilterMode, SamplerSettings, TextureData, TextureRef, UvTransform, WrapMode,
};
use phong_core::texture;

use super::GltfError;
use super::loader::{Loader, quoted};

/// Largest image file a URI may name (decoded size is limited separately,
/// by [`phong_core::texture::MAX_TEXTURE_ALLOC`]).
pub const MAX_IMAGE_FILE_BYTES: u64 = phong_core::texture::MAX_TEXTURE_FILE_BYTES;

impl<'a> Loader<'a> {
    /// The decoded pixels of an image (cached).
    fn image(&mut self, image: &gltf::Image<'_>) -> Result<Arc<TextureData>, GltfError> {
        if let Some(done) = self.images.get(&image.index()) {
            return Ok(done.clone());
        }
        // `Image::source` unwraps these; check them first (found by fuzzing).
        let json = &self.doc.as_json().images[image.index()];
        let at = format!("image {}{}", image.index(), quoted(image.name()));
        match (&json.buffer_view, &json.uri) {
            (Some(view), _) => {
                if json.mime_type.is_none() {
                    return Err(self.invalid(at, "has a bufferView but no mimeType"));
                }
                if view.value() >= self.doc.views().len() {
                    return Err(
                        self.invalid(at, format!("bufferView {} does not exist", view.value()))
                    );
                }
            }
            (None, None) => return Err(self.invalid(at, "has neither a uri nor a bufferView")),
            (None, Some(_)) => {}
        }
        let (at, label, bytes) = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let at = format!(
                    "image {}{} (buffer view {})",
                    image.index(),
                    quoted(image.name()),
                    view.index()
                );
                let bytes = self.view_bytes(&view, &at)?.to_vec();
                (at, format!("{}#image{}", self.file, image.index()), bytes)
            }
            gltf::image::Source::Uri { uri, .. } => {
                let data = uri.starts_with("data:");
                let shown = if data { "data:..." } else { uri };
                let at = format!(
                    "image {}{} (uri \"{shown}\")",
                    image.index(),
                    quoted(image.name())
                );
                let bytes = self.uri_bytes(uri, &at, MAX_IMAGE_FILE_BYTES, true)?;
                let label = if data {
                    format!("{}#image{}", self.file, image.index())
                } else {
                    self.dir
                        .join(phong_core::files::percent_decode(uri))
                        .display()
                        .to_string()
                };
                (at, label, bytes)
            }
        };
        let tex = texture::decode_texture(&bytes, &label).map_err(|e| GltfError::Texture {
            file: self.file.clone(),
            at,
            source: Box::new(e),
        })?;
        let tex = Arc::new(tex);
        self.images.insert(image.index(), tex.clone());
        Ok(tex)
    }

    /// A texture slot: image, UV set and KHR_texture_transform.
    pub(super) fn texture_ref(
        &mut self,
        info: &gltf::texture::Info<'_>,
        srgb: bool,
        at: &str,
    ) -> Result<TextureRef, GltfError> {
        self.texture_ref_parts(
            info.texture(),
            info.tex_coord(),
            info.texture_transform(),
            srgb,
            at,
        )
    }

    pub(super) fn texture_ref_parts(
        &mut self,
        tex: gltf::texture::Texture<'_>,
        tex_coord: u32,
        texture_transform: Option<gltf::texture::TextureTransform<'_>>,
        srgb: bool,
        at: &str,
    ) -> Result<TextureRef, GltfError> {
        let at = format!("{at} (texture {})", tex.index());
        let mut transform = UvTransform::default();
        let mut set = tex_coord;
        if let Some(t) = texture_transform {
            let (o, r, s) = (t.offset(), t.rotation(), t.scale());
            if !o.iter().chain(&s).chain([&r]).all(|x| x.is_finite()) {
                return Err(self.invalid(
                    format!("{at}.extensions.KHR_texture_transform"),
                    "offset, rotation and scale must be finite",
                ));
            }
            transform = UvTransform {
                offset: Vec2::from(o),
                rotation: r,
                scale: Vec2::from(s),
            };
            if let Some(tc) = t.tex_coord() {
                set = tc;
            }
        }
        if set > 1 {
            return Err(self.invalid(
                at,
                format!("texCoord {set} is not supported (only TEXCOORD_0 and TEXCOORD_1)"),
            ));
        }
        let sampler = sampler_settings(&tex.sampler());
        let data = self.image(&tex.source())?;
        Ok(TextureRef {
            data,
            uv_set: set as u8,
            transform,
            srgb,
            sampler,
        })
    }
}

/// A glTF sampler as [`SamplerSettings`]: `wrapS`/`wrapT` REPEAT (10497),
/// MIRRORED_REPEAT (33648), CLAMP_TO_EDGE (33071); `magFilter` NEAREST
/// (9728) / LINEAR (9729); `minFilter` NEAREST / LINEAR (within a level;
/// the engine always builds mip chains, so levels keep the default linear
/// blend) or `*_MIPMAP_*` (9984..9987: filter within a level, then between
/// levels). Missing filters take the defaults (linear).
fn sampler_settings(s: &gltf::texture::Sampler<'_>) -> SamplerSettings {
    use gltf::texture::{MagFilter, MinFilter, WrappingMode};
    let wrap = |w: WrappingMode| match w {
        WrappingMode::Repeat => WrapMode::Repeat,
        WrappingMode::MirroredRepeat => WrapMode::MirroredRepeat,
        WrappingMode::ClampToEdge => WrapMode::ClampToEdge,
    };
    let d = SamplerSettings::default();
    let mag_filter = match s.mag_filter() {
        Some(MagFilter::Nearest) => FilterMode::Nearest,
        Some(MagFilter::Linear) => FilterMode::Linear,
        None => d.mag_filter,
    };
    use FilterMode::{Linear, Nearest};
    let (min_filter, mipmap_filter) = match s.min_filter() {
        Some(MinFilter::Nearest) => (Nearest, d.mipmap_filter),
        Some(MinFilter::Linear) => (Linear, d.mipmap_filter),
        Some(MinFilter::NearestMipmapNearest) => (Nearest, Nearest),
        Some(MinFilter::LinearMipmapNearest) => (Linear, Nearest),
        Some(MinFilter::NearestMipmapLinear) => (Nearest, Linear),
        Some(MinFilter::LinearMipmapLinear) => (Linear, Linear),
        None => (d.min_filter, d.mipmap_filter),
    };
    SamplerSettings {
        wrap_u: wrap(s.wrap_s()),
        wrap_v: wrap(s.wrap_t()),
        mag_filter,
        min_filter,
        mipmap_filter,
    }
}
