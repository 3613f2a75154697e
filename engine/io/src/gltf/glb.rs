//! The GLB container: a 12-byte header, then a JSON chunk and an optional
//! BIN chunk.
//!
//! Data comes from the bytes `load` was given when they start with `glTF`;
//! the JSON chunk goes on to the `gltf` crate's parser and `document`, the
//! BIN chunk to `buffers` (the buffer whose source is the GLB `BIN` chunk).

/// Splits a GLB container into its JSON chunk and optional BIN chunk,
/// checking the header's length, every chunk length and the chunk types.
pub(super) fn parse_glb(bytes: &[u8]) -> Result<(&[u8], Option<Vec<u8>>), String> {
    let u32_at = |at: usize| -> Option<u32> {
        bytes
            .get(at..at.checked_add(4)?)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (Some(version), Some(length)) = (u32_at(4), u32_at(8)) else {
        return Err(format!(
            "GLB truncated: {} bytes, the header needs 12",
            bytes.len()
        ));
    };
    if version != 2 {
        return Err(format!("GLB version is {version}; only 2 is supported"));
    }
    if length as usize != bytes.len() {
        return Err(format!(
            "GLB header length is {length} bytes but the file has {} bytes",
            bytes.len()
        ));
    }
    let mut chunks = Vec::new();
    let mut at = 12usize;
    while at < bytes.len() {
        let (Some(len), Some(ty)) = (u32_at(at), u32_at(at + 4)) else {
            return Err(format!(
                "GLB truncated: chunk header at byte {at} needs 8 bytes, {} left",
                bytes.len() - at
            ));
        };
        let start = at + 8;
        let end = start
            .checked_add(len as usize)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| {
                format!(
                    "GLB chunk {} at byte {at} claims {len} bytes but only {} remain",
                    chunks.len(),
                    bytes.len() - start
                )
            })?;
        chunks.push((ty, &bytes[start..end]));
        at = end;
    }
    const JSON: u32 = 0x4E4F_534A;
    const BIN: u32 = 0x004E_4942;
    let Some(&(JSON, json)) = chunks.first() else {
        return Err("GLB has no JSON chunk first".into());
    };
    let bin = match chunks.get(1) {
        Some(&(BIN, b)) => Some(b.to_vec()),
        Some(&(ty, _)) => {
            log::debug!("GLB chunk 1 has type {ty:#x}, not BIN; ignored");
            None
        }
        None => None,
    };
    Ok((json, bin))
}

#[cfg(test)]
mod tests {
    use crate::gltf::load_gltf_slice;
    use crate::gltf::test_support::*;
    use std::path::Path;

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn broken_glb_files_are_errors() {
        let glb = std::fs::read(samples().file("Box/glTF-Binary/Box.glb")).unwrap();
        let path = Path::new("virtual/box.glb");
        load_gltf_slice(&glb, path).unwrap();
        for cut in [5, 12, 16, 30, glb.len() / 2, glb.len() - 1] {
            let e = load_gltf_slice(&glb[..cut], path).unwrap_err().to_string();
            assert!(e.starts_with("virtual/box.glb: GLB"), "{cut}: {e}");
        }
        // Wrong total length field.
        let mut bad = glb.clone();
        bad[8..12].copy_from_slice(&((glb.len() + 4) as u32).to_le_bytes());
        let e = load_gltf_slice(&bad, path).unwrap_err().to_string();
        assert!(e.contains("header length"), "{e}");
        // A chunk length past the end: fix the header, enlarge chunk 0.
        let mut bad = glb.clone();
        bad[12..16].copy_from_slice(&(u32::MAX - 8).to_le_bytes());
        let e = load_gltf_slice(&bad, path).unwrap_err().to_string();
        assert!(e.contains("chunk 0"), "{e}");
        // The BIN chunk dropped: the buffer has nothing to refer to.
        let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        let mut short = glb[..20 + json_len].to_vec();
        let n = short.len() as u32;
        short[8..12].copy_from_slice(&n.to_le_bytes());
        let e = load_gltf_slice(&short, path).unwrap_err().to_string();
        assert!(e.contains("BIN chunk"), "{e}");
    }
}
