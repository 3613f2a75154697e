//! Buffers and buffer views: the bytes every accessor and embedded image
//! reads.
//!
//! Data comes from the GLB `BIN` chunk (`glb`), `data:` URIs (base64) and
//! files relative to the glTF file (read with `phong_core::files`, inside its
//! folder unless the options allow more, at most [`MAX_BUFFER_BYTES`]); it
//! goes into `Loader::buffers`, from which `accessors` and `textures` take
//! bounds-checked buffer views.

use base64::Engine as _;

use super::GltfError;
use super::loader::Loader;

/// Largest accepted buffer, bytes (files and `data:` URIs).
pub const MAX_BUFFER_BYTES: u64 = 1 << 30;

impl<'a> Loader<'a> {
    /// Bytes of a `data:` URI or of a file relative to the glTF file: at
    /// most `limit` bytes; with `whole`, a larger file is an error, without
    /// it only the first `limit` bytes are read (a buffer's `byteLength`).
    pub(super) fn uri_bytes(
        &self,
        uri: &str,
        at: &str,
        limit: u64,
        whole: bool,
    ) -> Result<Vec<u8>, GltfError> {
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((header, payload)) = rest.split_once(',') else {
                return Err(self.invalid(at, "data: URI without a ',' before the payload"));
            };
            if !header.ends_with(";base64") {
                return Err(self.invalid(
                    at,
                    format!("data: URI \"data:{header},...\" is not base64-encoded (only ;base64 is supported)"),
                ));
            }
            if payload.len() as u64 / 4 * 3 > MAX_BUFFER_BYTES {
                return Err(self.invalid(
                    at,
                    format!("data: URI larger than {MAX_BUFFER_BYTES} bytes"),
                ));
            }
            return base64::engine::general_purpose::STANDARD
                .decode(payload.trim_end())
                .map_err(|e| self.invalid(at, format!("data: URI is not valid base64: {e}")));
        }
        if uri.contains("://") || uri.starts_with('/') || uri.starts_with('\\') {
            return Err(self.invalid(
                at,
                format!("URI \"{uri}\" is not a relative file path or data: URI"),
            ));
        }
        let uri_error = |source| GltfError::Uri {
            file: self.file.clone(),
            at: at.to_string(),
            source,
        };
        let path =
            phong_core::files::resolve_in_folder(&self.dir, uri, self.options.allow_outside_folder)
                .map_err(uri_error)?;
        if whole {
            phong_core::files::read_regular(&path, limit)
        } else {
            phong_core::files::read_regular_prefix(&path, limit)
        }
        .map_err(uri_error)
    }

    pub(super) fn load_buffers(&mut self, mut blob: Option<Vec<u8>>) -> Result<(), GltfError> {
        for buffer in self.doc.buffers() {
            let declared = buffer.length();
            let (at, data) = match buffer.source() {
                gltf::buffer::Source::Bin => {
                    let at = format!("buffer {} (GLB BIN chunk)", buffer.index());
                    let Some(bin) = blob.take() else {
                        return Err(self.invalid(
                            at,
                            "refers to the GLB BIN chunk, but the file has none (or it is used twice)",
                        ));
                    };
                    (at, bin)
                }
                gltf::buffer::Source::Uri(uri) => {
                    let shown = if uri.starts_with("data:") {
                        "data:..."
                    } else {
                        uri
                    };
                    let at = format!("buffer {} (uri \"{shown}\")", buffer.index());
                    if declared as u64 > MAX_BUFFER_BYTES {
                        return Err(self.invalid(
                            at,
                            format!("byteLength {declared} is more than {MAX_BUFFER_BYTES}"),
                        ));
                    }
                    let data = self.uri_bytes(uri, &at, declared as u64, false)?;
                    (at, data)
                }
            };
            if data.len() < declared {
                return Err(self.invalid(
                    at,
                    format!(
                        "byteLength is {declared} but only {} bytes were found",
                        data.len()
                    ),
                ));
            }
            let mut data = data;
            data.truncate(declared);
            self.buffers.push(data);
        }
        Ok(())
    }

    /// The bytes of a buffer view, bounds-checked against its buffer.
    pub(super) fn view_bytes(
        &self,
        view: &gltf::buffer::View<'_>,
        at: &str,
    ) -> Result<&[u8], GltfError> {
        let b = view.buffer().index();
        let data = &self.buffers[b];
        let (off, len) = (view.offset(), view.length());
        match off.checked_add(len) {
            Some(end) if end <= data.len() => Ok(&data[off..end]),
            _ => Err(self.invalid(
                at,
                format!(
                    "buffer view {} byte range {off}..{} past buffer {b} of {} bytes",
                    view.index(),
                    off as u128 + len as u128,
                    data.len()
                ),
            )),
        }
    }
}
