//! The header as JSON for JavaScript (`CrbDecoder.headerJson()` in `wasm`), written by hand so
//! the boundary stays free of js-sys and serde. Its keys are declared once, as `CrbHeader` in
//! `web-viewer/src/crb-decoder.d.ts`; the test below holds the two together.

use crate::CrbFile;

/// The header and section sizes of `file` as one JSON object (`frames`, `nodes`, `eps`,
/// `frameRate`, `units`, `bboxMin`, `bboxMax`, `rbCount`, `crbCount`, `unCount`, `profile`,
/// `hasFaces`, `hasColors`, `sections`: `[[name, bytes], …]`).
pub fn header_json(file: &CrbFile) -> String {
    let h = file.header();
    let v3 = |v: [f32; 3]| format!("[{},{},{}]", json_f64(v[0].into()), json_f64(v[1].into()), json_f64(v[2].into()));
    let sections: Vec<String> = file.section_sizes().iter().map(|(name, bytes)| format!("[{},{}]", json_string(name), bytes)).collect();
    format!(
        concat!(
            "{{\"frames\":{},\"nodes\":{},\"eps\":{},\"frameRate\":{},\"units\":{},",
            "\"bboxMin\":{},\"bboxMax\":{},\"rbCount\":{},\"crbCount\":{},\"unCount\":{},",
            "\"profile\":{},\"hasFaces\":{},\"hasColors\":{},\"sections\":[{}]}}"
        ),
        h.frames,
        h.nodes,
        json_f64(h.eps),
        json_f64(h.frame_rate.into()),
        json_string(&h.units),
        v3(h.bbox_min),
        v3(h.bbox_max),
        h.rb_count,
        h.crb_count,
        h.un_count,
        json_string(h.profile.name()),
        file.faces().is_some(),
        file.colors().is_some(),
        sections.join(","),
    )
}

/// A finite number as JSON (JSON has no NaN or infinity; the header parser refuses them).
/// `Display` (never an exponent, shortest round-trip digits) shares its code with the
/// decoder's own messages, where `Debug` would bring a second float formatter.
fn json_f64(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".to_string()
    }
}

/// A string as a JSON literal.
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Error, ErrorKind};

    const DECLARATIONS: &str = include_str!("../../web-viewer/src/crb-decoder.d.ts");

    /// The body of the TypeScript declaration that starts with `opening` (up to its `;` or `}`).
    fn declaration(opening: &str, end: char) -> &'static str {
        let start = DECLARATIONS.find(opening).unwrap_or_else(|| panic!("{opening} is declared")) + opening.len();
        let len = DECLARATIONS[start..].find(end).unwrap();
        &DECLARATIONS[start..start + len]
    }

    /// The keys of a JSON object at its top level.
    fn top_level_keys(json: &str) -> Vec<String> {
        let (mut keys, mut depth, mut string, mut escaped) = (Vec::new(), 0, None::<String>, false);
        for (i, c) in json.char_indices() {
            if let Some(s) = &mut string {
                match c {
                    _ if escaped => escaped = false,
                    '\\' => escaped = true,
                    '"' => {
                        // A key: a string at depth 1 followed by a colon.
                        if depth == 1 && json[i + 1..].starts_with(':') {
                            keys.push(std::mem::take(s));
                        }
                        string = None;
                    }
                    c => s.push(c),
                }
                continue;
            }
            match c {
                '"' => string = Some(String::new()),
                '{' | '[' => depth += 1,
                '}' | ']' => depth -= 1,
                _ => {}
            }
        }
        keys
    }

    #[test]
    fn the_header_json_has_the_keys_crb_header_declares() {
        let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/../format-spec/vectors/demo_small.crb")).unwrap();
        let json = header_json(&CrbFile::parse(&bytes).unwrap());
        let declared: Vec<String> = declaration("export interface CrbHeader {", '}')
            .lines()
            .map(str::trim)
            .filter(|l| !l.starts_with("/*") && !l.starts_with('*') && !l.is_empty())
            .map(|l| l.split(':').next().unwrap().trim().to_string())
            .collect();
        assert_eq!(top_level_keys(&json), declared, "{json}");
    }

    #[test]
    fn every_error_kind_code_is_declared_for_javascript() {
        let declared: Vec<&str> = declaration("export type CrbDecoderErrorKind =", ';').split('|').map(|k| k.trim().trim_matches('\'')).filter(|k| !k.is_empty()).collect();
        let kinds = [
            ErrorKind::BadSignature,
            ErrorKind::UnsupportedVersion { major: 0, minor: 0 },
            ErrorKind::Truncated(String::new()),
            ErrorKind::TrailingBytes(0),
            ErrorKind::Checksum { section: String::new() },
            ErrorKind::Malformed(String::new()),
            ErrorKind::LimitExceeded { needed: 0, limit: 0 },
            ErrorKind::BadRequest(String::new()),
        ];
        let codes: Vec<&str> = kinds.iter().map(|k| Error::from(k.clone()).kind().code()).collect();
        assert_eq!(codes, declared);
    }
}
