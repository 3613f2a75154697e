//! Accessors as numbers: every element's offset, stride, count and
//! component type checked against its buffer view, normalised integers
//! mapped to `[0, 1]` or `[-1, 1]`, sparse substitution applied.
//!
//! Data comes from the buffer views of `buffers`; it goes, as `f64` values
//! or typed vertex attributes, to `meshes` (positions, normals, UVs,
//! colours, indices).

use gltf::accessor::{DataType, Dimensions};

use super::GltfError;
use super::loader::Loader;

/// Largest accepted element count of one accessor.
pub const MAX_ACCESSOR_COUNT: usize = 1 << 22;

impl<'a> Loader<'a> {
    /// Checks that `count` elements of `elem` bytes, `stride` apart, starting
    /// at `offset`, lie inside `bytes` (a buffer view of index `view`).
    #[allow(clippy::too_many_arguments)]
    fn check_range(
        &self,
        bytes: &[u8],
        view: usize,
        offset: usize,
        stride: usize,
        elem: usize,
        count: usize,
        at: &str,
    ) -> Result<(), GltfError> {
        if count == 0 {
            return Ok(());
        }
        let end = stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(elem));
        match end {
            Some(end) if end <= bytes.len() => Ok(()),
            _ => Err(self.invalid(
                at,
                format!(
                    "byte range {offset}..{} past buffer view {view} of {} bytes",
                    offset as u128 + stride as u128 * (count as u128 - 1) + elem as u128,
                    bytes.len()
                ),
            )),
        }
    }

    /// Reads an accessor as `count * components` f64 values (normalised
    /// integers mapped to [0, 1] or [-1, 1]), sparse substitution applied.
    pub(super) fn read_accessor(
        &self,
        acc: &gltf::Accessor<'_>,
        at: &str,
    ) -> Result<(Vec<f64>, usize), GltfError> {
        let count = acc.count();
        let comps = acc.dimensions().multiplicity();
        if count > MAX_ACCESSOR_COUNT {
            return Err(self.invalid(
                at,
                format!("count {count} exceeds the limit of {MAX_ACCESSOR_COUNT}"),
            ));
        }
        if matches!(
            acc.dimensions(),
            Dimensions::Mat2 | Dimensions::Mat3 | Dimensions::Mat4
        ) {
            return Err(self.invalid(at, "matrix accessors are not supported here"));
        }
        let mut out = vec![0.0f64; count * comps];
        if let Some(view) = acc.view() {
            self.read_dense(acc, &view, at, &mut out)?;
        }
        if let Some(sparse) = acc.sparse() {
            self.apply_sparse(acc, &sparse, at, &mut out)?;
        }
        Ok((out, comps))
    }

    /// The accessor's elements from its buffer view (`byteStride` apart)
    /// into `out`.
    fn read_dense(
        &self,
        acc: &gltf::Accessor<'_>,
        view: &gltf::buffer::View<'_>,
        at: &str,
        out: &mut [f64],
    ) -> Result<(), GltfError> {
        let count = acc.count();
        let comps = acc.dimensions().multiplicity();
        let ty = acc.data_type();
        let csize = ty.size();
        let elem = comps * csize;
        let normalized = acc.normalized();
        let bytes = self.view_bytes(view, at)?;
        let stride = view.stride().unwrap_or(elem);
        if stride < elem {
            return Err(self.invalid(
                at,
                format!(
                    "buffer view {} byteStride {stride} is smaller than the element size {elem}",
                    view.index()
                ),
            ));
        }
        let offset = acc.offset();
        self.check_range(bytes, view.index(), offset, stride, elem, count, at)?;
        for i in 0..count {
            let base = offset + i * stride;
            for c in 0..comps {
                let s = base + c * csize;
                out[i * comps + c] = component(&bytes[s..s + csize], ty, normalized);
            }
        }
        Ok(())
    }

    /// Sparse substitution: the elements the sparse indices name, replaced
    /// in `out` by the sparse values.
    fn apply_sparse(
        &self,
        acc: &gltf::Accessor<'_>,
        sparse: &gltf::accessor::sparse::Sparse<'_>,
        at: &str,
        out: &mut [f64],
    ) -> Result<(), GltfError> {
        let count = acc.count();
        let comps = acc.dimensions().multiplicity();
        let ty = acc.data_type();
        let csize = ty.size();
        let elem = comps * csize;
        let normalized = acc.normalized();
        let n = sparse.count();
        if n > count {
            return Err(self.invalid(
                at,
                format!("sparse count {n} exceeds the accessor count {count}"),
            ));
        }
        let idx = sparse.indices();
        let ity = match idx.index_type() {
            gltf::accessor::sparse::IndexType::U8 => DataType::U8,
            gltf::accessor::sparse::IndexType::U16 => DataType::U16,
            gltf::accessor::sparse::IndexType::U32 => DataType::U32,
        };
        let iview = idx.view();
        let ibytes = self.view_bytes(&iview, at)?;
        let isize = ity.size();
        let sat = format!("{at}, sparse indices");
        self.check_range(ibytes, iview.index(), idx.offset(), isize, isize, n, &sat)?;
        let vals = sparse.values();
        let vview = vals.view();
        let vbytes = self.view_bytes(&vview, at)?;
        let vat = format!("{at}, sparse values");
        self.check_range(vbytes, vview.index(), vals.offset(), elem, elem, n, &vat)?;
        for k in 0..n {
            let s = idx.offset() + k * isize;
            let target = component(&ibytes[s..s + isize], ity, false) as usize;
            if target >= count {
                return Err(self.invalid(
                    sat,
                    format!("sparse index {target} at {k} is past the accessor count {count}"),
                ));
            }
            for c in 0..comps {
                let s = vals.offset() + k * elem + c * csize;
                out[target * comps + c] = component(&vbytes[s..s + csize], ty, normalized);
            }
        }
        Ok(())
    }

    /// Reads a vertex attribute of `N` components, checking the allowed
    /// component types (`(type, normalized)`).
    pub(super) fn attribute<const N: usize>(
        &self,
        acc: &gltf::Accessor<'_>,
        at: &str,
        allowed: &[(DataType, bool)],
    ) -> Result<Vec<[f32; N]>, GltfError> {
        let ty = (acc.data_type(), acc.normalized());
        if !allowed.contains(&ty) {
            let names: Vec<String> = allowed.iter().map(|&t| type_name(t)).collect();
            return Err(self.invalid(
                at,
                format!(
                    "component type {} is not allowed (allowed: {})",
                    type_name(ty),
                    names.join(", ")
                ),
            ));
        }
        let (values, comps) = self.read_accessor(acc, at)?;
        if comps != N {
            return Err(self.invalid(
                at,
                format!("has {comps} components per element, expected {N}"),
            ));
        }
        Ok(values
            .chunks_exact(N)
            .map(|c| std::array::from_fn(|k| c[k] as f32))
            .collect())
    }

    pub(super) fn accessor_at(acc: &gltf::Accessor<'_>, prim_at: &str, semantic: &str) -> String {
        format!("accessor {} ({prim_at}, {semantic})", acc.index())
    }
}

/// One component (little-endian) as f64; normalised integers follow the
/// glTF formulas (`c / 255`, `max(c / 127, -1)`, ...).
fn component(b: &[u8], ty: DataType, normalized: bool) -> f64 {
    match ty {
        DataType::I8 => {
            let v = b[0] as i8 as f64;
            if normalized { (v / 127.0).max(-1.0) } else { v }
        }
        DataType::U8 => {
            let v = b[0] as f64;
            if normalized { v / 255.0 } else { v }
        }
        DataType::I16 => {
            let v = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U16 => {
            let v = u16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized { v / 65535.0 } else { v }
        }
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    }
}

pub(super) fn type_name((ty, normalized): (DataType, bool)) -> String {
    let t = match ty {
        DataType::I8 => "i8",
        DataType::U8 => "u8",
        DataType::I16 => "i16",
        DataType::U16 => "u16",
        DataType::U32 => "u32",
        DataType::F32 => "f32",
    };
    if normalized {
        format!("normalized {t}")
    } else {
        t.to_string()
    }
}
