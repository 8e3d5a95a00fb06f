//! Reading the small text files users hand to LEAP (configurations, mechanism files,
//! catalogues) with a size cap, so a wrong path (a bag, `/dev/zero`) is refused with a
//! clear error instead of filling the memory.

use std::path::Path;

/// Reads a text file of at most `cap` bytes. A larger file (or an endless one such as
/// `/dev/zero` given by mistake) is an `InvalidData` error after reading `cap + 1`
/// bytes, instead of filling the memory before the parser can refuse it.
pub fn read_text_capped(path: &Path, cap: u64) -> std::io::Result<String> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(cap + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than {} MiB: not a text file of this kind",
                cap >> 20
            ),
        ));
    }
    Ok(text)
}
