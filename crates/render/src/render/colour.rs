//! Colours and text of a picture: the viridis map, one hue per lineage, the colour bar's
//! labels in an 8x8 bitmap font.

use tiny_skia::{Paint, Pixmap, Rect, Transform};

/// A colour per lineage: hues spread by the golden angle, so neighbouring ids differ.
pub(super) fn lineage_colour(root: i32) -> [u8; 3] {
    let h = (f64::from(root) * 0.618_033_988_749_895).fract() * 6.0;
    let (k, f) = (h.floor() as i32, h.fract());
    let (hi, lo) = (230.0, 90.0);
    let (up, down) = (lo + f * (hi - lo), hi - f * (hi - lo));
    let rgb = match k {
        0 => (hi, up, lo),
        1 => (down, hi, lo),
        2 => (lo, hi, up),
        3 => (lo, down, hi),
        4 => (up, lo, hi),
        _ => (hi, lo, down),
    };
    [rgb.0 as u8, rgb.1 as u8, rgb.2 as u8]
}

/// The viridis colour map at `t` in `[0, 1]` (piecewise linear through nine control points).
#[must_use]
pub fn viridis(t: f64) -> [u8; 3] {
    const C: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 8.0;
    let k = (x as usize).min(7);
    let f = x - k as f64;
    let mut out = [0u8; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = (C[k][i] + f * (C[k + 1][i] - C[k][i])).round() as u8;
    }
    out
}

pub(super) fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    p.anti_alias = true;
    p
}

/// Draws `text` with the 8x8 font, each font pixel `scale` image pixels, top-left at (x, y).
pub(super) fn draw_text(pix: &mut Pixmap, text: &str, x: f32, y: f32, scale: f32) {
    let black = paint([0, 0, 0], 255);
    for (k, ch) in text.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY
            .get(ch as usize)
            .copied()
            .unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1
                    && let Some(r) = Rect::from_xywh(
                        x + (k as f32 * 8.0 + col as f32) * scale,
                        y + row as f32 * scale,
                        scale,
                        scale,
                    )
                {
                    pix.fill_rect(r, &black, Transform::identity(), None);
                }
            }
        }
    }
}

pub(super) fn label(v: f64) -> String {
    if v != 0.0 && !(1e-2..1e4).contains(&v.abs()) {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), [68, 1, 84]);
        // Monotone brightness (green channel) along the map.
        let g: Vec<u8> = (0..=20).map(|k| viridis(f64::from(k) / 20.0)[1]).collect();
        assert!(g.windows(2).all(|w| w[1] >= w[0]), "{g:?}");
    }
}
