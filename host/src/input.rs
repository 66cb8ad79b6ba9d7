//! Frames in: image directories, Y4M files or stdin, and everything else through an
//! `ffmpeg` subprocess (SPEC §4).
//!
//! | INPUT | read by | notes |
//! |---|---|---|
//! | a directory of images | the `image` crate | `.png .jpg .jpeg .pgm .ppm .pnm .pbm .tif .tiff .bmp`, sorted by file name; gray images stay gray, colour ones go to the core as RGB (eq. 3.1 there) |
//! | `FILE.y4m` | [`Y4mReader`] (here) | mono and 8-bit 4:2:0 / 4:2:2 / 4:4:4 / 4:1:1: the Y plane as stored |
//! | `-` | [`Y4mReader`] on stdin | as above |
//! | anything else | `ffmpeg … -f yuv4mpegpipe -pix_fmt gray -` | video files, `udp://`, `rtsp://`, `tcp://` … streams |
//!
//! [`Decoder`] runs the reading and decoding on its own thread and hands frames over a
//! small bounded channel, so the core works on frame k while frame k+1 is decoded. Its
//! [`Decoder::recv`] waits in short slices so that an interrupt or a stalled stream is
//! noticed within a tenth of a second.
//!
//! Errors ([`InputError`]) name the file, frame or byte offset and say what to do.
//! `SNOWLINE_FFMPEG` overrides the `ffmpeg` program (tests use it to simulate a machine
//! without ffmpeg).

use std::ffi::OsStr;
use std::fmt;
use std::io::{self, BufRead, BufReader, Read};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use snowline_core::ingest::Frame;

/// File extensions read as images in a frame directory.
pub const IMAGE_EXTENSIONS: &[&str] = &[
    "png", "jpg", "jpeg", "pgm", "ppm", "pnm", "pbm", "tif", "tiff", "bmp",
];

/// File extensions taken as clips when a directory of clips is given (batch mode).
pub const CLIP_EXTENSIONS: &[&str] = &[
    "y4m", "mp4", "mkv", "avi", "mov", "m4v", "ts", "mts", "webm", "mpg", "mpeg", "nut", "h264",
    "264", "flv", "wmv",
];

/// Largest frame a Y4M header may announce (pixels per side); beyond this the header is
/// taken as corrupt rather than allocating gigabytes.
pub const Y4M_MAX_SIDE: usize = 16384;

/// Frames decoded ahead of the core.
const QUEUE: usize = 4;

/// How long [`Decoder::recv`] sleeps between checks of the stop flag.
const POLL: Duration = Duration::from_millis(100);

/// What an INPUT argument names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// A directory of image files.
    ImageDir,
    /// A `.y4m` file.
    Y4mFile,
    /// Y4M on standard input (`-`).
    Stdin,
    /// A file ffmpeg decodes (MP4, MKV, …).
    FfmpegFile,
    /// A stream URL ffmpeg reads (`udp://…`).
    FfmpegStream,
}

impl InputKind {
    /// Short name used in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            InputKind::ImageDir => "image-dir",
            InputKind::Y4mFile => "y4m",
            InputKind::Stdin => "stdin-y4m",
            InputKind::FfmpegFile => "ffmpeg-file",
            InputKind::FfmpegStream => "ffmpeg-stream",
        }
    }

    /// Whether the input is live (no end known in advance).
    pub fn is_stream(self) -> bool {
        matches!(self, InputKind::Stdin | InputKind::FfmpegStream)
    }
}

/// A parsed INPUT argument.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputSpec {
    /// The argument as given.
    pub text: String,
    /// What it names.
    pub kind: InputKind,
}

impl InputSpec {
    /// Classifies `text`; a path that does not exist is an error (URLs and ffmpeg
    /// patterns containing `%` are passed to ffmpeg as they are).
    pub fn parse(text: &str) -> Result<InputSpec, InputError> {
        let kind = if text == "-" {
            InputKind::Stdin
        } else if is_url(text) {
            InputKind::FfmpegStream
        } else {
            let p = Path::new(text);
            match std::fs::metadata(p) {
                Ok(m) if m.is_dir() => InputKind::ImageDir,
                Ok(_) if has_ext(p, &["y4m"]) => InputKind::Y4mFile,
                Ok(_) => InputKind::FfmpegFile,
                Err(_) if text.contains('%') => InputKind::FfmpegFile,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    return Err(InputError::NotFound { path: text.into() })
                }
                Err(e) => {
                    return Err(InputError::Io {
                        what: text.into(),
                        message: e.to_string(),
                    })
                }
            }
        };
        Ok(InputSpec {
            text: text.into(),
            kind,
        })
    }

    /// The absolute path of a file or directory input (`None` for stdin and URLs).
    pub fn absolute_path(&self) -> Option<PathBuf> {
        match self.kind {
            InputKind::Stdin | InputKind::FfmpegStream => None,
            _ => std::fs::canonicalize(&self.text).ok(),
        }
    }

    /// The frame count when it is known before reading (image directories, Y4M files).
    pub fn frame_count_hint(&self) -> Option<u64> {
        match self.kind {
            InputKind::ImageDir => list_images(Path::new(&self.text))
                .ok()
                .map(|v| v.len() as u64),
            InputKind::Y4mFile => {
                let len = std::fs::metadata(&self.text).ok()?.len();
                let mut r = BufReader::new(std::fs::File::open(&self.text).ok()?);
                let h = Y4mHeader::read(&mut r).ok()?;
                let per = h.frame_bytes() as u64 + 6;
                Some(len.saturating_sub(h.header_len as u64) / per.max(1))
            }
            _ => None,
        }
    }
}

fn is_url(s: &str) -> bool {
    match s.find("://") {
        Some(i) if i > 0 => s[..i]
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '+' || c == '-' || c == '.'),
        _ => false,
    }
}

fn has_ext(p: &Path, exts: &[&str]) -> bool {
    p.extension()
        .and_then(OsStr::to_str)
        .is_some_and(|e| exts.iter().any(|x| x.eq_ignore_ascii_case(e)))
}

/// The clips of a batch directory: sub-directories holding images, and files with a
/// clip extension ([`CLIP_EXTENSIONS`]), sorted by name. Empty when `dir` holds no clip.
pub fn list_clips(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| !is_hidden(p))
        .filter(|p| {
            if p.is_dir() {
                list_images(p).is_ok_and(|v| !v.is_empty())
            } else {
                has_ext(p, CLIP_EXTENSIONS)
            }
        })
        .collect();
    v.sort();
    v
}

fn is_hidden(p: &Path) -> bool {
    p.file_name()
        .and_then(OsStr::to_str)
        .is_some_and(|n| n.starts_with('.'))
}

/// The image files of `dir`, sorted by file name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let rd = std::fs::read_dir(dir).map_err(|e| InputError::Io {
        what: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| !is_hidden(p) && p.is_file() && has_ext(p, IMAGE_EXTENSIONS))
        .collect();
    v.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    Ok(v)
}

/// Byte layout of a decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pixels {
    /// One byte per pixel.
    Gray,
    /// R, G, B bytes per pixel.
    Rgb,
}

/// One decoded input frame, owned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodedFrame {
    /// Row-major pixel bytes.
    pub data: Vec<u8>,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Byte layout.
    pub pixels: Pixels,
}

impl DecodedFrame {
    /// The frame as the core takes it.
    pub fn frame(&self) -> Frame<'_> {
        match self.pixels {
            Pixels::Gray => Frame::gray(&self.data, self.width, self.height),
            Pixels::Rgb => Frame::rgb(&self.data, self.width, self.height),
        }
    }

    /// Gray value of pixel (x, y) (RGB frames by eq. 3.1), for drawing overlays.
    pub fn gray_at(&self, x: usize, y: usize) -> u8 {
        let i = y * self.width + x;
        match self.pixels {
            Pixels::Gray => self.data[i],
            Pixels::Rgb => {
                let p = &self.data[3 * i..3 * i + 3];
                snowline_core::ingest::gray_of(p[0], p[1], p[2])
            }
        }
    }
}

/// An input that cannot be read, with what to do about it.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputError {
    /// The path does not exist.
    NotFound {
        /// The path as given.
        path: String,
    },
    /// A directory without image files.
    EmptyDir {
        /// The directory.
        path: String,
    },
    /// An image file that cannot be read or decoded.
    Image {
        /// The file.
        path: String,
        /// The decoder's message.
        message: String,
    },
    /// An image whose size differs from the first one's.
    MixedSizes {
        /// The odd file.
        path: String,
        /// Its size.
        size: (usize, usize),
        /// The first file.
        first: String,
        /// The first file's size.
        first_size: (usize, usize),
    },
    /// A malformed or truncated Y4M stream.
    Y4m {
        /// The file (or `stdin`).
        source: String,
        /// Byte offset of the problem.
        offset: u64,
        /// What is wrong there.
        message: String,
    },
    /// ffmpeg could not be started.
    FfmpegMissing {
        /// The program tried.
        program: String,
        /// The input that needed it.
        input: String,
    },
    /// ffmpeg ran and failed.
    FfmpegFailed {
        /// The input.
        input: String,
        /// Frames read before it failed.
        frames: u64,
        /// ffmpeg's exit status.
        status: String,
        /// The end of ffmpeg's own message.
        message: String,
    },
    /// Any other I/O failure.
    Io {
        /// What was being read.
        what: String,
        /// The OS message.
        message: String,
    },
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputError::NotFound { path } => write!(
                f,
                "{path}: no such file or directory (INPUT is a directory of images, a .y4m \
                 file, `-` for Y4M on stdin, a video file or a stream URL such as \
                 udp://127.0.0.1:5600)"
            ),
            InputError::EmptyDir { path } => write!(
                f,
                "{path}: the directory holds no image files (looked for .{}) and no clips",
                IMAGE_EXTENSIONS.join(", .")
            ),
            InputError::Image { path, message } => {
                write!(f, "cannot read image {path}: {message}")
            }
            InputError::MixedSizes {
                path,
                size,
                first,
                first_size,
            } => write!(
                f,
                "{path} is {}x{} but {first} is {}x{}: every frame of a clip must have the \
                 same size (move odd frames out of the directory)",
                size.0, size.1, first_size.0, first_size.1
            ),
            InputError::Y4m {
                source,
                offset,
                message,
            } => write!(f, "{source}: malformed Y4M at byte {offset}: {message}"),
            InputError::FfmpegMissing { program, input } => write!(
                f,
                "cannot run `{program}`, which is needed to read {input}: install ffmpeg \
                 (e.g. `apt-get install ffmpeg`), or give a directory of images or a .y4m file"
            ),
            InputError::FfmpegFailed {
                input,
                frames,
                status,
                message,
            } => {
                let msg = message.trim();
                let msg = if msg.is_empty() { "(no message)" } else { msg };
                if *frames == 0 {
                    write!(f, "ffmpeg could not read {input} ({status}): {msg}")
                } else {
                    write!(
                        f,
                        "ffmpeg failed after {frames} frames of {input} ({status}): {msg}"
                    )
                }
            }
            InputError::Io { what, message } => write!(f, "cannot read {what}: {message}"),
        }
    }
}

impl std::error::Error for InputError {}

/// A source of frames, read one at a time.
pub trait FrameSource: Send {
    /// The next frame, or `None` at the end of the input.
    fn next_frame(&mut self) -> Result<Option<DecodedFrame>, InputError>;
}

// ---------------------------------------------------------------------------------------
// Image directories

/// Frames from a directory of image files, in file-name order.
pub struct ImageDir {
    files: Vec<PathBuf>,
    pos: usize,
}

impl ImageDir {
    /// Lists `dir` and reads every file's header, so that an unreadable file or a size
    /// change is reported before any frame is processed.
    pub fn open(dir: &Path) -> Result<ImageDir, InputError> {
        let files = list_images(dir)?;
        if files.is_empty() {
            return Err(InputError::EmptyDir {
                path: dir.display().to_string(),
            });
        }
        let mut first: Option<(usize, usize)> = None;
        for p in &files {
            let (w, h) = image_dimensions(p)?;
            match first {
                None => first = Some((w, h)),
                Some(fs) if fs != (w, h) => {
                    return Err(InputError::MixedSizes {
                        path: p.display().to_string(),
                        size: (w, h),
                        first: files[0].display().to_string(),
                        first_size: fs,
                    })
                }
                Some(_) => {}
            }
        }
        Ok(ImageDir { files, pos: 0 })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// True when there are no frames (never, after a successful `open`).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

fn image_err(p: &Path, e: impl fmt::Display) -> InputError {
    InputError::Image {
        path: p.display().to_string(),
        message: e.to_string(),
    }
}

fn image_dimensions(p: &Path) -> Result<(usize, usize), InputError> {
    let r = image::ImageReader::open(p)
        .map_err(|e| image_err(p, e))?
        .with_guessed_format()
        .map_err(|e| image_err(p, e))?;
    let (w, h) = r.into_dimensions().map_err(|e| image_err(p, e))?;
    Ok((w as usize, h as usize))
}

/// Decodes one image file: gray images as gray, colour ones as RGB.
pub fn decode_image(p: &Path) -> Result<DecodedFrame, InputError> {
    let img = image::ImageReader::open(p)
        .map_err(|e| image_err(p, e))?
        .with_guessed_format()
        .map_err(|e| image_err(p, e))?
        .decode()
        .map_err(|e| image_err(p, e))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    Ok(if img.color().has_color() {
        DecodedFrame {
            data: img.into_rgb8().into_raw(),
            width,
            height,
            pixels: Pixels::Rgb,
        }
    } else {
        DecodedFrame {
            data: img.into_luma8().into_raw(),
            width,
            height,
            pixels: Pixels::Gray,
        }
    })
}

impl FrameSource for ImageDir {
    fn next_frame(&mut self) -> Result<Option<DecodedFrame>, InputError> {
        let Some(p) = self.files.get(self.pos) else {
            return Ok(None);
        };
        self.pos += 1;
        let f = decode_image(p)?;
        Ok(Some(f))
    }
}

// ---------------------------------------------------------------------------------------
// Y4M

/// Chroma layout of a Y4M stream (`C` tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chroma {
    /// Y only.
    Mono,
    /// 4:2:0 (any siting).
    C420,
    /// 4:2:2.
    C422,
    /// 4:4:4.
    C444,
    /// 4:4:4 with alpha.
    C444Alpha,
    /// 4:1:1.
    C411,
}

impl fmt::Display for Chroma {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Chroma::Mono => "mono",
            Chroma::C420 => "4:2:0",
            Chroma::C422 => "4:2:2",
            Chroma::C444 => "4:4:4",
            Chroma::C444Alpha => "4:4:4+alpha",
            Chroma::C411 => "4:1:1",
        })
    }
}

/// The stream header of a Y4M file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Y4mHeader {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Chroma layout.
    pub chroma: Chroma,
    /// Bytes of the header line including its newline.
    pub header_len: usize,
}

impl Y4mHeader {
    /// Bytes of one frame's planes (without the `FRAME` line).
    pub fn frame_bytes(&self) -> usize {
        let (w, h) = (self.width, self.height);
        let y = w * h;
        y + match self.chroma {
            Chroma::Mono => 0,
            Chroma::C420 => 2 * w.div_ceil(2) * h.div_ceil(2),
            Chroma::C422 => 2 * w.div_ceil(2) * h,
            Chroma::C444 => 2 * y,
            Chroma::C444Alpha => 3 * y,
            Chroma::C411 => 2 * w.div_ceil(4) * h,
        }
    }

    /// Reads and parses the header line; errors carry byte offsets from the start.
    pub fn read<R: BufRead>(r: &mut R) -> Result<Y4mHeader, (u64, String)> {
        const MAGIC: &[u8] = b"YUV4MPEG2";
        let line = read_line_capped(r, 4096).map_err(|e| (0, e))?;
        let Some(line) = line else {
            return Err((0, "empty input: expected a `YUV4MPEG2` header".into()));
        };
        let (body, complete) = line;
        if !body.starts_with(MAGIC) || body.get(MAGIC.len()).is_some_and(|&c| c != b' ') {
            let shown: String = String::from_utf8_lossy(&body[..body.len().min(16)]).into();
            return Err((
                0,
                format!("expected `YUV4MPEG2` at the start, found {shown:?} (not a Y4M stream)"),
            ));
        }
        if !complete {
            return Err((
                body.len() as u64,
                "the header line ends before its newline (truncated, or longer than 4096 bytes)"
                    .into(),
            ));
        }
        let mut width = None;
        let mut height = None;
        let mut chroma = Chroma::C420;
        let mut pos = MAGIC.len();
        for tok in body[MAGIC.len()..].split(|&c| c == b' ') {
            let at = pos as u64;
            pos += tok.len() + 1;
            let Some((&tag, val)) = tok.split_first() else {
                continue;
            };
            let val = std::str::from_utf8(val).unwrap_or("");
            let num = |what: &str| -> Result<usize, (u64, String)> {
                val.parse::<usize>()
                    .ok()
                    .filter(|&v| v > 0 && v <= Y4M_MAX_SIDE)
                    .ok_or((
                        at,
                        format!("bad {what} `{val}` (a whole number 1..={Y4M_MAX_SIDE})"),
                    ))
            };
            match tag {
                b'W' => width = Some(num("width")?),
                b'H' => height = Some(num("height")?),
                b'C' => {
                    chroma = match val {
                        "mono" => Chroma::Mono,
                        "420" | "420jpeg" | "420paldv" | "420mpeg2" => Chroma::C420,
                        "422" => Chroma::C422,
                        "444" => Chroma::C444,
                        "444alpha" => Chroma::C444Alpha,
                        "411" => Chroma::C411,
                        other => {
                            return Err((
                                at,
                                format!(
                                    "colour space `{other}` is not supported (8-bit mono, \
                                     420, 422, 444, 411 are); convert with \
                                     `ffmpeg -i IN -pix_fmt gray OUT.y4m`"
                                ),
                            ))
                        }
                    }
                }
                // F (rate), I (interlacing), A (aspect), X (extensions): not needed.
                _ => {}
            }
        }
        let width = width.ok_or((0, "the header has no width (W tag)".to_string()))?;
        let height = height.ok_or((0, "the header has no height (H tag)".to_string()))?;
        Ok(Y4mHeader {
            width,
            height,
            chroma,
            header_len: body.len() + 1,
        })
    }
}

/// Reads up to `cap` bytes through the next `\n`: `(bytes without the newline, whether
/// the newline was found)`, or `None` at a clean end of input.
fn read_line_capped<R: BufRead>(r: &mut R, cap: usize) -> Result<Option<(Vec<u8>, bool)>, String> {
    let mut v = Vec::new();
    let n = r
        .take(cap as u64)
        .read_until(b'\n', &mut v)
        .map_err(|e| e.to_string())?;
    if n == 0 {
        return Ok(None);
    }
    let complete = v.last() == Some(&b'\n');
    if complete {
        v.pop();
    }
    Ok(Some((v, complete)))
}

/// Reads as many bytes as possible into `buf` (short only at end of input).
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// A Y4M stream reader keeping the Y plane of each frame.
pub struct Y4mReader<R> {
    r: R,
    name: String,
    header: Option<Y4mHeader>,
    offset: u64,
    frame: u64,
}

impl<R: BufRead + Send> Y4mReader<R> {
    /// A reader over `r`; `name` (a path, or `stdin`) appears in errors. The header is
    /// read with the first frame.
    pub fn new(r: R, name: &str) -> Self {
        Self {
            r,
            name: name.into(),
            header: None,
            offset: 0,
            frame: 0,
        }
    }

    fn err(&self, offset: u64, message: String) -> InputError {
        InputError::Y4m {
            source: self.name.clone(),
            offset,
            message,
        }
    }

    /// The stream header (reading it if needed).
    pub fn header(&mut self) -> Result<Y4mHeader, InputError> {
        if let Some(h) = self.header {
            return Ok(h);
        }
        let h = Y4mHeader::read(&mut self.r).map_err(|(o, m)| self.err(o, m))?;
        self.offset = h.header_len as u64;
        self.header = Some(h);
        Ok(h)
    }
}

impl<R: BufRead + Send> FrameSource for Y4mReader<R> {
    fn next_frame(&mut self) -> Result<Option<DecodedFrame>, InputError> {
        let h = self.header()?;
        let at = self.offset;
        let line = read_line_capped(&mut self.r, 1024).map_err(|e| self.err(at, e))?;
        let Some((line, complete)) = line else {
            return Ok(None);
        };
        if !line.starts_with(b"FRAME") || line.get(5).is_some_and(|&c| c != b' ') {
            let shown: String = String::from_utf8_lossy(&line[..line.len().min(16)]).into();
            return Err(self.err(
                at,
                format!(
                    "expected `FRAME` (frame {}), found {shown:?}: the previous frame is \
                     longer than {}x{} {} announces, or the file is damaged",
                    self.frame, h.width, h.height, h.chroma
                ),
            ));
        }
        if !complete {
            return Err(self.err(
                at + line.len() as u64,
                format!(
                    "frame {} header ends before its newline (truncated)",
                    self.frame
                ),
            ));
        }
        self.offset += line.len() as u64 + 1;
        let ylen = h.width * h.height;
        let mut data = vec![0u8; ylen];
        let got =
            read_full(&mut self.r, &mut data).map_err(|e| self.err(self.offset, e.to_string()))?;
        let rest = (h.frame_bytes() - ylen) as u64;
        let skipped = if got == ylen {
            io::copy(&mut (&mut self.r).take(rest), &mut io::sink())
                .map_err(|e| self.err(self.offset, e.to_string()))?
        } else {
            0
        };
        let total = got as u64 + skipped;
        let want = h.frame_bytes() as u64;
        if total < want {
            return Err(self.err(
                self.offset + total,
                format!(
                    "frame {} is truncated: {total} of its {want} bytes ({}x{} {}) are \
                     there (frames before it were processed)",
                    self.frame, h.width, h.height, h.chroma
                ),
            ));
        }
        self.offset += want;
        self.frame += 1;
        Ok(Some(DecodedFrame {
            data,
            width: h.width,
            height: h.height,
            pixels: Pixels::Gray,
        }))
    }
}

// ---------------------------------------------------------------------------------------
// ffmpeg

/// The ffmpeg program: `$SNOWLINE_FFMPEG` or `ffmpeg`.
pub fn ffmpeg_program() -> String {
    std::env::var("SNOWLINE_FFMPEG").unwrap_or_else(|_| "ffmpeg".into())
}

/// Whether ffmpeg can be run here.
pub fn ffmpeg_available() -> bool {
    Command::new(ffmpeg_program())
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The arguments `snowline` gives ffmpeg to decode `input` to gray Y4M on stdout.
pub fn ffmpeg_args(input: &str, stream: bool) -> Vec<String> {
    let mut a: Vec<String> = ["-hide_banner", "-nostdin", "-loglevel", "error"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if stream {
        // A live stream has no end to probe to: decide on the format from ~1 s of data
        // so the first frames come out promptly.
        a.extend(
            ["-probesize", "100000", "-analyzeduration", "1000000"]
                .iter()
                .map(|s| s.to_string()),
        );
    }
    a.push("-i".into());
    a.push(input.into());
    a.extend(
        [
            "-map",
            "0:v:0",
            "-an",
            "-sn",
            "-f",
            "yuv4mpegpipe",
            "-pix_fmt",
            "gray",
            "-",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    a
}

/// Last lines of a child's stderr, collected on a thread.
#[derive(Clone, Default)]
struct StderrTail(Arc<Mutex<String>>);

impl StderrTail {
    fn collect<R: Read + Send + 'static>(&self, r: R) -> JoinHandle<()> {
        let buf = self.0.clone();
        std::thread::spawn(move || {
            let r = BufReader::new(r);
            for line in r.lines() {
                let Ok(line) = line else { break };
                let mut b = buf.lock().unwrap_or_else(|e| e.into_inner());
                b.push_str(&line);
                b.push('\n');
                if b.len() > 4000 {
                    let cut = b.len() - 3000;
                    let cut = (cut..b.len()).find(|&i| b.is_char_boundary(i)).unwrap_or(0);
                    b.replace_range(..cut, "…");
                }
            }
        })
    }

    fn text(&self) -> String {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// A running child process, shared between the reading thread (which waits for it at
/// the end of its output) and the owner (which kills it when stopping early).
#[derive(Clone)]
pub struct ChildHandle(Arc<Mutex<Option<Child>>>);

impl ChildHandle {
    /// Kills the child (if still running) and reaps it.
    pub fn kill(&self) {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(c) = g.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
        *g = None;
    }

    fn wait(&self) -> Option<std::process::ExitStatus> {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let s = g.as_mut().and_then(|c| c.wait().ok());
        *g = None;
        s
    }
}

/// Frames decoded by an ffmpeg subprocess.
pub struct Ffmpeg {
    y4m: Y4mReader<BufReader<std::process::ChildStdout>>,
    child: ChildHandle,
    stderr: StderrTail,
    stderr_thread: Option<JoinHandle<()>>,
    input: String,
    frames: u64,
    done: bool,
}

impl Ffmpeg {
    /// Starts ffmpeg on `input` (in its own process group, so a Ctrl-C at the terminal
    /// reaches snowline, which then stops ffmpeg itself at a frame boundary).
    pub fn spawn(input: &str, stream: bool) -> Result<Ffmpeg, InputError> {
        let program = ffmpeg_program();
        let mut child = Command::new(&program)
            .args(ffmpeg_args(input, stream))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .map_err(|_| InputError::FfmpegMissing {
                program: program.clone(),
                input: input.into(),
            })?;
        let stderr = StderrTail::default();
        let stderr_thread = child.stderr.take().map(|e| stderr.collect(e));
        let out = child.stdout.take().ok_or_else(|| InputError::Io {
            what: input.into(),
            message: "ffmpeg's output pipe is missing".into(),
        })?;
        Ok(Ffmpeg {
            y4m: Y4mReader::new(BufReader::with_capacity(1 << 16, out), "ffmpeg's output"),
            child: ChildHandle(Arc::new(Mutex::new(Some(child)))),
            stderr,
            stderr_thread,
            input: input.into(),
            frames: 0,
            done: false,
        })
    }

    /// A handle to stop ffmpeg from another thread.
    pub fn handle(&self) -> ChildHandle {
        self.child.clone()
    }

    fn failed(&mut self, status: String) -> InputError {
        // ffmpeg has exited: its stderr thread ends with ffmpeg's last words
        if let Some(t) = self.stderr_thread.take() {
            let _ = t.join();
        }
        InputError::FfmpegFailed {
            input: self.input.clone(),
            frames: self.frames,
            status,
            message: self.stderr.text(),
        }
    }
}

impl FrameSource for Ffmpeg {
    fn next_frame(&mut self) -> Result<Option<DecodedFrame>, InputError> {
        if self.done {
            return Ok(None);
        }
        match self.y4m.next_frame() {
            Ok(Some(f)) => {
                self.frames += 1;
                Ok(Some(f))
            }
            Ok(None) => {
                self.done = true;
                match self.child.wait() {
                    Some(s) if s.success() => {
                        if self.frames == 0 {
                            Err(self.failed("no video frames".into()))
                        } else {
                            Ok(None)
                        }
                    }
                    Some(s) => Err(self.failed(s.to_string())),
                    // killed by us: the owner is stopping
                    None => Ok(None),
                }
            }
            Err(e) => {
                self.done = true;
                // A broken stream from ffmpeg means ffmpeg failed; its message says why.
                match self.child.wait() {
                    Some(s) if !s.success() => Err(self.failed(s.to_string())),
                    None => Ok(None),
                    _ if self.frames == 0 => Err(self.failed("no video frames".into())),
                    _ => Err(e),
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// The decoding thread

/// What [`Decoder::recv`] returns.
#[derive(Debug)]
pub enum Next {
    /// A frame.
    Frame(DecodedFrame),
    /// The input ended.
    End,
    /// The input failed.
    Failed(InputError),
    /// No frame arrived within the stream timeout.
    Stalled,
    /// The stop flag was raised.
    Stopped,
}

/// Decodes an input on its own thread.
pub struct Decoder {
    rx: Receiver<Result<DecodedFrame, InputError>>,
    child: Option<ChildHandle>,
    busy_ns: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
    quit: Arc<AtomicBool>,
    /// A thread blocked reading stdin cannot be woken: do not wait for it when stopping.
    detach: bool,
}

impl Decoder {
    /// Opens `spec` and starts decoding. Image directories and Y4M files are checked
    /// here (headers, sizes); stdin and ffmpeg inputs report problems through
    /// [`Decoder::recv`].
    pub fn start(spec: &InputSpec) -> Result<Decoder, InputError> {
        let mut child = None;
        let source: Box<dyn FrameSource> = match spec.kind {
            InputKind::ImageDir => Box::new(ImageDir::open(Path::new(&spec.text))?),
            InputKind::Y4mFile => {
                let f = std::fs::File::open(&spec.text).map_err(|e| InputError::Io {
                    what: spec.text.clone(),
                    message: e.to_string(),
                })?;
                let mut r = Y4mReader::new(BufReader::with_capacity(1 << 16, f), &spec.text);
                r.header()?;
                Box::new(r)
            }
            InputKind::Stdin => Box::new(Y4mReader::new(
                BufReader::with_capacity(1 << 16, io::stdin()),
                "stdin",
            )),
            InputKind::FfmpegFile | InputKind::FfmpegStream => {
                let f = Ffmpeg::spawn(&spec.text, spec.kind == InputKind::FfmpegStream)?;
                child = Some(f.handle());
                Box::new(f)
            }
        };
        let mut d = Self::spawn(source, child);
        d.detach = spec.kind == InputKind::Stdin;
        Ok(d)
    }

    /// Runs `source` on a decoding thread.
    pub fn spawn(mut source: Box<dyn FrameSource>, child: Option<ChildHandle>) -> Decoder {
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let busy_ns = Arc::new(AtomicU64::new(0));
        let quit = Arc::new(AtomicBool::new(false));
        let (busy, q) = (busy_ns.clone(), quit.clone());
        let thread = std::thread::Builder::new()
            .name("snowline-decode".into())
            .spawn(move || loop {
                if q.load(Ordering::Relaxed) {
                    break;
                }
                let t = Instant::now();
                let r = source.next_frame();
                busy.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
                match r {
                    Ok(Some(f)) => {
                        if tx.send(Ok(f)).is_err() {
                            break;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        break;
                    }
                }
            })
            .ok();
        Decoder {
            rx,
            child,
            busy_ns,
            thread,
            quit,
            detach: false,
        }
    }

    /// The next frame, waiting at most `timeout` (forever with `None`) and returning
    /// early when `stop` is raised.
    pub fn recv(&self, timeout: Option<Duration>, stop: &AtomicBool) -> Next {
        let start = Instant::now();
        loop {
            if stop.load(Ordering::Relaxed) {
                return Next::Stopped;
            }
            let slice = match timeout {
                Some(t) => match t.checked_sub(start.elapsed()) {
                    Some(left) if !left.is_zero() => left.min(POLL),
                    _ => return Next::Stalled,
                },
                None => POLL,
            };
            match self.rx.recv_timeout(slice) {
                Ok(Ok(f)) => return Next::Frame(f),
                Ok(Err(e)) => return Next::Failed(e),
                Err(RecvTimeoutError::Disconnected) => return Next::End,
                Err(RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// Total time the decoding thread spent reading and decoding.
    pub fn busy(&self) -> Duration {
        Duration::from_nanos(self.busy_ns.load(Ordering::Relaxed))
    }

    /// Stops decoding: kills ffmpeg, if any, and lets the thread finish.
    pub fn stop(&mut self) {
        self.quit.store(true, Ordering::Relaxed);
        if let Some(c) = &self.child {
            c.kill();
        }
        // Drain so a thread blocked on a full channel wakes up and sees `quit`.
        while self.rx.try_recv().is_ok() {}
        if let Some(t) = self.thread.take() {
            if !self.detach || t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        self.stop();
    }
}

/// FNV-1a (64-bit) over every decoded frame: its width and height (u32 little-endian),
/// layout byte (0 gray, 1 RGB) and pixel bytes, in order. Recorded in `summary.json`
/// so a replay can prove it saw the same frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHash(u64);

impl Default for FrameHash {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameHash {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// The hash of no frames.
    pub const fn new() -> Self {
        Self(Self::OFFSET)
    }

    fn bytes(&mut self, b: &[u8]) {
        let mut h = self.0;
        for &x in b {
            h ^= x as u64;
            h = h.wrapping_mul(Self::PRIME);
        }
        self.0 = h;
    }

    /// Adds one frame.
    pub fn update(&mut self, f: &DecodedFrame) {
        self.bytes(&(f.width as u32).to_le_bytes());
        self.bytes(&(f.height as u32).to_le_bytes());
        self.bytes(&[match f.pixels {
            Pixels::Gray => 0,
            Pixels::Rgb => 1,
        }]);
        self.bytes(&f.data);
    }

    /// `fnv1a64:` and 16 hex digits.
    pub fn text(&self) -> String {
        format!("fnv1a64:{:016x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn y4m(header: &str, frames: &[Vec<u8>]) -> Vec<u8> {
        let mut v = header.as_bytes().to_vec();
        for f in frames {
            v.extend_from_slice(b"FRAME\n");
            v.extend_from_slice(f);
        }
        v
    }

    fn read_all(bytes: &[u8]) -> Result<Vec<DecodedFrame>, InputError> {
        let mut r = Y4mReader::new(io::Cursor::new(bytes.to_vec()), "t.y4m");
        let mut v = Vec::new();
        while let Some(f) = r.next_frame()? {
            v.push(f);
        }
        Ok(v)
    }

    #[test]
    fn y4m_420_keeps_the_y_plane_and_skips_chroma() {
        let f0: Vec<u8> = (0..4 * 3)
            .map(|i| i as u8)
            .chain([200; 2 * 2 * 2])
            .collect();
        let f1: Vec<u8> = (0..4 * 3).map(|i| 50 + i as u8).chain([9; 8]).collect();
        let v = read_all(&y4m("YUV4MPEG2 W4 H3 F25:1 Ip A1:1 C420jpeg\n", &[f0, f1])).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].data, (0..12).map(|i| i as u8).collect::<Vec<_>>());
        assert_eq!(v[1].data[0], 50);
        assert_eq!((v[1].width, v[1].height), (4, 3));
    }

    #[test]
    fn y4m_mono_and_default_chroma_sizes() {
        let v = read_all(&y4m(
            "YUV4MPEG2 W2 H2 Cmono XYSCSS=MONO\n",
            &[vec![1, 2, 3, 4]],
        ))
        .unwrap();
        assert_eq!(v[0].data, vec![1, 2, 3, 4]);
        // no C tag: 4:2:0
        let v = read_all(&y4m("YUV4MPEG2 W2 H2\n", &[vec![1, 2, 3, 4, 5, 6]])).unwrap();
        assert_eq!(v.len(), 1);
    }

    #[test]
    fn y4m_truncated_frame_names_the_byte_where_it_ends() {
        let mut b = y4m("YUV4MPEG2 W4 H4 Cmono\n", &[vec![0; 16], vec![0; 16]]);
        b.truncate(b.len() - 5);
        let e = read_all(&b).unwrap_err();
        // header 22 bytes, frame 0 = 6 + 16, frame 1 header 6, 11 pixel bytes present
        let InputError::Y4m {
            offset, message, ..
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!(*offset, 22 + 22 + 6 + 11);
        assert!(message.contains("frame 1 is truncated"), "{message}");
        assert!(e.to_string().contains("byte 61"), "{e}");
    }

    #[test]
    fn y4m_bad_magic_and_bad_marker_are_reported_with_offsets() {
        let e = read_all(b"RIFF....").unwrap_err();
        assert!(e.to_string().contains("byte 0"), "{e}");
        let mut b = y4m("YUV4MPEG2 W2 H2 Cmono\n", &[vec![0; 4]]);
        b.extend_from_slice(b"FRAMX\n1234");
        let e = read_all(&b).unwrap_err();
        assert!(e.to_string().contains("byte 32"), "{e}");
        let e = read_all(b"YUV4MPEG2 W0 H2\n").unwrap_err();
        assert!(e.to_string().contains("bad width"), "{e}");
        let e = read_all(b"YUV4MPEG2 H2 Cmono\n").unwrap_err();
        assert!(e.to_string().contains("no width"), "{e}");
        let e = read_all(b"YUV4MPEG2 W2 H2 C420p10\n").unwrap_err();
        assert!(e.to_string().contains("420p10"), "{e}");
        let e = read_all(b"YUV4MPEG2 W2 H2 Cmono").unwrap_err();
        assert!(e.to_string().contains("before its newline"), "{e}");
    }

    #[test]
    fn y4m_empty_stream_after_header_has_no_frames() {
        assert!(read_all(b"YUV4MPEG2 W2 H2 Cmono\n").unwrap().is_empty());
    }

    #[test]
    fn url_and_path_classification() {
        assert!(is_url("udp://127.0.0.1:5600"));
        assert!(is_url("rtsp://cam/stream"));
        assert!(!is_url("dir/with://odd"));
        assert!(!is_url("://x"));
        assert!(matches!(
            InputSpec::parse("/no/such/place"),
            Err(InputError::NotFound { .. })
        ));
        assert_eq!(InputSpec::parse("-").unwrap().kind, InputKind::Stdin);
    }

    #[test]
    fn frame_hash_depends_on_pixels_and_size() {
        let a = DecodedFrame {
            data: vec![1, 2, 3, 4],
            width: 2,
            height: 2,
            pixels: Pixels::Gray,
        };
        let mut b = a.clone();
        b.width = 4;
        b.height = 1;
        let mut c = a.clone();
        c.data[3] = 5;
        let h = |f: &DecodedFrame| {
            let mut h = FrameHash::new();
            h.update(f);
            h.text()
        };
        assert_ne!(h(&a), h(&b));
        assert_ne!(h(&a), h(&c));
        assert_eq!(h(&a), h(&a.clone()));
        // FNV-1a reference value of the empty input
        assert_eq!(FrameHash::new().text(), "fnv1a64:cbf29ce484222325");
    }
}
