//! Whole scans out of a non-blocking character device, through one buffer
//! allocated at start: reading never allocates.

use std::io::{ErrorKind, Read};

/// Scans of one device, read in chunks.
#[derive(Debug)]
pub struct ScanReader {
    buf: Vec<u8>,
    start: usize,
    end: usize,
    scan_bytes: usize,
    eof: bool,
}

/// What a read brought.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filled {
    /// This many bytes.
    Bytes(usize),
    /// Nothing yet (the device has no sample ready, or a signal interrupted the read).
    Nothing,
    /// The end of the file or pipe: no more samples will come.
    End,
}

impl ScanReader {
    /// A reader of `scan_bytes`-byte scans, `scans` at a time.
    pub fn new(scan_bytes: usize, scans: usize) -> Self {
        Self {
            buf: vec![0; scan_bytes.max(1) * scans.max(1)],
            start: 0,
            end: 0,
            scan_bytes: scan_bytes.max(1),
            eof: false,
        }
    }

    /// True once the source ended.
    pub fn at_end(&self) -> bool {
        self.eof
    }

    /// Reads what the device has, after the scans not yet taken.
    pub fn fill(&mut self, file: &mut impl Read) -> std::io::Result<Filled> {
        if self.eof {
            return Ok(Filled::End);
        }
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let Some(free) = self.buf.get_mut(self.end..) else {
            return Ok(Filled::Nothing);
        };
        if free.is_empty() {
            return Ok(Filled::Nothing);
        }
        match file.read(free) {
            Ok(0) => {
                self.eof = true;
                Ok(Filled::End)
            }
            Ok(n) => {
                self.end += n;
                Ok(Filled::Bytes(n))
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                Ok(Filled::Nothing)
            }
            Err(e) => Err(e),
        }
    }

    /// The next whole scan, if one is buffered.
    pub fn peek(&self) -> Option<&[u8]> {
        if self.end - self.start >= self.scan_bytes {
            self.buf.get(self.start..self.start + self.scan_bytes)
        } else {
            None
        }
    }

    /// Drops the scan [`peek`](Self::peek) returned.
    pub fn consume(&mut self) {
        if self.end - self.start >= self.scan_bytes {
            self.start += self.scan_bytes;
        }
    }

    /// At the end of the source, the bytes of a last, incomplete scan
    /// (taken, so they are reported once).
    pub fn take_partial(&mut self) -> Option<usize> {
        let left = self.end - self.start;
        if self.eof && left > 0 && left < self.scan_bytes {
            self.start = self.end;
            Some(left)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn scans_come_out_whole_and_a_partial_tail_is_reported_once() {
        let data: Vec<u8> = (0..22).collect();
        let mut file = std::io::Cursor::new(data);
        let mut r = ScanReader::new(4, 2);
        assert_eq!(r.fill(&mut file).unwrap(), Filled::Bytes(8));
        assert_eq!(r.peek(), Some(&[0u8, 1, 2, 3][..]));
        r.consume();
        assert_eq!(r.peek(), Some(&[4u8, 5, 6, 7][..]));
        r.consume();
        assert_eq!(r.peek(), None);
        let mut scans = 2;
        loop {
            match r.fill(&mut file).unwrap() {
                Filled::End => break,
                _ => {
                    while r.peek().is_some() {
                        r.consume();
                        scans += 1;
                    }
                }
            }
        }
        assert_eq!(scans, 5);
        assert_eq!(r.take_partial(), Some(2));
        assert_eq!(r.take_partial(), None);
        assert!(r.at_end());
    }
}
