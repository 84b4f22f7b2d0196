//! PNG from the figures' SVG: resvg parses the document plotters wrote and rasterises it.
//! Every text is set in the one font embedded here (DejaVu Sans, licence in
//! `fonts/LICENSE-DejaVu.txt`), whatever family the SVG asks for: no system font is looked
//! up, so a machine without fonts (CI) draws the same pixels.

use resvg::tiny_skia::{Color, Pixmap, Transform};
use resvg::usvg::{self, Font, FontData, FontKey, FontResolver};

use crate::FigureError;

/// The PNG's pixels per SVG pixel: a 900 × 420 figure is a 1800 × 840 PNG, sharp enough to
/// print in a column.
pub const PNG_SCALE: u32 = 2;

/// DejaVu Sans 2.37 (Debian's fonts-dejavu-core), under the Bitstream Vera licence.
static DEJAVU_SANS: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Resolves every font to the embedded DejaVu Sans.
#[derive(Debug)]
struct EmbeddedFont;

impl FontResolver for EmbeddedFont {
    fn select_font(&self, _font: &Font) -> Option<FontKey> {
        Some(FontKey(0))
    }

    fn select_fallback(&self, _c: char, _font: &Font, _used: &[FontKey]) -> Option<FontKey> {
        // One font: a character it lacks is left out rather than drawn from a system font.
        None
    }

    fn load(&self, key: FontKey) -> Option<FontData> {
        (key == FontKey(0)).then(|| FontData::new(DEJAVU_SANS, 0))
    }
}

/// `svg` as a PNG of [`PNG_SCALE`] times its size, on white.
pub fn png_from_svg(svg: &str) -> Result<Vec<u8>, FigureError> {
    let options = usvg::Options {
        font_family: "DejaVu Sans".to_owned(),
        ..usvg::Options::default()
    };
    let resolvers = usvg::Resolvers {
        font: &EmbeddedFont,
        ..usvg::Resolvers::default()
    };
    let tree = usvg::Tree::from_str(svg, &options, &resolvers)
        .map_err(|e| FigureError::new(format!("the figure's SVG does not parse: {e}")))?;
    let size = tree.size().to_int_size();
    let scale = PNG_SCALE as f32;
    let (w, h) = (size.width() * PNG_SCALE, size.height() * PNG_SCALE);
    let mut pixmap = Pixmap::new(w, h)
        .ok_or_else(|| FigureError::new(format!("cannot make a {w} x {h} image")))?;
    pixmap.fill(Color::WHITE);
    resvg::render(
        &tree,
        Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| FigureError::new(format!("cannot encode the PNG: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PNG's width and height, from its header (IHDR, big-endian, bytes 16..24).
    fn png_size(png: &[u8]) -> (u32, u32) {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let be = |i: usize| u32::from_be_bytes([png[i], png[i + 1], png[i + 2], png[i + 3]]);
        (be(16), be(20))
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font_and_the_same_svg_gives_the_same_bytes() {
        let with_text = r#"<svg xmlns="http://www.w3.org/2000/svg" width="60" height="20">
            <text x="2" y="15" font-family="sans-serif" font-size="14">abc</text></svg>"#;
        let without = r#"<svg xmlns="http://www.w3.org/2000/svg" width="60" height="20"></svg>"#;
        let a = png_from_svg(with_text).expect("png");
        assert_eq!(png_size(&a), (120, 40));
        assert_eq!(a, png_from_svg(with_text).expect("png"), "deterministic");
        // Text that found no font would leave the image as blank as no text at all.
        assert_ne!(a, png_from_svg(without).expect("png"), "the text is drawn");
    }

    #[test]
    fn a_document_that_is_not_svg_is_an_error_not_a_panic() {
        let e = png_from_svg("<html/>").expect_err("not svg");
        assert!(e.0.contains("does not parse"), "{e}");
    }
}
