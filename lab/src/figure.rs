//! Every figure is drawn once, as SVG; its PNG is that SVG rasterized (resvg) with DejaVu Sans
//! compiled in, so the PNG carries the same titles, axes, legends and labels as the SVG on any
//! machine, with or without system fonts.

use anyhow::{Context, Result};
use resvg::usvg;
use std::path::Path;
use std::sync::{Arc, OnceLock};

/// The fonts figures are drawn with: DejaVu Sans (regular and bold), for every family name.
fn fonts() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(dejavu::sans::regular().to_vec());
        db.load_font_data(dejavu::sans::bold().to_vec());
        for set in [
            usvg::fontdb::Database::set_sans_serif_family,
            usvg::fontdb::Database::set_serif_family,
            usvg::fontdb::Database::set_monospace_family,
        ] {
            set(&mut db, "DejaVu Sans");
        }
        Arc::new(db)
    })
    .clone()
}

/// The PNG of an SVG document, at the SVG's own size, on white.
pub fn png_bytes(svg: &str) -> Result<Vec<u8>> {
    let opt = usvg::Options {
        fontdb: fonts(),
        font_family: "DejaVu Sans".into(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt).context("parse the SVG")?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .with_context(|| format!("a {}×{} image", size.width(), size.height()))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().context("encode the PNG")
}

/// Writes `png` from the SVG text.
pub fn write_png(svg: &str, png: &Path) -> Result<()> {
    let bytes = png_bytes(svg).with_context(|| format!("render {}", png.display()))?;
    std::fs::write(png, bytes).with_context(|| format!("write {}", png.display()))
}

/// Adds `(x, y, text)` captions to an SVG document (before its closing tag).
pub fn with_labels(svg: &str, labels: &[(i32, i32, String)], font_size: u32) -> String {
    let mut extra = String::new();
    for (x, y, t) in labels {
        let t = t
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        extra.push_str(&format!(
            "<text x=\"{x}\" y=\"{y}\" font-family=\"sans-serif\" font-size=\"{font_size}\">{t}</text>\n"
        ));
    }
    match svg.rfind("</svg>") {
        Some(k) => format!("{}{extra}{}", &svg[..k], &svg[k..]),
        None => format!("{svg}{extra}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark pixels in the PNG of `svg` (decoded with the same library).
    fn ink(svg: &str) -> usize {
        let png = png_bytes(svg).expect("render");
        let pixmap = resvg::tiny_skia::Pixmap::decode_png(&png).expect("decode");
        pixmap
            .pixels()
            .iter()
            .filter(|p| p.red() < 128 && p.green() < 128 && p.blue() < 128)
            .count()
    }

    #[test]
    fn text_is_drawn_into_the_png_without_system_fonts() {
        let blank = r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="40"></svg>"#;
        assert_eq!(ink(blank), 0);
        let labelled = with_labels(blank, &[(5, 28, "RSS (MiB) ≤ 5 % → η".into())], 20);
        assert!(ink(&labelled) > 100, "the caption left no ink");
    }

    #[test]
    fn labels_are_escaped_and_go_inside_the_document() {
        let s = with_labels("<svg></svg>", &[(1, 2, "a < b & c".into())], 13);
        assert!(s.ends_with("</svg>"), "{s}");
        assert!(s.contains("a &lt; b &amp; c"), "{s}");
    }

    #[test]
    fn a_damaged_svg_is_an_error_not_an_image() {
        assert!(png_bytes("<svg").is_err());
    }
}
