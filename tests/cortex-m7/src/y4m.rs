//! A minimal YUV4MPEG2 (`.y4m`) reader over semihosting: the luma plane is the gray
//! frame, chroma planes are read and ignored (the pipeline works on gray).

use semihosting::fs::File;
use semihosting::io::Read as _;
use snowline_core::ingest::Frame;

use crate::out::Path;

/// An open `.y4m` clip.
pub struct Y4m {
    file: File,
    width: usize,
    height: usize,
    /// Bytes of one frame, every plane.
    frame_bytes: usize,
    buf: &'static mut [u8],
    pos: usize,
    len: usize,
}

impl Y4m {
    /// Opens `path`, buffered in `buf`, and reads its stream header.
    pub fn open(path: &Path, buf: &'static mut [u8]) -> Result<Self, &'static str> {
        let file = File::open(path.cstr()).map_err(|_| "cannot open a clip")?;
        let mut y = Self {
            file,
            width: 0,
            height: 0,
            frame_bytes: 0,
            buf,
            pos: 0,
            len: 0,
        };
        let mut line = [0u8; 256];
        let n = y.read_line(&mut line)?.ok_or("empty clip")?;
        let header =
            core::str::from_utf8(line.get(..n).unwrap_or(&[])).map_err(|_| "bad y4m header")?;
        let mut words = header.split(' ');
        if words.next() != Some("YUV4MPEG2") {
            return Err("not a YUV4MPEG2 file");
        }
        let mut colour = "420jpeg";
        for w in words {
            let (tag, v) = w.split_at(w.len().min(1));
            match tag {
                "W" => y.width = v.parse().map_err(|_| "bad y4m width")?,
                "H" => y.height = v.parse().map_err(|_| "bad y4m height")?,
                "C" => colour = v,
                _ => {}
            }
        }
        let (w, h) = (y.width, y.height);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        y.frame_bytes = if colour.starts_with("mono") {
            w * h
        } else if colour.starts_with("420") {
            w * h + 2 * cw * ch
        } else if colour.starts_with("422") {
            w * h + 2 * cw * h
        } else if colour == "444alpha" {
            4 * w * h
        } else if colour.starts_with("444") {
            3 * w * h
        } else {
            return Err("unsupported y4m colour space");
        };
        if w == 0 || h == 0 {
            return Err("y4m header without W or H");
        }
        Ok(y)
    }

    /// Frame width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Frame height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Reads the next frame into `buf` and returns its luma plane, or `None` at the end.
    pub fn next_frame<'b>(&mut self, buf: &'b mut [u8]) -> Result<Option<Frame<'b>>, &'static str> {
        let mut line = [0u8; 256];
        let Some(n) = self.read_line(&mut line)? else {
            return Ok(None);
        };
        if !line.get(..n).unwrap_or(&[]).starts_with(b"FRAME") {
            return Err("y4m frame header missing");
        }
        let dst = buf
            .get_mut(..self.frame_bytes)
            .ok_or("y4m frame larger than the buffer")?;
        self.read_exact(dst)?;
        let luma = buf.get(..self.width * self.height).unwrap_or(&[]);
        Ok(Some(Frame::gray(luma, self.width, self.height)))
    }

    fn fill(&mut self) -> Result<bool, &'static str> {
        self.pos = 0;
        self.len = self.file.read(self.buf).map_err(|_| "cannot read a clip")?;
        Ok(self.len > 0)
    }

    /// Reads up to `\n` (not kept); `None` at end of file before any byte.
    fn read_line(&mut self, line: &mut [u8]) -> Result<Option<usize>, &'static str> {
        let mut n = 0;
        loop {
            if self.pos == self.len && !self.fill()? {
                return if n == 0 {
                    Ok(None)
                } else {
                    Err("truncated y4m header")
                };
            }
            let b = self.buf.get(self.pos).copied().unwrap_or(b'\n');
            self.pos += 1;
            if b == b'\n' {
                return Ok(Some(n));
            }
            *line.get_mut(n).ok_or("y4m header line too long")? = b;
            n += 1;
        }
    }

    fn read_exact(&mut self, dst: &mut [u8]) -> Result<(), &'static str> {
        let buffered = (self.len - self.pos).min(dst.len());
        let (head, tail) = dst.split_at_mut(buffered);
        head.copy_from_slice(self.buf.get(self.pos..self.pos + buffered).unwrap_or(&[]));
        self.pos += buffered;
        if !tail.is_empty() {
            self.file
                .read_exact(tail)
                .map_err(|_| "truncated y4m frame")?;
        }
        Ok(())
    }
}
