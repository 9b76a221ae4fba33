//! The record's directory: segments named so that they sort in the order they were started,
//! and rotated out, oldest first, to keep the directory within its size.

use std::io;
use std::path::{Path, PathBuf};

const PREFIX: &str = "detour-";
const EXTENSION: &str = ".mcap";

/// The path of segment `segment` of run `run` in `dir`.
pub fn segment_path(dir: &Path, run: &str, segment: u32) -> PathBuf {
    dir.join(format!("{PREFIX}{run}-{segment:05}{EXTENSION}"))
}

/// The segments in `dir`, oldest first.
pub fn segments(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|entry| entry.ok())
        .filter(|entry| {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            name.starts_with(PREFIX)
                && name.ends_with(EXTENSION)
                && entry.file_type().is_ok_and(|t| t.is_file())
        })
        .map(|entry| entry.path())
        .collect();
    found.sort();
    Ok(found)
}

/// Removes the oldest segments of `dir` but `open` (the one being written) until all of them
/// and `reserve` more bytes fit in `max_bytes`; returns those removed. A segment that vanished
/// meanwhile (another daemon's rotation) counts as removed.
pub fn rotate(dir: &Path, open: &Path, max_bytes: u64, reserve: u64) -> io::Result<Vec<PathBuf>> {
    let sized: Vec<(PathBuf, u64)> = segments(dir)?
        .into_iter()
        .map(|path| {
            let len = std::fs::metadata(&path).map_or(0, |m| m.len());
            (path, len)
        })
        .collect();
    let mut total: u64 = sized.iter().map(|(_, len)| len).sum::<u64>() + reserve;
    let mut removed = Vec::new();
    for (path, len) in sized {
        if total <= max_bytes {
            break;
        }
        if path == open {
            continue;
        }
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        total -= len;
        removed.push(path);
    }
    Ok(removed)
}

/// Removes the oldest segment of `dir` but `keep`; returns it, or `None` when there is none.
pub fn remove_oldest(dir: &Path, keep: &Path) -> io::Result<Option<PathBuf>> {
    let Some(oldest) = segments(dir)?.into_iter().find(|p| p != keep) else { return Ok(None) };
    match std::fs::remove_file(&oldest) {
        Ok(()) => Ok(Some(oldest)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(Some(oldest)),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_removes_the_oldest_until_the_rest_fits_and_never_the_open_one() {
        let dir = std::env::temp_dir().join(format!("detour-record-rotate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let paths: Vec<PathBuf> = (0..4).map(|k| segment_path(&dir, "0000000000001-1", k)).collect();
        for path in &paths {
            std::fs::write(path, [0u8; 100]).unwrap();
        }
        std::fs::write(dir.join("notes.txt"), [0u8; 1000]).unwrap();
        let removed = rotate(&dir, &paths[0], 250, 0).unwrap();
        assert_eq!(removed, paths[1..3].to_vec());
        assert_eq!(segments(&dir).unwrap(), vec![paths[0].clone(), paths[3].clone()]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
