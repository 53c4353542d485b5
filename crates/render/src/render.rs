//! `tissue-ecs render`: a PNG of one frame of a run, cells drawn as polygons coloured by a
//! per-cell or per-bond quantity, with a colour bar, and optionally the centre trajectories or
//! the displacement field as arrows.
//!
//! Cells are drawn wrapped into the box by their centre, with the periodic copies of any cell
//! that crosses an edge, so the picture is the box as the periodic tissue fills it. Text (the
//! colour bar's labels) uses the public-domain 8x8 bitmap font of [`font8x8`]: no system fonts.

use std::path::{Path, PathBuf};

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use tissue_ecs_analysis::contacts::{contact_pairs, coordination_from_pairs};
use tissue_ecs_analysis::pipeline::RunInfo;
use tissue_ecs_analysis::run::{
    AnalyzeError, Lineage, for_each_cells_sample, for_each_frame_in, run_info,
};
use tissue_ecs_model::output;
use tissue_ecs_model::tissue::Beads;

/// What colours the cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorBy {
    /// Per bond: `|l - l0|`, the bonds drawn in colour over grey cells.
    Tension,
    /// Per cell: shape index `P / sqrt(A)`.
    Shape,
    /// Per cell: path length of the centre from `from` to the frame, over the sum over cells.
    Mobility,
    /// Per cell: coordination number.
    Z,
    /// Per cell, for a growing tissue: the first cell its lineage descends from, one colour
    /// each (from the `lineage` table).
    Lineage,
    /// Per cell, for a growing tissue: its generation, divisions since a first cell.
    Generation,
    /// Plain cells.
    None,
}

/// A colour per lineage: hues spread by the golden angle, so neighbouring ids differ.
fn lineage_colour(root: i32) -> [u8; 3] {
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

/// What to draw.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// The frame (`None`: the last).
    pub step: Option<i64>,
    /// The colouring.
    pub color: ColorBy,
    /// Image width in pixels (the height follows, with the colour bar).
    pub size: u32,
    /// Draw each centre's trajectory from `from` to the frame.
    pub trajectories: bool,
    /// Draw each centre's displacement from `from` to the frame as an arrow.
    pub arrows: bool,
    /// Start of the window of mobility, trajectories and arrows (`None`: the first sample).
    pub from: Option<i64>,
    /// Mark the rosettes (junctions of five or more cells, `analysis::rosettes`): their cells
    /// outlined and their points circled in red.
    pub rosettes: bool,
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

fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    p.anti_alias = true;
    p
}

/// Draws `text` with the 8x8 font, each font pixel `scale` image pixels, top-left at (x, y).
fn draw_text(pix: &mut Pixmap, text: &str, x: f32, y: f32, scale: f32) {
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

fn label(v: f64) -> String {
    if v != 0.0 && !(1e-2..1e4).contains(&v.abs()) {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// A frame as read: step, time, beads and the cell id of each ring.
type ReadFrame = (i64, f64, Beads, Vec<i32>);

/// Reads the frame at `step` (or the last) of a run.
fn read_frame(dir: &Path, step: Option<i64>) -> Result<ReadFrame, AnalyzeError> {
    let parts = output::table_parts(&dir.join("frames"))?;
    for part in parts.iter().rev() {
        let mut found: Option<ReadFrame> = None;
        for_each_frame_in(
            dir,
            std::slice::from_ref(part),
            step,
            step,
            |s, _, time, b, ids| {
                found = Some((s, time, b.clone(), ids.to_vec()));
                Ok(())
            },
        )?;
        if found.is_some() {
            return Ok(found.unwrap_or_default());
        }
    }
    Err(AnalyzeError::run_in(dir)(match step {
        Some(s) => format!("no frame at step {s} in frames/"),
        None => "no frames in frames/".into(),
    }))
}

/// Renders a frame of the run in `dir` into the PNG `out`; returns the step drawn.
///
/// # Errors
/// Missing run files, no such frame, or a failed write.
pub fn render(dir: &Path, opts: &RenderOptions, out: &Path) -> Result<i64, AnalyzeError> {
    let fail = AnalyzeError::run_in(dir);
    let (info, _) = run_info(dir)?;
    let (step, time, beads, ids) = read_frame(dir, opts.step)?;
    let track = read_track(dir, opts, Some(step))?;
    let lineage = Lineage::read(dir)?;
    let frame = Frame {
        step,
        time,
        beads: &beads,
        ids: &ids,
    };
    let pix = draw(&info, lineage.as_ref(), &frame, &track, opts, None, false).map_err(fail)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| fail(format!("{}: {e}", parent.display())))?;
    }
    pix.save_png(out)
        .map_err(|e| fail(format!("{}: {e}", out.display())))?;
    Ok(step)
}

/// The centre samples the picture needs, keyed by cell id as the analysis keys them (a growing
/// tissue's cells come and go).
type Track = tissue_ecs_analysis::pipeline::track::Track;

/// The samples of a [`Track`] up to a frame.
#[derive(Clone, Copy)]
struct TrackView<'a> {
    rows: &'a [Vec<(f64, f64)>],
    track: &'a Track,
}

/// The samples up to and including `step`.
fn up_to(track: &Track, step: i64) -> TrackView<'_> {
    TrackView {
        rows: &track.rows[..track.steps.partition_point(|&s| s <= step)],
        track,
    }
}

impl TrackView<'_> {
    fn len(&self) -> usize {
        self.rows.len()
    }

    /// The centres of cell `id` where it is present, in sample order.
    fn path(&self, id: i32) -> impl Iterator<Item = (f64, f64)> + '_ {
        let k = self.track.column_of(id as u32);
        self.rows.iter().filter_map(move |r| {
            k.and_then(|k| r.get(k).copied())
                .filter(|&p| tissue_ecs_analysis::msd::present(p))
        })
    }
}

/// Per-cell values with the quantity's name.
type PerCell = (Vec<f64>, &'static str);

/// One frame to draw.
struct Frame<'a> {
    step: i64,
    time: f64,
    beads: &'a Beads,
    /// The cell id of each ring.
    ids: &'a [i32],
}

fn needs_track(opts: &RenderOptions) -> bool {
    opts.trajectories || opts.arrows || opts.color == ColorBy::Mobility
}

/// The centre samples from `opts.from` to `to` when the picture needs them (mobility,
/// trajectories, arrows).
fn read_track(dir: &Path, opts: &RenderOptions, to: Option<i64>) -> Result<Track, AnalyzeError> {
    let mut track = Track::default();
    if needs_track(opts) {
        for_each_cells_sample(dir, opts.from, to, |s, ids, c, _, _| {
            track.push(s, ids, &c);
            Ok(())
        })?;
    }
    Ok(track)
}

/// The colouring's values of a frame: per cell (with the quantity's name; NaN where the
/// lineage is not known) or per bond.
fn values(
    info: &RunInfo,
    lineage: Option<&Lineage>,
    frame: &Frame<'_>,
    track: TrackView<'_>,
    color: ColorBy,
) -> (Option<PerCell>, Option<Vec<f64>>) {
    let (beads, ids) = (frame.beads, frame.ids);
    let n = beads.cells();
    let rings = || (0..n).map(|a| (a, beads.ring(a)));
    let root = |a: usize| lineage.map_or(Some(ids[a]), |l| l.root(ids[a]));
    // A cell's rest length is its first ancestor's (daughters inherit their mother's).
    let fallback = info.l0.first().copied().unwrap_or(0.0);
    let l0 = |a: usize| {
        root(a)
            .and_then(|r| info.l0.get(r as usize).copied())
            .unwrap_or(fallback)
    };
    let per_cell: Option<PerCell> = match color {
        ColorBy::Shape => {
            let shape = rings().map(|(_, (x, y))| tissue_ecs_kernels::geometry::shape_index(x, y));
            Some((shape.collect(), "shape index"))
        }
        ColorBy::Z => {
            let search =
                tissue_ecs_kernels::geometry::search_side(info.side, info.rigid, info.rc_adh);
            let z = coordination_from_pairs(&contact_pairs(beads, search, info.rc_adh), n);
            Some((z.iter().map(|&z| f64::from(z)).collect(), "Z"))
        }
        ColorBy::Mobility => {
            // Each cell's path over the samples it lived in, over the sum of every cell's.
            let path = tissue_ecs_analysis::msd::path_lengths(track.rows);
            let total: f64 = path.iter().sum::<f64>().max(1e-300);
            let of = |a: usize| {
                let k = track.track.column_of(ids[a] as u32);
                k.and_then(|k| path.get(k)).map_or(0.0, |p| p / total)
            };
            Some(((0..n).map(of).collect(), "mobility"))
        }
        ColorBy::Lineage => {
            let roots = (0..n).map(|a| root(a).map_or(f64::NAN, f64::from));
            Some((roots.collect(), "lineage"))
        }
        ColorBy::Generation => {
            let generation = |a: usize| {
                let known = lineage.and_then(|l| l.generation(ids[a]));
                known.map_or(f64::NAN, f64::from)
            };
            Some(((0..n).map(generation).collect(), "generation"))
        }
        ColorBy::Tension | ColorBy::None => None,
    };
    let bond_tension = (color == ColorBy::Tension).then(|| {
        let bonds = rings().flat_map(|(a, (x, y))| {
            let l0 = l0(a);
            tissue_ecs_kernels::geometry::bond_lengths(x, y).map(move |l| (l - l0).abs())
        });
        bonds.collect()
    });
    (per_cell, bond_tension)
}

/// The range of the colouring's values in a frame (`None` without a colouring).
fn value_range(
    per_cell: Option<&(Vec<f64>, &str)>,
    bonds: Option<&Vec<f64>>,
) -> Option<(f64, f64)> {
    let values: Option<&[f64]> = per_cell
        .map(|v| v.0.as_slice())
        .or(bonds.map(Vec::as_slice));
    values.map(|v| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    })
}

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
fn draw(
    info: &RunInfo,
    lineage: Option<&Lineage>,
    frame: &Frame<'_>,
    track: &Track,
    opts: &RenderOptions,
    range: Option<(f64, f64)>,
    movie: bool,
) -> Result<Pixmap, String> {
    let (step, beads) = (frame.step, frame.beads);
    let n = beads.cells();
    if matches!(opts.color, ColorBy::Lineage | ColorBy::Generation) && lineage.is_none() {
        return Err(
            "lineage and generation colour a growing tissue: the run has no lineage \
                    table (its scene has no growth)"
                .into(),
        );
    }
    // A tissue that never changed has the manifest's cells; a growing one its own.
    if lineage.is_none() && n != info.l0.len() {
        return Err(format!(
            "frame at step {step} has {n} cells, the run {}",
            info.l0.len()
        ));
    }
    let track = up_to(track, step);
    // A movie's first frames may precede the second sample: drawn without the track.
    if needs_track(opts) && track.len() < 2 && !movie {
        return Err(format!(
            "trajectories, arrows and mobility need at least two cell samples up to step \
             {step} (found {})",
            track.len()
        ));
    }
    let (per_cell, bond_tension) = values(info, lineage, frame, track, opts.color);
    // Lineages are categories: no colour bar.
    let range = value_range(per_cell.as_ref(), bond_tension.as_ref())
        .filter(|_| opts.color != ColorBy::Lineage)
        .map(|own| range.unwrap_or(own))
        .map(|(lo, hi)| (lo, if hi > lo { hi } else { lo + 1.0 }));
    let size = opts.size.max(200);
    let bar_h = if range.is_some() { 90 } else { 0 };
    let mut pix = Pixmap::new(size, size + bar_h)
        .ok_or_else(|| format!("cannot make a {size} x {size} image"))?;
    pix.fill(Color::WHITE);
    let mut clip = tiny_skia::Mask::new(pix.width(), pix.height())
        .ok_or_else(|| "cannot make a mask".to_string())?;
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

/// Which frames a movie shows, and how fast.
#[derive(Clone, Debug)]
pub struct MovieOptions {
    /// First frame's step (`None`: the first frame).
    pub from: Option<i64>,
    /// Last frame's step (`None`: the last frame).
    pub to: Option<i64>,
    /// Every k-th frame of that range.
    pub every: usize,
    /// Frames per second.
    pub fps: u32,
}

/// What a movie holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MovieReport {
    /// Frames drawn.
    pub frames: usize,
    /// Image width and height in pixels.
    pub size: (u32, u32),
    /// `gif` (written here) or `ffmpeg` (MP4 and the other containers ffmpeg writes).
    pub encoder: &'static str,
}

/// Where a movie's frames go.
enum Encoder {
    Gif(gif::Encoder<std::io::BufWriter<std::fs::File>>, u16),
    Ffmpeg(std::process::Child),
}

impl Encoder {
    fn open(path: &Path, tmp: &Path, size: (u32, u32), fps: u32) -> Result<Self, String> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        if ext == "gif" {
            let (w, h) = (
                u16::try_from(size.0).map_err(|_| "a GIF is at most 65535 pixels wide")?,
                u16::try_from(size.1).map_err(|_| "a GIF is at most 65535 pixels high")?,
            );
            let file = std::fs::File::create(tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
            let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[])
                .map_err(|e| e.to_string())?;
            enc.set_repeat(gif::Repeat::Infinite)
                .map_err(|e| e.to_string())?;
            // GIF delays are in hundredths of a second.
            let delay = (100 / fps.max(1)).max(2) as u16;
            return Ok(Self::Gif(enc, delay));
        }
        if !["mp4", "mkv", "mov", "webm", "avi"].contains(&ext.as_str()) {
            return Err(format!(
                "{}: the movie's format comes from its extension: .gif (written here) or .mp4, \
                 .mkv, .mov, .webm, .avi (through ffmpeg)",
                path.display()
            ));
        }
        let codec: &[&str] = if ext == "webm" {
            &["-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "32"]
        } else {
            &["-c:v", "libx264", "-crf", "20", "-pix_fmt", "yuv420p"]
        };
        let child = std::process::Command::new("ffmpeg")
            .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba"])
            .args(["-s", &format!("{}x{}", size.0, size.1)])
            .args(["-framerate", &fps.max(1).to_string(), "-i", "-"])
            // Even dimensions, as yuv420p needs.
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white"])
            .args(codec)
            .args(["-f", if ext == "mkv" { "matroska" } else { ext.as_str() }])
            .arg(tmp)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| {
                format!(
                    "{}: cannot start ffmpeg ({e}); install it, or write a .gif, which needs nothing",
                    path.display()
                )
            })?;
        Ok(Self::Ffmpeg(child))
    }

    fn name(&self) -> &'static str {
        match self {
            Self::Gif(..) => "gif",
            Self::Ffmpeg(_) => "ffmpeg",
        }
    }

    fn push(&mut self, pix: &Pixmap) -> Result<(), String> {
        match self {
            Self::Gif(enc, delay) => {
                // Opaque pixels: premultiplied RGBA is plain RGBA.
                let mut rgba = pix.data().to_vec();
                let (w, h) = (pix.width() as u16, pix.height() as u16);
                let mut frame = gif::Frame::from_rgba_speed(w, h, &mut rgba, 10);
                frame.delay = *delay;
                enc.write_frame(&frame).map_err(|e| e.to_string())
            }
            Self::Ffmpeg(child) => {
                use std::io::Write;
                let stdin = child.stdin.as_mut().ok_or("ffmpeg has no input")?;
                stdin
                    .write_all(pix.data())
                    .map_err(|e| format!("ffmpeg stopped reading frames: {e}"))
            }
        }
    }

    fn finish(self) -> Result<(), String> {
        match self {
            Self::Gif(enc, _) => {
                use std::io::Write;
                let mut w = enc.into_inner().map_err(|e| e.to_string())?;
                w.flush().map_err(|e| e.to_string())
            }
            Self::Ffmpeg(mut child) => {
                drop(child.stdin.take());
                let out = child.wait_with_output().map_err(|e| e.to_string())?;
                if out.status.success() {
                    Ok(())
                } else {
                    Err(format!(
                        "ffmpeg failed: {}",
                        String::from_utf8_lossy(&out.stderr).trim()
                    ))
                }
            }
        }
    }
}

/// Renders frames of the run in `dir` into an animated file `out`: `.gif` written here, `.mp4`
/// (and `.mkv`, `.mov`, `.webm`, `.avi`) through `ffmpeg`. Every frame has the colouring of
/// `opts` on one colour bar over the whole movie, and its step and time. Frames are read, drawn
/// and encoded one at a time (two passes over the frames table: the colour range, then the
/// pictures), so memory does not grow with the number of frames. `progress(done, total)` is
/// called after each frame. The file appears complete or not at all.
///
/// # Errors
/// Missing run files, no frame in the range, an unknown extension, no ffmpeg for a video
/// format, or a failed write.
pub fn movie(
    dir: &Path,
    opts: &RenderOptions,
    movie: &MovieOptions,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<MovieReport, AnalyzeError> {
    let fail = AnalyzeError::run_in(dir);
    let (info, _) = run_info(dir)?;
    let track = read_track(dir, opts, movie.to)?;
    let lineage = Lineage::read(dir)?;
    let parts = output::table_parts(&dir.join("frames"))?;
    // Pass 1: which frames, and the colour range over all of them.
    let mut selected = 0usize;
    let mut range: Option<(f64, f64)> = None;
    for_each_movie_frame(dir, &parts, movie, |frame| {
        selected += 1;
        let prefix = up_to(&track, frame.step);
        if needs_track(opts) && prefix.len() < 2 {
            return Ok(()); // drawn without the track, as `draw` does
        }
        let (cells, bonds) = values(&info, lineage.as_ref(), &frame, prefix, opts.color);
        if let Some((lo, hi)) = value_range(cells.as_ref(), bonds.as_ref()) {
            range = Some(range.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
        }
        Ok(())
    })?;
    if selected == 0 {
        return Err(fail(format!(
            "no frames between steps {} and {}",
            movie.from.map_or("the first".into(), |s| s.to_string()),
            movie.to.map_or("the last".into(), |s| s.to_string())
        )));
    }
    // Pass 2: draw and encode.
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| fail(format!("{}: {e}", parent.display())))?;
    }
    let name = out
        .file_name()
        .map_or_else(|| "movie".into(), |n| n.to_string_lossy().into_owned());
    let tmp = out.with_file_name(format!(".{name}.tmp"));
    let mut encoder: Option<Encoder> = None;
    let mut done = 0usize;
    let mut size = (0, 0);
    let drawn = for_each_movie_frame(dir, &parts, movie, |frame| {
        let pix = draw(&info, lineage.as_ref(), &frame, &track, opts, range, true);
        let pix = pix.map_err(fail)?;
        if encoder.is_none() {
            size = (pix.width(), pix.height());
            encoder = Some(Encoder::open(out, &tmp, size, movie.fps).map_err(fail)?);
        }
        if let Some(enc) = encoder.as_mut() {
            enc.push(&pix).map_err(fail)?;
        }
        done += 1;
        progress(done, selected);
        Ok(())
    });
    let encoder_name = encoder.as_ref().map_or("gif", Encoder::name);
    let finished = match (drawn, encoder) {
        (Ok(_), Some(enc)) => enc.finish().map_err(fail),
        (Err(e), enc) => {
            if let Some(enc) = enc {
                let _ = enc.finish();
            }
            Err(e)
        }
        (Ok(_), None) => Err(fail("no frames drawn".into())),
    };
    if let Err(e) = finished {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    Ok(MovieReport {
        frames: done,
        size,
        encoder: encoder_name,
    })
}

/// Calls `each` with every `movie.every`-th frame of the movie's range, in step order.
fn for_each_movie_frame(
    dir: &Path,
    parts: &[PathBuf],
    movie: &MovieOptions,
    mut each: impl FnMut(Frame<'_>) -> Result<(), AnalyzeError>,
) -> Result<usize, AnalyzeError> {
    let every = movie.every.max(1);
    let mut seen = 0usize;
    for_each_frame_in(
        dir,
        parts,
        movie.from,
        movie.to,
        |step, _, time, beads, ids| {
            seen += 1;
            if !(seen - 1).is_multiple_of(every) {
                return Ok(());
            }
            each(Frame {
                step,
                time,
                beads,
                ids,
            })
        },
    )
}

/// Default image path: `RUN_DIR/render/step-S-COLOR.png`.
#[must_use]
pub fn default_output(dir: &Path, step: Option<i64>, color: ColorBy) -> PathBuf {
    let name = format!("{color:?}").to_lowercase();
    dir.join("render").join(match step {
        Some(s) => format!("step-{s}-{name}.png"),
        None => format!("last-{name}.png"),
    })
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
