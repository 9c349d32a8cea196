//! The optional `META` section: free-form key/value pairs.

use super::cursor::Cursor;
use crate::error::{Error, Result};
use crate::limits::Budget;

/// `META`: the key/value pairs, in the file's order.
pub(super) fn read_metadata(
    c: &mut Cursor<'_>,
    budget: &mut Budget,
) -> Result<Vec<(String, String)>> {
    let count = c.u32("metadata entry count")?;
    // Each entry takes at least 4 bytes (two string lengths): bound the count by the data.
    let remaining = c.remaining();
    if u64::from(count) * 4 > remaining {
        return Err(Error::Truncated {
            what: format!("{count} metadata entries"),
            offset: c.offset(),
            needed: u64::from(count) * 4,
            available: remaining,
        });
    }
    let mut entries = Vec::with_capacity(budget.take("metadata entries", count.into(), 48)?);
    for i in 0..count {
        let key = c.string(&format!("metadata key {i}"), budget)?;
        let value = c.string(&format!("metadata value {i}"), budget)?;
        entries.push((key, value));
    }
    c.finish()?;
    Ok(entries)
}
