//! [`Cursor`]: the bounds-checked little-endian reader every section is parsed through.

use crate::codec::validate::check_name_len;
use crate::error::{Error, Result, Tag};
use crate::limits::Budget;

/// A bounds-checked little-endian reader over one section's payload.
pub(super) struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    /// File offset of `data[0]`, for messages.
    base: u64,
    /// The section it reads, for messages.
    pub(super) section: Tag,
}

impl<'a> Cursor<'a> {
    /// A cursor at the start of `data`, the payload of `section` at file offset `base`.
    pub(super) fn new(data: &'a [u8], base: u64, section: Tag) -> Self {
        Cursor {
            data,
            pos: 0,
            base,
            section,
        }
    }

    /// The file offset of the next byte, for messages.
    pub(super) fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    pub(super) fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let available = self.data.len() - self.pos;
        if n > available {
            return Err(Error::Truncated {
                what: format!("{what} in section {}", self.section),
                offset: self.offset(),
                needed: n as u64,
                available: available as u64,
            });
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        let mut out = [0; N];
        out.copy_from_slice(self.bytes(N, what)?);
        Ok(out)
    }

    pub(super) fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.array::<1>(what)?[0])
    }

    pub(super) fn u16(&mut self, what: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    pub(super) fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    pub(super) fn f32(&mut self, what: &str) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    /// Bytes of the payload not read yet.
    pub(super) fn remaining(&self) -> u64 {
        (self.data.len() - self.pos) as u64
    }

    pub(super) fn reserved(&mut self, n: usize, what: &str) -> Result<()> {
        for &b in self.bytes(n, what)? {
            if b != 0 {
                return Err(Error::invalid(what, b, "0 (reserved)"));
            }
        }
        Ok(())
    }

    pub(super) fn string(&mut self, what: &str, budget: &mut Budget) -> Result<String> {
        let len = usize::from(self.u16(what)?);
        check_name_len(what, len)?;
        let raw = self.bytes(len, what)?;
        budget.take(what, len as u64, 1)?;
        String::from_utf8(raw.to_vec()).map_err(|_| Error::BadString { field: what.into() })
    }

    pub(super) fn finish(&self) -> Result<()> {
        let left = self.remaining();
        if left != 0 {
            return Err(Error::Inconsistent(format!(
                "section {} has {left} unused bytes after its last field (at offset {})",
                self.section,
                self.offset()
            )));
        }
        Ok(())
    }
}
