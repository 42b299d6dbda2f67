//! Encoded image bytes of a glTF image, wherever the file keeps them (buffer view, data URI, file).

use super::Source;
use crate::material::Image;
use base64::Engine as _;

/// The image's encoded bytes and MIME type; `None` when they cannot be found (the texture is then
/// dropped and the material keeps its factors).
pub(crate) fn encoded(src: &Source, image: &gltf::Image) -> Option<Image> {
    match image.source() {
        gltf::image::Source::View { view, mime_type } => {
            let buf = src.buffer(view.buffer())?;
            let bytes = buf.get(view.offset()..view.offset().checked_add(view.length())?)?;
            Some(Image {
                bytes: bytes.to_vec(),
                mime_type: mime_type.to_owned(),
            })
        }
        gltf::image::Source::Uri { uri, mime_type } => {
            if let Some(rest) = uri.strip_prefix("data:") {
                let (head, data) = rest.split_once(',')?;
                let mime = head.trim_end_matches(";base64");
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(data)
                    .ok()?;
                return Some(Image {
                    bytes,
                    mime_type: mime_type.unwrap_or(mime).to_owned(),
                });
            }
            let file = src.path.parent()?.join(percent_decode(uri));
            let bytes = std::fs::read(&file).ok()?;
            let guessed = match file.extension().and_then(|e| e.to_str()) {
                Some(e) if e.eq_ignore_ascii_case("png") => "image/png",
                _ => "image/jpeg",
            };
            Some(Image {
                bytes,
                mime_type: mime_type.unwrap_or(guessed).to_owned(),
            })
        }
    }
}

/// URIs in glTF are percent-encoded ("my%20texture.png").
pub(crate) fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}
