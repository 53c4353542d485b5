//! Movies: the frames of a run drawn on one colour bar and encoded one at a time, as GIF here
//! or through ffmpeg.

use std::path::{Path, PathBuf};

use tiny_skia::Pixmap;

use tissue_ecs_analysis::run::{AnalyzeError, Lineage, for_each_frame_in, run_info};
use tissue_ecs_model::output;

use super::RenderOptions;
use super::draw::draw;
use super::values::{Frame, needs_track, read_track, up_to, value_range, values};
use crate::error::{RenderError, Unfit};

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
    fn open(path: &Path, tmp: &Path, size: (u32, u32), fps: u32) -> Result<Self, RenderError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        let encode = RenderError::encode::<gif::EncodingError>(path);
        let unfit = |why| RenderError::Unfit {
            dir: path.parent().unwrap_or(Path::new("")).to_path_buf(),
            why,
        };
        if ext == "gif" {
            let (w, h) = match (u16::try_from(size.0), u16::try_from(size.1)) {
                (Ok(w), Ok(h)) => (w, h),
                _ => return Err(unfit(Unfit::GifSize(size.0, size.1))),
            };
            let file = std::fs::File::create(tmp).map_err(RenderError::io(tmp))?;
            let mut enc =
                gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[]).map_err(encode)?;
            enc.set_repeat(gif::Repeat::Infinite).map_err(encode)?;
            // GIF delays are in hundredths of a second.
            let delay = (100 / fps.max(1)).max(2) as u16;
            return Ok(Self::Gif(enc, delay));
        }
        if !["mp4", "mkv", "mov", "webm", "avi"].contains(&ext.as_str()) {
            return Err(unfit(Unfit::Format(path.to_path_buf())));
        }
        let codec: &[&str] = if ext == "webm" {
            &["-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "32"]
        } else {
            &["-c:v", "libx264", "-crf", "20", "-pix_fmt", "yuv420p"]
        };
        let child = std::process::Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgba",
            ])
            .args(["-s", &format!("{}x{}", size.0, size.1)])
            .args(["-framerate", &fps.max(1).to_string(), "-i", "-"])
            // Even dimensions, as yuv420p needs.
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white"])
            .args(codec)
            .args([
                "-f",
                if ext == "mkv" {
                    "matroska"
                } else {
                    ext.as_str()
                },
            ])
            .arg(tmp)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map_err(|source| RenderError::NoFfmpeg {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Self::Ffmpeg(child))
    }

    fn name(&self) -> &'static str {
        match self {
            Self::Gif(..) => "gif",
            Self::Ffmpeg(_) => "ffmpeg",
        }
    }

    /// Encodes one picture; `path` is the movie's file, for the error.
    fn push(&mut self, pix: &Pixmap, path: &Path) -> Result<(), RenderError> {
        match self {
            Self::Gif(enc, delay) => {
                // Opaque pixels: premultiplied RGBA is plain RGBA.
                let mut rgba = pix.data().to_vec();
                let (w, h) = (pix.width() as u16, pix.height() as u16);
                let mut frame = gif::Frame::from_rgba_speed(w, h, &mut rgba, 10);
                frame.delay = *delay;
                enc.write_frame(&frame).map_err(RenderError::encode(path))
            }
            Self::Ffmpeg(child) => {
                use std::io::Write;
                let stdin = child
                    .stdin
                    .as_mut()
                    .ok_or_else(|| RenderError::Ffmpeg("it has no input".into()))?;
                stdin
                    .write_all(pix.data())
                    .map_err(|e| RenderError::Ffmpeg(format!("it stopped reading frames ({e})")))
            }
        }
    }

    /// Ends the file; `path` is the movie's file, for the error.
    fn finish(self, path: &Path) -> Result<(), RenderError> {
        let io = RenderError::io(path);
        match self {
            Self::Gif(enc, _) => {
                use std::io::Write;
                let mut w = enc.into_inner().map_err(RenderError::encode(path))?;
                w.flush().map_err(io)
            }
            Self::Ffmpeg(mut child) => {
                drop(child.stdin.take());
                let out = child.wait_with_output().map_err(io)?;
                if out.status.success() {
                    Ok(())
                } else {
                    Err(RenderError::Ffmpeg(
                        String::from_utf8_lossy(&out.stderr).trim().to_string(),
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
) -> Result<MovieReport, RenderError> {
    let unfit = |why| RenderError::Unfit {
        dir: dir.to_path_buf(),
        why,
    };
    let no_frames = || {
        unfit(Unfit::NoFrames {
            from: movie.from.map_or("the first".into(), |s| s.to_string()),
            to: movie.to.map_or("the last".into(), |s| s.to_string()),
        })
    };
    let (info, _) = run_info(dir)?;
    let track = read_track(dir, opts, movie.to)?;
    let lineage = Lineage::read(dir)?;
    let parts = output::table_parts(&dir.join("frames"))?;
    // Pass 1: which frames, and the colour range over all of them.
    let mut selected = 0usize;
    let mut range: Option<(f64, f64)> = None;
    for_each_movie_frame::<AnalyzeError>(dir, &parts, movie, |frame| {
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
        return Err(no_frames());
    }
    // Pass 2: draw and encode.
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(RenderError::io(parent))?;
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
        let pix = pix.map_err(unfit)?;
        if encoder.is_none() {
            size = (pix.width(), pix.height());
            encoder = Some(Encoder::open(out, &tmp, size, movie.fps)?);
        }
        if let Some(enc) = encoder.as_mut() {
            enc.push(&pix, out)?;
        }
        done += 1;
        progress(done, selected);
        Ok(())
    });
    let encoder_name = encoder.as_ref().map_or("gif", Encoder::name);
    let finished = match (drawn, encoder) {
        (Ok(_), Some(enc)) => enc.finish(out),
        (Err(e), enc) => {
            if let Some(enc) = enc {
                let _ = enc.finish(out);
            }
            Err(e)
        }
        (Ok(_), None) => Err(no_frames()),
    };
    if let Err(e) = finished {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(RenderError::io(out))?;
    Ok(MovieReport {
        frames: done,
        size,
        encoder: encoder_name,
    })
}

/// Calls `each` with every `movie.every`-th frame of the movie's range, in step order.
fn for_each_movie_frame<E: From<AnalyzeError>>(
    dir: &Path,
    parts: &[PathBuf],
    movie: &MovieOptions,
    mut each: impl FnMut(Frame<'_>) -> Result<(), E>,
) -> Result<usize, E> {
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
