//! Host files through semihosting: NUL-terminated paths and a buffered writer.

use core::ffi::CStr;
use core::fmt;

use semihosting::fs::File;
use semihosting::io::Write as _;

/// A host path, NUL-terminated as semihosting wants it.
pub struct Path {
    buf: [u8; 256],
}

impl Path {
    /// `p` as a path (the program fails if it is too long).
    pub fn new(p: &str) -> Self {
        Self::join(p, "")
    }

    /// `dir/name`, or `dir` alone when `name` is empty.
    pub fn join(dir: &str, name: &str) -> Self {
        let mut buf = [0u8; 256];
        let sep: &[u8] = if name.is_empty() { b"" } else { b"/" };
        let parts = [dir.as_bytes(), sep, name.as_bytes()];
        for (n, b) in parts.iter().flat_map(|p| p.iter()).enumerate() {
            // keep the last byte for the NUL
            match buf.get_mut(n) {
                Some(slot) if n + 1 < 256 => *slot = *b,
                _ => crate::fail("path too long"),
            }
        }
        Self { buf }
    }

    /// The path as a C string.
    pub fn cstr(&self) -> &CStr {
        CStr::from_bytes_until_nul(&self.buf).unwrap_or(c"")
    }
}

/// A host file written through a buffer (one semihosting call per flush).
pub struct FileOut {
    file: File,
    buf: &'static mut [u8],
    len: usize,
}

impl FileOut {
    /// Creates (truncates) `path`, buffered in `buf` (not empty); the program fails
    /// if it cannot.
    pub fn create(path: &Path, buf: &'static mut [u8]) -> Self {
        let Ok(file) = File::create(path.cstr()) else {
            crate::fail("cannot create an output file")
        };
        Self { file, buf, len: 0 }
    }

    /// Writes `s` and a newline.
    pub fn line(&mut self, s: &str) {
        self.put(s.as_bytes());
        self.put(b"\n");
    }

    /// Writes formatted text.
    pub fn fmt(&mut self, args: fmt::Arguments<'_>) {
        if fmt::Write::write_fmt(self, args).is_err() {
            crate::fail("cannot format an output row");
        }
    }

    fn put(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            if self.len == self.buf.len() {
                self.flush();
            }
            let room = self.buf.len() - self.len;
            let k = room.min(bytes.len());
            let (head, tail) = bytes.split_at(k);
            if let Some(dst) = self.buf.get_mut(self.len..self.len + k) {
                dst.copy_from_slice(head);
            }
            self.len += k;
            bytes = tail;
        }
    }

    fn flush(&mut self) {
        let pending = self.buf.get(..self.len).unwrap_or(&[]);
        if self.file.write_all(pending).is_err() {
            crate::fail("cannot write an output file");
        }
        self.len = 0;
    }

    /// Flushes and closes the file.
    pub fn finish(mut self) {
        self.flush();
    }
}

impl fmt::Write for FileOut {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.put(s.as_bytes());
        Ok(())
    }
}
