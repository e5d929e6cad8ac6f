//! The hosted web page at `/`: upload a scene, watch it encode, play it (`web-viewer/service/`),
//! with the `<crb-player>` package under `/player/`. Served from the copy built into the binary,
//! or from a working copy (`--viewer-dir web-viewer`) while developing the page.

use std::path::PathBuf;

use axum::body::Body;
use axum::http::{header, StatusCode, Uri};
use axum::response::{IntoResponse, Response};

include!(concat!(env!("OUT_DIR"), "/viewer_assets.rs"));

/// Where the page's files come from.
#[derive(Clone, Debug)]
pub enum Viewer {
    /// Built into the binary.
    Embedded,
    /// A `web-viewer/` folder: its `service/` and `dist/`.
    Dir(PathBuf),
}

impl Viewer {
    /// Answers a GET of `uri` that no API route took.
    pub async fn serve(&self, uri: &Uri) -> Response {
        let Some(path) = asset_path(uri.path()) else { return not_found() };
        let bytes = match self {
            Viewer::Embedded => ASSETS.iter().find(|(p, _)| *p == path).map(|(_, b)| b.to_vec()),
            Viewer::Dir(dir) => tokio::fs::read(dir.join(&path)).await.ok(),
        };
        match bytes {
            Some(bytes) => {
                let html = path.ends_with(".html");
                let cache = if html { "no-cache" } else { "public, max-age=300" };
                ([(header::CONTENT_TYPE, content_type(&path)), (header::CACHE_CONTROL, cache)], Body::from(bytes)).into_response()
            }
            None if path == "service/index.html" && matches!(self, Viewer::Embedded) => (
                StatusCode::NOT_FOUND,
                "This crb was built without its web page: run `npm run build` in the repository and rebuild crb, or start it with --viewer-dir web-viewer.\n",
            )
                .into_response(),
            None => not_found(),
        }
    }
}

fn not_found() -> Response {
    (StatusCode::NOT_FOUND, "not found\n").into_response()
}

/// The file under `web-viewer/` for a URL path: `/` is `service/index.html`, `/player/X` is
/// `dist/X`, `/X` is `service/X`. Only plain names: no `..`, no hidden files, no odd bytes.
fn asset_path(url: &str) -> Option<String> {
    let (folder, rest) = match url {
        "/" => return Some("service/index.html".into()),
        _ => match url.strip_prefix("/player/") {
            Some(rest) => ("dist", rest),
            None => ("service", url.strip_prefix('/')?),
        },
    };
    let plain = |s: &str| !s.is_empty() && !s.starts_with('.') && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
    (!rest.contains('/') && plain(rest)).then(|| format!("{folder}/{rest}"))
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("wasm") => "application/wasm",
        Some("json") => "application/json",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        _ => "text/plain; charset=utf-8",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_map_to_plain_files_only() {
        assert_eq!(asset_path("/").as_deref(), Some("service/index.html"));
        assert_eq!(asset_path("/app.js").as_deref(), Some("service/app.js"));
        assert_eq!(asset_path("/player/crb-player.js").as_deref(), Some("dist/crb-player.js"));
        for bad in ["/../Cargo.toml", "/player/../../x", "/.git", "/player/", "/a/b.js", "/%2e%2e/x", "//etc/passwd", "/x\\y"] {
            assert_eq!(asset_path(bad), None, "{bad}");
        }
    }
}
