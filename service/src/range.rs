//! HTTP Range (RFC 9110 §14) and ETag matching for result downloads: one range per request
//! (a player asks for one span at a time); several ranges get the whole file, as the RFC allows.

use std::ops::Range;

/// What a `Range` header asks of a file.
#[derive(Debug, PartialEq, Eq)]
pub enum Ranged {
    /// The whole file (no usable range: unknown unit, several ranges, malformed).
    Whole,
    /// These bytes (non-empty, inside the file).
    Part(Range<u64>),
    /// A range that starts past the end (416).
    Unsatisfiable,
}

/// Reads `header` (`bytes=a-b`, `bytes=a-`, `bytes=-n`) against a file of `size` bytes.
pub fn parse(header: &str, size: u64) -> Ranged {
    let Some(spec) = header.trim().strip_prefix("bytes=") else { return Ranged::Whole };
    if spec.contains(',') {
        return Ranged::Whole;
    }
    let Some((first, last)) = spec.trim().split_once('-') else { return Ranged::Whole };
    let (first, last) = (first.trim(), last.trim());
    let number = |s: &str| s.bytes().all(|b| b.is_ascii_digit()).then(|| s.parse::<u64>().ok()).flatten();
    match (first.is_empty(), last.is_empty()) {
        // The last n bytes.
        (true, false) => match number(last) {
            Some(0) => Ranged::Unsatisfiable,
            Some(n) if size > 0 => Ranged::Part(size.saturating_sub(n)..size),
            Some(_) => Ranged::Unsatisfiable,
            None => Ranged::Whole,
        },
        (false, _) => {
            let Some(start) = number(first) else { return Ranged::Whole };
            let end = if last.is_empty() {
                Some(size)
            } else {
                match number(last) {
                    Some(l) if l >= start => Some(l.saturating_add(1).min(size)),
                    // Last before first: an invalid range, ignored.
                    _ => None,
                }
            };
            match end {
                None => Ranged::Whole,
                Some(_) if start >= size => Ranged::Unsatisfiable,
                Some(end) => Ranged::Part(start..end),
            }
        }
        (true, true) => Ranged::Whole,
    }
}

/// Whether an `If-None-Match` value names `etag` (or is `*`); weak tags compare weakly.
pub fn etag_matches(header: &str, etag: &str) -> bool {
    header.split(',').map(str::trim).any(|t| t == "*" || t.trim_start_matches("W/") == etag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_of_a_file() {
        assert_eq!(parse("bytes=0-99", 1000), Ranged::Part(0..100));
        assert_eq!(parse("bytes=900-", 1000), Ranged::Part(900..1000));
        assert_eq!(parse("bytes=900-5000", 1000), Ranged::Part(900..1000));
        assert_eq!(parse("bytes=-100", 1000), Ranged::Part(900..1000));
        assert_eq!(parse("bytes=-5000", 1000), Ranged::Part(0..1000));
        assert_eq!(parse("bytes=999-999", 1000), Ranged::Part(999..1000));
        assert_eq!(parse("bytes=1000-", 1000), Ranged::Unsatisfiable);
        assert_eq!(parse("bytes=-0", 1000), Ranged::Unsatisfiable);
        for whole in ["items=0-1", "bytes=5-2", "bytes=0-1,5-6", "bytes=x-1", "bytes=-", "bytes=+1-2", "bytes=99999999999999999999999-"] {
            assert_eq!(parse(whole, 1000), Ranged::Whole, "{whole}");
        }
    }

    #[test]
    fn etags_match_lists_weak_tags_and_stars() {
        assert!(etag_matches("\"a\"", "\"a\""));
        assert!(etag_matches("\"b\", W/\"a\"", "\"a\""));
        assert!(etag_matches("*", "\"a\""));
        assert!(!etag_matches("\"b\"", "\"a\""));
    }
}
