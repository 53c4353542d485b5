//! Drawing one frame: the box as the periodic tissue fills it, cells, bonds, rosettes, tracks
//! and the colour bar.

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use tissue_ecs_analysis::pipeline::RunInfo;
use tissue_ecs_analysis::run::Lineage;
use tissue_ecs_model::tissue::Beads;

use super::colour::{draw_text, label, lineage_colour, paint, viridis};
use super::values::{Frame, Track, TrackView, needs_track, up_to, value_range, values};
use super::{ColorBy, RenderOptions};
use crate::error::Unfit;

/// A picture being drawn: the image and the mask that clips drawing to the box.
struct Canvas {
    pix: Pixmap,
    clip: tiny_skia::Mask,
}

impl Canvas {
    fn fill(&mut self, path: &tiny_skia::Path, paint: &Paint<'_>) {
        let t = Transform::identity();
        self.pix
            .fill_path(path, paint, FillRule::EvenOdd, t, Some(&self.clip));
    }

    fn stroke(&mut self, path: Option<tiny_skia::Path>, paint: &Paint<'_>, stroke: &Stroke) {
        if let Some(path) = path {
            let t = Transform::identity();
            self.pix
                .stroke_path(&path, paint, stroke, t, Some(&self.clip));
        }
    }
}

/// A stroke `width` box units wide at `scale` pixels a unit, clamped to `[lo, hi]` pixels.
fn stroke(width: f64, scale: f64, lo: f64, hi: f64) -> Stroke {
    let width = (width * scale).clamp(lo, hi) as f32;
    Stroke {
        width,
        ..Stroke::default()
    }
}

/// Draws a frame; `range` fixes the colour bar (a movie's, over all its frames), else the frame's
/// own range is used.
pub(super) fn draw(
    info: &RunInfo,
    lineage: Option<&Lineage>,
    frame: &Frame<'_>,
    track: &Track,
    opts: &RenderOptions,
    range: Option<(f64, f64)>,
    movie: bool,
) -> Result<Pixmap, Unfit> {
    let (step, beads) = (frame.step, frame.beads);
    let n = beads.cells();
    if matches!(opts.color, ColorBy::Lineage | ColorBy::Generation) && lineage.is_none() {
        return Err(Unfit::NoLineage);
    }
    // A tissue that never changed has the manifest's cells; a growing one its own.
    if lineage.is_none() && n != info.l0.len() {
        return Err(Unfit::CellCount {
            step,
            cells: n,
            run: info.l0.len(),
        });
    }
    let track = up_to(track, step);
    // A movie's first frames may precede the second sample: drawn without the track.
    if needs_track(opts) && track.len() < 2 && !movie {
        return Err(Unfit::TooFewSamples {
            step,
            found: track.len(),
        });
    }
    let (per_cell, bond_tension) = values(info, lineage, frame, track, opts.color);
    // Lineages are categories: no colour bar.
    let range = value_range(per_cell.as_ref(), bond_tension.as_ref())
        .filter(|_| opts.color != ColorBy::Lineage)
        .map(|own| range.unwrap_or(own))
        .map(|(lo, hi)| (lo, if hi > lo { hi } else { lo + 1.0 }));
    let size = opts.size.max(200);
    let bar_h = if range.is_some() { 90 } else { 0 };
    let mut pix = Pixmap::new(size, size + bar_h).ok_or(Unfit::Size(size))?;
    pix.fill(Color::WHITE);
    let mut clip = tiny_skia::Mask::new(pix.width(), pix.height()).ok_or(Unfit::Size(size))?;
    if let Some(r) = Rect::from_xywh(0.0, 0.0, size as f32, size as f32) {
        let box_path = PathBuilder::from_rect(r);
        clip.fill_path(&box_path, FillRule::Winding, false, Transform::identity());
    }
    let mut canvas = Canvas { pix, clip };
    let view = View {
        side: info.side,
        rigid: info.rigid,
        size: f64::from(size),
        scale: f64::from(size) / info.side,
    };
    let unit = |v: f64| range.map_or(0.0, |(lo, hi)| (v - lo) / (hi - lo));
    let unknown = [235, 235, 235];
    let fills: Option<Vec<[u8; 3]>> = per_cell.as_ref().map(|(v, _)| {
        v.iter()
            .map(|&v| match (v.is_nan(), opts.color) {
                (true, _) => unknown,
                (false, ColorBy::Lineage) => lineage_colour(v as i32),
                (false, _) => viridis(unit(v)),
            })
            .collect()
    });
    let colours = (fills.as_deref(), bond_tension.as_deref());
    draw_cells(&mut canvas, &view, beads, colours, unit);
    if opts.rosettes {
        draw_rosettes(&mut canvas, &view, beads, info.rc_adh);
    }
    if track.len() >= 2 && (opts.trajectories || opts.arrows) {
        draw_track(&mut canvas, &view, track, frame.ids, opts);
    }
    let mut pix = canvas.pix;
    if let Some((lo, hi)) = range {
        let name = per_cell.as_ref().map_or("bond tension |l - l0|", |v| v.1);
        let title = format!("{name}, step {step}, t = {}", label(frame.time));
        draw_colour_bar(&mut pix, size as f32, (lo, hi), &title);
    }
    Ok(pix)
}

/// The box as the picture shows it.
struct View {
    side: f64,
    rigid: bool,
    size: f64,
    scale: f64,
}

impl View {
    /// Box coordinates to pixels, y up.
    fn px(&self, x: f64, y: f64) -> (f32, f32) {
        ((x * self.scale) as f32, (self.size - y * self.scale) as f32)
    }

    /// The shift that wraps a point into the box (none with walls).
    fn wrap(&self, x: f64, y: f64) -> (f64, f64) {
        if self.rigid {
            (0.0, 0.0)
        } else {
            (x.rem_euclid(self.side) - x, y.rem_euclid(self.side) - y)
        }
    }

    /// The open or closed line through `points` (box coordinates), shifted by `d`.
    fn line(
        &self,
        points: impl IntoIterator<Item = (f64, f64)>,
        d: (f64, f64),
        close: bool,
    ) -> Option<tiny_skia::Path> {
        let mut pb = PathBuilder::new();
        for (k, (x, y)) in points.into_iter().enumerate() {
            let (u, v) = self.px(x + d.0, y + d.1);
            if k == 0 {
                pb.move_to(u, v);
            } else {
                pb.line_to(u, v);
            }
        }
        if close {
            pb.close();
        }
        pb.finish()
    }
}

/// The cells, each wrapped into the box by its centre with its periodic copies across edges,
/// filled by `colours.0` (per cell) or outlined by `colours.1` (per bond).
fn draw_cells(
    canvas: &mut Canvas,
    view: &View,
    beads: &Beads,
    colours: (Option<&[[u8; 3]]>, Option<&[f64]>),
    unit: impl Fn(f64) -> f64,
) {
    let side = view.side;
    let outline = paint([40, 40, 40], 255);
    let thin = stroke(0.02, view.scale, 0.6, 2.0);
    let thick = stroke(0.05, view.scale, 1.0, 4.0);
    let copies: &[f64] = if view.rigid {
        &[0.0]
    } else {
        &[-1.0, 0.0, 1.0]
    };
    let mut bond = 0usize;
    for a in 0..beads.cells() {
        let (x, y) = beads.ring(a);
        let (cx, cy) = tissue_ecs_kernels::geometry::centre(x, y);
        let (ox, oy) = view.wrap(cx, cy);
        let (rx, ry) = x.iter().zip(y).fold((0.0f64, 0.0f64), |m, (px, py)| {
            (m.0.max((px - cx).abs()), m.1.max((py - cy).abs()))
        });
        let fill = match colours.0 {
            Some(v) => paint(v[a], 255),
            None => paint([205, 205, 205], 255),
        };
        let ring = || x.iter().copied().zip(y.iter().copied());
        for &sx in copies {
            for &sy in copies {
                let (dx, dy) = (ox + sx * side, oy + sy * side);
                let (wx, wy) = (cx + dx, cy + dy);
                if wx + rx < 0.0 || wx - rx > side || wy + ry < 0.0 || wy - ry > side {
                    continue;
                }
                let Some(path) = view.line(ring(), (dx, dy), true) else {
                    continue;
                };
                canvas.fill(&path, &fill);
                let Some(t) = colours.1 else {
                    canvas.stroke(Some(path), &outline, &thin);
                    continue;
                };
                let m = x.len();
                for i in 0..m {
                    let j = (i + 1) % m;
                    let seg = view.line([(x[i], y[i]), (x[j], y[j])], (dx, dy), false);
                    canvas.stroke(seg, &paint(viridis(unit(t[bond + i])), 255), &thick);
                }
            }
        }
        bond += x.len();
    }
}

/// The rosettes: each member cell outlined (its image nearest the junction) and the junction
/// circled, in red.
fn draw_rosettes(canvas: &mut Canvas, view: &View, beads: &Beads, rc_adh: f64) {
    let side = view.side;
    let search = tissue_ecs_kernels::geometry::search_side(side, view.rigid, rc_adh);
    let red = paint([220, 20, 20], 255);
    let ring_stroke = stroke(0.06, view.scale, 1.5, 5.0);
    let junctions = tissue_ecs_analysis::rosettes::junctions(beads, search, rc_adh);
    for j in junctions.iter().filter(|j| j.is_rosette()) {
        let (ox, oy) = view.wrap(j.x, j.y);
        let near = |c: f64, p: f64| {
            if view.rigid {
                0.0
            } else {
                side * ((p - c) / side).round()
            }
        };
        for &a in &j.cells {
            let (x, y) = beads.ring(a as usize);
            let (cx, cy) = tissue_ecs_kernels::geometry::centre(x, y);
            let d = (ox + near(cx, j.x), oy + near(cy, j.y));
            let ring = x.iter().copied().zip(y.iter().copied());
            canvas.stroke(view.line(ring, d, true), &red, &ring_stroke);
        }
        let (u, v) = view.px(j.x + ox, j.y + oy);
        let circle = PathBuilder::from_circle(u, v, (0.4 * view.scale) as f32);
        canvas.stroke(circle, &red, &ring_stroke);
    }
}

/// Each centre's trajectory and its displacement as an arrow, shifted so that the centre at
/// the frame is inside the box.
/// The trajectory (from its first sample or birth) and net displacement arrow of every cell of
/// the frame, `ids`, that the track has.
fn draw_track(
    canvas: &mut Canvas,
    view: &View,
    track: TrackView<'_>,
    ids: &[i32],
    opts: &RenderOptions,
) {
    let red = paint([200, 30, 30], 255);
    let thin = stroke(0.02, view.scale, 0.6, 2.0);
    let thick = stroke(0.05, view.scale, 1.0, 4.0);
    for &id in ids {
        let (Some((sx, sy)), Some((ex, ey))) = (track.path(id).next(), track.path(id).last())
        else {
            continue;
        };
        let d = view.wrap(ex, ey);
        if opts.trajectories {
            let path = view.line(track.path(id), d, false);
            canvas.stroke(path, &red, &thin);
        }
        if opts.arrows {
            let (u0, v0) = view.px(sx + d.0, sy + d.1);
            let (u1, v1) = view.px(ex + d.0, ey + d.1);
            let (ddx, ddy) = (u1 - u0, v1 - v0);
            let len = ddx.hypot(ddy);
            if len < 0.5 {
                continue;
            }
            let head = (0.3 * len).min(0.25 * view.scale as f32).max(2.0);
            let (ux, uy) = (ddx / len, ddy / len);
            let mut pb = PathBuilder::new();
            pb.move_to(u0, v0);
            pb.line_to(u1, v1);
            pb.move_to(u1 - head * (ux - 0.5 * uy), v1 - head * (uy + 0.5 * ux));
            pb.line_to(u1, v1);
            pb.line_to(u1 - head * (ux + 0.5 * uy), v1 - head * (uy - 0.5 * ux));
            canvas.stroke(pb.finish(), &red, &thick);
        }
    }
}

/// The colour bar under the box of a `size`-pixel picture: the map from `lo` to `hi`, labelled,
/// and the title.
fn draw_colour_bar(pix: &mut Pixmap, size: f32, (lo, hi): (f64, f64), title: &str) {
    let (x0, y0) = (40.0f32, size + 12.0);
    let w = size - 80.0;
    let steps = 256;
    for k in 0..steps {
        let t = k as f64 / f64::from(steps - 1);
        let x = x0 + w * k as f32 / steps as f32;
        if let Some(r) = Rect::from_xywh(x, y0, w / steps as f32 + 1.0, 24.0) {
            pix.fill_rect(r, &paint(viridis(t), 255), Transform::identity(), None);
        }
    }
    draw_text(pix, &label(lo), x0, y0 + 32.0, 2.0);
    let hl = label(hi);
    draw_text(pix, &hl, x0 + w - 16.0 * hl.len() as f32, y0 + 32.0, 2.0);
    let ts = (w / (8.0 * title.len() as f32)).clamp(1.0, 2.0);
    let tx = x0 + 0.5 * w - 4.0 * ts * title.len() as f32;
    draw_text(pix, title, tx, y0 + 56.0, ts);
}
