//! `tissue-ecs export RUN --vtk DIR`: a run's frames as VTK XML PolyData, the format ParaView
//! and OVITO read, with a `.pvd` time series of each.
//!
//! Two files per frame, so that every array belongs to one kind of VTK cell: `cells_S.vtp` (each
//! cell a closed polygon through its beads, with the per-cell fields) and `bonds_S.vtp` (each
//! bond a line between two beads, with its tension), over the same points (the beads). In a
//! periodic box each cell is drawn wrapped into the box by its centre, its ring kept whole;
//! `images` adds the periodic copies of the cells that cross an edge, so the box looks as the
//! periodic tissue fills it. The frames are streamed: memory holds one table part at a time, not
//! the run. The directory appears complete or not at all (written under a temporary name and
//! renamed at the end).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, PolyDataPiece, Version, VertexNumbers, Vtk,
};

use tissue_ecs_analysis::contacts::{contact_pairs, coordination_from_pairs};
use tissue_ecs_analysis::run::{
    AnalyzeError, Lineage, RestLengths, UnknownRestLength, for_each_frame_in, run_info,
};

use crate::error::RenderError;
use tissue_ecs_kernels::geometry;
use tissue_ecs_model::manifest::RunStatus;
use tissue_ecs_model::output;
use tissue_ecs_model::tissue::Beads;

/// Which frames, and how.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VtkOptions {
    /// First step exported (default: the first frame).
    pub from: Option<i64>,
    /// Last step exported (default: the last frame).
    pub to: Option<i64>,
    /// Every n-th frame of the range (1: all; 0 is refused).
    pub every: usize,
    /// Add the periodic copies of cells that cross the box's edge.
    pub images: bool,
}

/// What an export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct VtkReport {
    /// Frames exported.
    pub frames: usize,
    /// Their first and last steps.
    pub steps: (i64, i64),
    /// The run's status when it is not `completed`: its frames are exported as far as written.
    pub unfinished: Option<RunStatus>,
    /// Bytes written.
    pub bytes: u64,
}

/// The file name of a frame's file: `cells_0000005000.vtp`.
#[must_use]
pub fn frame_file(kind: &str, step: i64) -> String {
    format!("{kind}_{step:010}.vtp")
}

/// One frame's rings as drawn: the points and, per polygon, the ring it is a copy of and its
/// periodic image index (0: the cell itself).
struct Drawn {
    points: Vec<f64>,
    /// Per polygon: (ring index, image, first point, bead count).
    polygons: Vec<(usize, u8, usize, usize)>,
}

fn draw(beads: &Beads, side: f64, rigid: bool, images: bool) -> Drawn {
    let mut d = Drawn {
        points: Vec::with_capacity(3 * beads.len()),
        polygons: Vec::with_capacity(beads.cells()),
    };
    let put = |d: &mut Drawn, a: usize, image: u8, x: &[f64], y: &[f64], (sx, sy): (f64, f64)| {
        let first = d.points.len() / 3;
        for (&x, &y) in x.iter().zip(y) {
            d.points.extend_from_slice(&[x + sx, y + sy, 0.0]);
        }
        d.polygons.push((a, image, first, x.len()));
    };
    for a in 0..beads.cells() {
        let (x, y) = beads.ring(a);
        if rigid {
            put(&mut d, a, 0, x, y, (0.0, 0.0));
            continue;
        }
        // Wrapped by the centre, so that the ring stays whole.
        let (cx, cy) = geometry::centre(x, y);
        let shift = (-(cx / side).floor() * side, -(cy / side).floor() * side);
        put(&mut d, a, 0, x, y, shift);
        if !images {
            continue;
        }
        let span = |v: &[f64], s: f64| {
            let lo = v.iter().fold(f64::INFINITY, |m, &q| m.min(q + s));
            let hi = v.iter().fold(f64::NEG_INFINITY, |m, &q| m.max(q + s));
            (lo, hi)
        };
        let ((xlo, xhi), (ylo, yhi)) = (span(x, shift.0), span(y, shift.1));
        let mut image = 0u8;
        for i in -1i32..=1 {
            for j in -1i32..=1 {
                if i == 0 && j == 0 {
                    continue;
                }
                let (ox, oy) = (f64::from(i) * side, f64::from(j) * side);
                let meets = xlo + ox < side && xhi + ox > 0.0 && ylo + oy < side && yhi + oy > 0.0;
                if meets {
                    image += 1;
                    put(&mut d, a, image, x, y, (shift.0 + ox, shift.1 + oy));
                }
            }
        }
    }
    d
}

fn ints(name: &str, v: Vec<i32>) -> Attribute {
    Attribute::scalars(name, 1).with_data(v)
}

fn floats(name: &str, v: Vec<f64>) -> Attribute {
    Attribute::scalars(name, 1).with_data(v)
}

fn write_vtp(path: &Path, piece: PolyDataPiece) -> Result<u64, RenderError> {
    let encode = RenderError::encode::<vtkio::xml::Error>(path);
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        byte_order: ByteOrder::LittleEndian,
        title: String::new(),
        file_path: None,
        data: DataSet::inline(piece),
    };
    let file = vtk
        .try_into_xml_format(vtkio::xml::Compressor::ZLib, 6)
        .map_err(encode)?;
    file.export(path).map_err(encode)?;
    Ok(std::fs::metadata(path).map_or(0, |m| m.len()))
}

/// Per cell of a frame, as the `cells` files carry them.
struct CellFields<'a> {
    ids: &'a [i32],
    lineage: Option<&'a Lineage>,
    z: Vec<u32>,
    mobility: Vec<f64>,
}

/// Writes one frame's two files into `frames_dir`; returns the bytes written.
fn write_frame(
    frames_dir: &Path,
    step: i64,
    beads: &Beads,
    fields: &CellFields<'_>,
    l0: &dyn Fn(i32) -> Result<f64, UnknownRestLength>,
    (side, rigid, images): (f64, bool, bool),
) -> Result<u64, RenderError> {
    let d = draw(beads, side, rigid, images);
    let per_polygon =
        |f: &dyn Fn(usize) -> f64| -> Vec<f64> { d.polygons.iter().map(|p| f(p.0)).collect() };
    let mut point_cell = Vec::with_capacity(d.points.len() / 3);
    let mut point_bead = Vec::with_capacity(d.points.len() / 3);
    let mut connectivity = Vec::with_capacity(d.points.len() / 3);
    let mut offsets = Vec::with_capacity(d.polygons.len());
    for &(a, _, first, n) in &d.polygons {
        for k in 0..n {
            point_cell.push(fields.ids[a]);
            point_bead.push(k as i32);
            connectivity.push((first + k) as u64);
        }
        offsets.push(connectivity.len() as u64);
    }
    let ring = |a: usize| beads.ring(a);
    // Each ring's area and perimeter once (its periodic copies share them); the shape index from
    // them, as `geometry::shape_index` forms it.
    let (area, perimeter): (Vec<f64>, Vec<f64>) = (0..beads.cells())
        .map(|a| {
            let (x, y) = ring(a);
            (geometry::area(x, y), geometry::perimeter(x, y))
        })
        .unzip();
    let mut cell_data = vec![
        ints("cell", d.polygons.iter().map(|p| fields.ids[p.0]).collect()),
        floats("area", per_polygon(&|a| area[a])),
        floats("perimeter", per_polygon(&|a| perimeter[a])),
        floats(
            "shape_index",
            per_polygon(&|a| perimeter[a] / area[a].abs().sqrt()),
        ),
        ints(
            "coordination",
            d.polygons.iter().map(|p| fields.z[p.0] as i32).collect(),
        ),
        floats("mobility", per_polygon(&|a| fields.mobility[a])),
    ];
    if let Some(l) = fields.lineage {
        let id = |p: &(usize, u8, usize, usize)| fields.ids[p.0];
        cell_data.push(ints(
            "parent",
            d.polygons
                .iter()
                .map(|p| l.parent(id(p)).flatten().unwrap_or(-1))
                .collect(),
        ));
        cell_data.push(ints(
            "generation",
            d.polygons
                .iter()
                .map(|p| l.generation(id(p)).unwrap_or(-1))
                .collect(),
        ));
    }
    if images {
        cell_data.push(ints(
            "image",
            d.polygons.iter().map(|p| i32::from(p.1)).collect(),
        ));
    }
    // The bonds: bead k to bead k + 1 of each drawn ring, closing the ring.
    let mut bond_conn = Vec::with_capacity(2 * connectivity.len());
    let mut bond_offsets = Vec::with_capacity(connectivity.len());
    let mut tension = Vec::with_capacity(connectivity.len());
    let mut length = Vec::with_capacity(connectivity.len());
    let mut bond_cell = Vec::with_capacity(connectivity.len());
    let mut bond_image = Vec::with_capacity(connectivity.len());
    for &(a, image, first, n) in &d.polygons {
        let id = fields.ids[a];
        let rest = l0(id)?;
        let (x, y) = ring(a);
        for (k, l) in geometry::bond_lengths(x, y).enumerate() {
            bond_conn.extend_from_slice(&[(first + k) as u64, (first + (k + 1) % n) as u64]);
            bond_offsets.push(bond_conn.len() as u64);
            tension.push((l - rest).abs());
            length.push(l);
            bond_cell.push(id);
            bond_image.push(i32::from(image));
        }
    }
    let mut bond_data = vec![
        floats("tension", tension),
        floats("length", length),
        ints("cell", bond_cell),
    ];
    if images {
        bond_data.push(ints("image", bond_image));
    }
    let point_data = || {
        vec![
            ints("cell", point_cell.clone()),
            ints("bead", point_bead.clone()),
        ]
    };
    let cells = PolyDataPiece {
        points: d.points.clone().into(),
        verts: None,
        lines: None,
        polys: Some(VertexNumbers::XML {
            connectivity,
            offsets,
        }),
        strips: None,
        data: Attributes {
            point: point_data(),
            cell: cell_data,
        },
    };
    let bonds = PolyDataPiece {
        points: d.points.into(),
        verts: None,
        lines: Some(VertexNumbers::XML {
            connectivity: bond_conn,
            offsets: bond_offsets,
        }),
        polys: None,
        strips: None,
        data: Attributes {
            point: point_data(),
            cell: bond_data,
        },
    };
    Ok(
        write_vtp(&frames_dir.join(frame_file("cells", step)), cells)?
            + write_vtp(&frames_dir.join(frame_file("bonds", step)), bonds)?,
    )
}

/// Writes a ParaView collection (`.pvd`): one dataset per frame at its time.
fn write_pvd(path: &Path, kind: &str, frames: &[(i64, f64)]) -> Result<u64, RenderError> {
    use quick_xml::events::{BytesDecl, Event};
    let io = RenderError::io(path);
    let xml = RenderError::encode::<quick_xml::Error>(path);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = quick_xml::Writer::new_with_indent(std::io::BufWriter::new(file), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", None, None)))
        .map_err(xml)?;
    w.create_element("VTKFile")
        .with_attributes([
            ("type", "Collection"),
            ("version", "0.1"),
            ("byte_order", "LittleEndian"),
        ])
        .write_inner_content::<_, quick_xml::Error>(|w| {
            w.create_element("Collection")
                .write_inner_content::<_, quick_xml::Error>(|w| {
                    for &(step, time) in frames {
                        let file = format!("frames/{}", frame_file(kind, step));
                        let time = format!("{time:?}");
                        w.create_element("DataSet")
                            .with_attributes([
                                ("timestep", time.as_str()),
                                ("group", ""),
                                ("part", "0"),
                                ("file", file.as_str()),
                            ])
                            .write_empty()?;
                    }
                    Ok(())
                })?;
            Ok(())
        })
        .map_err(xml)?;
    let mut inner = w.into_inner();
    inner.write_all(b"\n").map_err(io)?;
    inner.flush().map_err(io)?;
    Ok(std::fs::metadata(path).map_or(0, |m| m.len()))
}

/// The steps the run's frames span, for a message.
fn frame_span(dir: &Path, parts: &[PathBuf]) -> Option<(i64, i64, usize)> {
    let mut span: Option<(i64, i64, usize)> = None;
    for_each_frame_in::<AnalyzeError>(dir, parts, None, None, |step, _, _, _, _| {
        span = Some(span.map_or((step, step, 1), |(a, b, n)| {
            (a.min(step), b.max(step), n + 1)
        }));
        Ok(())
    })
    .ok()?;
    span
}

const NO_FRAMES: &str =
    "has no frames table (its scene wrote no frames; give it `output: (frames: ...)`)";

/// Exports the frames of the run in `dir` into the directory `out` (which must not exist):
/// `cells.pvd`, `bonds.pvd` and `frames/{cells,bonds}_STEP.vtp` (module docs).
/// `progress(done)` is called after each frame.
///
/// # Errors
/// No run or no `frames` table, no frame in the range, `out` already there, or a failed write;
/// nothing is left behind then.
pub fn export_vtk(
    dir: &Path,
    opts: &VtkOptions,
    out: &Path,
    progress: &mut dyn FnMut(usize),
) -> Result<VtkReport, RenderError> {
    let fail = |message: String| RenderError::from(AnalyzeError::run_in(dir)(message));
    let (info, _) = run_info(dir)?;
    let frames_table = dir.join("frames");
    let parts = output::table_parts(&frames_table).unwrap_or_default();
    if parts.is_empty() {
        return Err(fail(NO_FRAMES.into()));
    }
    if opts.every == 0 {
        return Err(fail("--every must be at least 1".into()));
    }
    if let (Some(a), Some(b)) = (opts.from, opts.to)
        && a > b
    {
        return Err(fail(format!("--from {a} is after --to {b}")));
    }
    if out.exists() {
        return Err(fail(format!(
            "{} already exists; remove it or give another directory",
            out.display()
        )));
    }
    let status = RunStatus::of(dir);
    let lineage = Lineage::read(dir)?;
    let rest = RestLengths::of_run(dir, &info)?;
    let name = out
        .file_name()
        .map_or_else(|| "vtk".into(), |n| n.to_string_lossy().into_owned());
    let tmp = out.with_file_name(format!(".{name}.partial"));
    if tmp.exists() {
        output::remove_dir(&tmp)?;
    }
    let frames_dir = tmp.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(RenderError::io(&frames_dir))?;
    let every = opts.every;
    let search = geometry::search_side(info.side, info.rigid, info.rc_adh);
    let mut path: HashMap<i32, ((f64, f64), f64)> = HashMap::new();
    let mut written: Vec<(i64, f64)> = Vec::new();
    let mut bytes = 0u64;
    let mut seen = 0usize;
    let result = for_each_frame_in::<RenderError>(
        dir,
        &parts,
        opts.from,
        opts.to,
        |step, _, _, beads, ids| {
            // Each cell's path since the first frame of the range, from every frame in it.
            let mut next = HashMap::with_capacity(ids.len());
            for (a, &id) in ids.iter().enumerate() {
                let (x, y) = beads.ring(a);
                let c = geometry::centre(x, y);
                let walked = path
                    .get(&id)
                    .map_or(0.0, |&(p, s)| s + (c.0 - p.0).hypot(c.1 - p.1));
                next.insert(id, (c, walked));
            }
            path = next;
            seen += 1;
            if !(seen - 1).is_multiple_of(every) {
                return Ok(());
            }
            let total: f64 = path.values().map(|v| v.1).sum();
            let mobility = ids
                .iter()
                .map(|id| {
                    let p = path.get(id).map_or(0.0, |v| v.1);
                    if total > 0.0 { p / total } else { 0.0 }
                })
                .collect();
            let fields = CellFields {
                ids,
                lineage: lineage.as_ref(),
                z: coordination_from_pairs(&contact_pairs(beads, search, info.rc_adh), ids.len()),
                mobility,
            };
            let l0 = |id: i32| rest.of(id as u32);
            bytes += write_frame(
                &frames_dir,
                step,
                beads,
                &fields,
                &l0,
                (info.side, info.rigid, opts.images),
            )?;
            written.push((step, step as f64 * info.dt));
            progress(written.len());
            Ok(())
        },
    );
    let finish = || -> Result<(), RenderError> {
        result?;
        if written.is_empty() {
            return Err(fail(match frame_span(dir, &parts) {
                None => NO_FRAMES.into(),
                Some((a, b, n)) => format!(
                    "no frames between steps {} and {}; its {n} frames span steps {a} - {b}",
                    opts.from.map_or("the first".into(), |s| s.to_string()),
                    opts.to.map_or("the last".into(), |s| s.to_string()),
                ),
            }));
        }
        for kind in ["cells", "bonds"] {
            bytes += write_pvd(&tmp.join(format!("{kind}.pvd")), kind, &written)?;
        }
        std::fs::rename(&tmp, out).map_err(RenderError::io(out))
    };
    if let Err(e) = finish() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    Ok(VtkReport {
        frames: written.len(),
        steps: (written[0].0, written[written.len() - 1].0),
        unfinished: (status != RunStatus::Completed).then_some(status),
        bytes,
    })
}
