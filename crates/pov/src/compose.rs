//! Composing rendered frames: the contact sheet of a run, the paper's figures (runs as
//! rows, stages as columns, labelled), and an animated GIF.
//!
//! Labels are drawn with DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans-LICENSE.txt`),
//! shipped inside the crate so pictures look the same everywhere.

use crate::error::ComposeError;
use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use image::imageops::{overlay, resize, FilterType};
use image::{Rgb, RgbImage};
use std::io::Write;
use std::path::Path;

/// DejaVu Sans (TrueType), the font of every label; shared with other crates that draw text
/// (`ooze study` plots) so the repository ships one copy.
pub static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn font() -> FontRef<'static> {
    FontRef::try_from_slice(FONT_BYTES).expect("the shipped DejaVu Sans parses")
}

/// Label text colour.
pub(crate) const INK: Rgb<u8> = Rgb([20, 20, 20]);
/// Page colour around tiles.
pub(crate) const PAPER: Rgb<u8> = Rgb([255, 255, 255]);

/// Reads a PNG (or any format the `image` crate is built with) as RGB.
pub fn load_rgb(path: &Path) -> Result<RgbImage, ComposeError> {
    image::open(path)
        .map(|i| i.to_rgb8())
        .map_err(|e| ComposeError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Decodes PNG bytes as RGB; `what` names the source in errors.
pub fn decode_rgb(bytes: &[u8], what: &Path) -> Result<RgbImage, ComposeError> {
    image::load_from_memory(bytes)
        .map(|i| i.to_rgb8())
        .map_err(|e| ComposeError::Image {
            path: what.to_path_buf(),
            message: e.to_string(),
        })
}

/// Width in pixels of `text` at `px` pixels per em.
pub(crate) fn text_width(text: &str, px: f32) -> u32 {
    let font = font();
    let f = font.as_scaled(PxScale::from(px));
    let mut w = 0.0;
    let mut prev = None;
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    w.ceil() as u32
}

/// Draws one line of `text` with its top-left corner at `(x, y)`, `px` pixels per em,
/// anti-aliased over what is there.
pub(crate) fn draw_text(img: &mut RgbImage, x: i32, y: i32, px: f32, text: &str, color: Rgb<u8>) {
    let font = font();
    let f = font.as_scaled(PxScale::from(px));
    let mut caret = x as f32;
    let baseline = y as f32 + f.ascent();
    let mut prev = None;
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            caret += f.kern(p, id);
        }
        let glyph = id.with_scale_and_position(px, ab_glyph::point(caret, baseline));
        caret += f.h_advance(id);
        prev = Some(id);
        if let Some(outline) = font.outline_glyph(glyph) {
            let bb = outline.px_bounds();
            outline.draw(|gx, gy, cov| {
                let px_x = bb.min.x as i32 + gx as i32;
                let px_y = bb.min.y as i32 + gy as i32;
                if px_x < 0 || px_y < 0 || px_x >= img.width() as i32 || px_y >= img.height() as i32
                {
                    return;
                }
                let p = img.get_pixel_mut(px_x as u32, px_y as u32);
                let a = cov.clamp(0.0, 1.0);
                for k in 0..3 {
                    p.0[k] = (p.0[k] as f32 * (1.0 - a) + color.0[k] as f32 * a).round() as u8;
                }
            });
        }
    }
}

fn fit(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    if img.width() == w && img.height() == h {
        img.clone()
    } else {
        resize(img, w, h, FilterType::Triangle)
    }
}

/// The contact sheet: `tiles` side by side (resized to the first one's size), each with
/// its label centred underneath.
pub(crate) fn contact_sheet(tiles: &[(String, RgbImage)]) -> Result<RgbImage, ComposeError> {
    let Some((_, first)) = tiles.first() else {
        return Err(ComposeError::Empty(
            "no frames for the contact sheet".into(),
        ));
    };
    let (tw, th) = first.dimensions();
    let px = (th as f32 / 14.0).clamp(11.0, 28.0);
    let gap = (px * 0.6) as u32;
    let label_h = (px * 1.6) as u32;
    let n = tiles.len() as u32;
    let mut page = RgbImage::from_pixel(n * tw + (n + 1) * gap, th + 2 * gap + label_h, PAPER);
    for (i, (label, img)) in tiles.iter().enumerate() {
        let x = gap + i as u32 * (tw + gap);
        overlay(&mut page, &fit(img, tw, th), x as i64, gap as i64);
        let lw = text_width(label, px);
        let lx = x as i32 + (tw as i32 - lw as i32) / 2;
        draw_text(
            &mut page,
            lx,
            (gap + th) as i32 + (px * 0.3) as i32,
            px,
            label,
            INK,
        );
    }
    Ok(page)
}

/// A colour-map legend: a viridis bar from 0 to `hi`, titled.
#[derive(Clone, Debug, PartialEq)]
pub struct Legend {
    pub title: String,
    pub hi: f64,
}

/// The contact sheet (tiles in a grid) with a legend strip underneath when `legend` is given: the title,
/// the viridis bar, `0` at its left end and `hi` at its right.
pub fn contact_sheet_with_legend(
    tiles: &[(String, RgbImage)],
    legend: Option<&Legend>,
) -> Result<RgbImage, ComposeError> {
    let sheet = contact_sheet(tiles)?;
    let Some(legend) = legend else {
        return Ok(sheet);
    };
    let th = tiles[0].1.height();
    let px = (th as f32 / 14.0).clamp(11.0, 28.0);
    let gap = (px * 0.6) as u32;
    let bar_h = (px * 1.2) as u32;
    let strip = gap + (px * 1.4) as u32 + bar_h + (px * 1.4) as u32 + gap;
    let mut page = RgbImage::from_pixel(sheet.width(), sheet.height() + strip, PAPER);
    overlay(&mut page, &sheet, 0, 0);
    let bar_w = (sheet.width() - 2 * gap).clamp(32, 480);
    let x0 = (sheet.width() - bar_w) / 2;
    let y_title = sheet.height() + gap / 2;
    let tw = text_width(&legend.title, px);
    draw_text(
        &mut page,
        (sheet.width() as i32 - tw as i32) / 2,
        y_title as i32,
        px,
        &legend.title,
        INK,
    );
    let y_bar = y_title + (px * 1.4) as u32;
    for x in 0..bar_w {
        let c = crate::colormap::viridis(x as f64 / (bar_w - 1) as f64);
        let rgb = Rgb(c.map(|v| (v * 255.0).round() as u8));
        for y in 0..bar_h {
            page.put_pixel(x0 + x, y_bar + y, rgb);
        }
    }
    let y_lab = (y_bar + bar_h) as i32 + (px * 0.2) as i32;
    draw_text(&mut page, x0 as i32, y_lab, px, "0", INK);
    let hi = format!("{:.3}", legend.hi);
    let hw = text_width(&hi, px);
    draw_text(
        &mut page,
        (x0 + bar_w) as i32 - hw as i32,
        y_lab,
        px,
        &hi,
        INK,
    );
    Ok(page)
}

/// One row of a figure: its label lines (e.g. the run's name, then its parameters) and
/// its stage images.
#[derive(Clone, Debug)]
pub struct FigureRow {
    pub label: Vec<String>,
    pub images: Vec<RgbImage>,
}

/// A figure as in the paper: one row per run, one column per stage, column headings on
/// top, row labels on the left. Tiles are resized to `tile` (width, height), or to the
/// first image's size.
pub fn figure(
    rows: &[FigureRow],
    columns: &[&str],
    tile: Option<(u32, u32)>,
) -> Result<RgbImage, ComposeError> {
    let first = rows
        .iter()
        .flat_map(|r| r.images.first())
        .next()
        .ok_or_else(|| ComposeError::Empty("no runs with frames for the figure".into()))?;
    let (tw, th) = tile.unwrap_or(first.dimensions());
    let px = (th as f32 / 12.0).clamp(11.0, 28.0);
    let gap = (px * 0.6) as u32;
    let line_h = (px * 1.3) as u32;
    let label_w = rows
        .iter()
        .flat_map(|r| r.label.iter())
        .map(|l| text_width(l, px))
        .max()
        .unwrap_or(0)
        + gap;
    let ncol = rows
        .iter()
        .map(|r| r.images.len())
        .max()
        .unwrap_or(0)
        .max(columns.len()) as u32;
    let head_h = if columns.is_empty() {
        0
    } else {
        line_h + gap / 2
    };
    let width = label_w + gap + ncol * (tw + gap);
    let height = gap + head_h + rows.len() as u32 * (th + gap);
    let mut page = RgbImage::from_pixel(width, height, PAPER);
    for (c, name) in columns.iter().enumerate() {
        let x = label_w + gap + c as u32 * (tw + gap);
        let lw = text_width(name, px);
        draw_text(
            &mut page,
            x as i32 + (tw as i32 - lw as i32) / 2,
            gap as i32,
            px,
            name,
            INK,
        );
    }
    for (r, row) in rows.iter().enumerate() {
        let y = gap + head_h + r as u32 * (th + gap);
        let text_h = row.label.len() as u32 * line_h;
        let mut ly = y as i32 + (th as i32 - text_h as i32) / 2;
        for line in &row.label {
            draw_text(&mut page, gap as i32, ly, px, line, INK);
            ly += line_h as i32;
        }
        for (c, img) in row.images.iter().enumerate() {
            let x = label_w + gap + c as u32 * (tw + gap);
            overlay(&mut page, &fit(img, tw, th), x as i64, y as i64);
        }
    }
    Ok(page)
}

/// Encodes an image as PNG.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, ComposeError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| ComposeError::Encode {
            what: "PNG".into(),
            message: e.to_string(),
        })?;
    Ok(out.into_inner())
}

/// Writes an endlessly looping animated GIF of `frames` (read one at a time, so a long
/// run is never all in memory), scaled to `width` pixels wide (never enlarged; all frames
/// to the first one's size), each shown for `frame_ms` milliseconds.
pub fn write_gif<W, I>(w: W, frames: I, width: u32, frame_ms: u32) -> Result<(), ComposeError>
where
    W: Write,
    I: IntoIterator<Item = Result<RgbImage, ComposeError>>,
{
    use image::codecs::gif::{GifEncoder, Repeat};
    let enc_err = |e: image::ImageError| ComposeError::Encode {
        what: "GIF".into(),
        message: e.to_string(),
    };
    let mut frames = frames.into_iter();
    let Some(first) = frames.next() else {
        return Err(ComposeError::Empty("no frames for the GIF".into()));
    };
    let first = first?;
    let w_px = width.min(first.width()).max(1);
    let h_px = ((first.height() as u64 * w_px as u64) / first.width() as u64).max(1) as u32;
    let mut enc = GifEncoder::new_with_speed(w, 10);
    enc.set_repeat(Repeat::Infinite).map_err(enc_err)?;
    for img in std::iter::once(Ok(first)).chain(frames) {
        let small = fit(&img?, w_px, h_px);
        let rgba = image::DynamicImage::ImageRgb8(small).to_rgba8();
        let delay = image::Delay::from_numer_denom_ms(frame_ms, 1);
        enc.encode_frame(image::Frame::from_parts(rgba, 0, 0, delay))
            .map_err(enc_err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, c: [u8; 3]) -> RgbImage {
        RgbImage::from_pixel(w, h, Rgb(c))
    }

    #[test]
    fn text_is_drawn_inside_its_measured_box() {
        let mut img = solid(200, 40, [255, 255, 255]);
        draw_text(&mut img, 10, 5, 20.0, "mu=10 k=1", INK);
        let w = text_width("mu=10 k=1", 20.0);
        assert!(w > 40 && w < 150, "{w}");
        let mut inked = 0;
        for (x, y, p) in img.enumerate_pixels() {
            if p.0[0] < 128 {
                inked += 1;
                assert!(
                    (9..=11 + w).contains(&x) && (4..35).contains(&y),
                    "ink at {x},{y}"
                );
            }
        }
        assert!(inked > 50, "{inked}");
    }

    #[test]
    fn contact_sheet_places_tiles_left_to_right() {
        let tiles = vec![
            ("initial".to_string(), solid(40, 30, [255, 0, 0])),
            ("middle".to_string(), solid(40, 30, [0, 255, 0])),
            ("final".to_string(), solid(80, 60, [0, 0, 255])),
        ];
        let s = contact_sheet(&tiles).unwrap();
        let gap = (11.0f32 * 0.6) as u32;
        assert_eq!(s.width(), 3 * 40 + 4 * gap);
        let centre_y = gap + 15;
        for (i, want) in [[255, 0, 0], [0, 255, 0], [0, 0, 255]].iter().enumerate() {
            let x = gap + i as u32 * (40 + gap) + 20;
            assert_eq!(s.get_pixel(x, centre_y).0, *want, "tile {i}");
        }
    }

    #[test]
    fn legend_adds_a_viridis_bar_under_the_sheet() {
        let tiles = vec![("a".to_string(), solid(200, 150, [128, 128, 128]))];
        let plain = contact_sheet(&tiles).unwrap();
        let legend = Legend {
            title: "speed (m/s)".into(),
            hi: 2.5,
        };
        let s = contact_sheet_with_legend(&tiles, Some(&legend)).unwrap();
        assert_eq!(s.width(), plain.width());
        assert!(s.height() > plain.height());
        // The bar holds the map's two ends: dark purple left, yellow right.
        let row: Vec<[u8; 3]> = (plain.height()..s.height())
            .flat_map(|y| (0..s.width()).map(move |x| (x, y)))
            .map(|(x, y)| s.get_pixel(x, y).0)
            .collect();
        assert!(row.contains(&[68, 1, 84]), "viridis(0)");
        assert!(row.contains(&[253, 231, 37]), "viridis(1)");
    }

    #[test]
    fn figure_has_one_row_per_run() {
        let rows: Vec<FigureRow> = (0..3)
            .map(|r| FigureRow {
                label: vec![format!("run {r}"), "mu=10 k=1 nu=1".into()],
                images: (0..3)
                    .map(|c| solid(48, 36, [r * 80, c * 80, 200]))
                    .collect(),
            })
            .collect();
        let f = figure(&rows, &["initial", "middle", "final"], None).unwrap();
        assert!(
            f.height() > 3 * 36 && f.height() < 3 * 36 + 120,
            "{}",
            f.height()
        );
        // The bottom-right tile's centre has the last row's, last column's colour.
        let mut found = false;
        for (_, _, p) in f.enumerate_pixels() {
            if p.0 == [160, 160, 200] {
                found = true;
            }
        }
        assert!(found);
        assert!(figure(&[], &["a"], None).is_err());
    }

    #[test]
    fn gif_round_trips_frame_count_and_size() {
        let frames: Vec<RgbImage> = (0..4)
            .map(|i| solid(64, 48, [i * 60, 100, 255 - i * 60]))
            .collect();
        let mut bytes = Vec::new();
        write_gif(&mut bytes, frames.into_iter().map(Ok), 32, 80).unwrap();
        use image::AnimationDecoder;
        let dec = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(bytes)).unwrap();
        let got = dec.into_frames().collect_frames().unwrap();
        assert_eq!(got.len(), 4);
        assert_eq!(got[0].buffer().dimensions(), (32, 24));
        assert_eq!(got[1].delay().numer_denom_ms(), (80, 1));
    }
}
