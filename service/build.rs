//! Embeds the hosted web page (`web-viewer/service/`) and the `<crb-player>` package
//! (`web-viewer/dist/`, from `npm run build`) into the binary, so `crb serve` needs no files
//! beside it. A checkout without them builds a server whose `/` says how to get them.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("web-viewer");
    // A directory: cargo looks at the newest file under it.
    println!("cargo:rerun-if-changed={}", root.display());
    let mut table = String::from("/// The hosted page's files: (path under web-viewer/, contents).\npub static ASSETS: &[(&str, &[u8])] = &[\n");
    for folder in ["service", "dist"] {
        let Ok(entries) = std::fs::read_dir(root.join(folder)) else { continue };
        let mut files: Vec<_> = entries.flatten().filter(|e| e.file_type().is_ok_and(|t| t.is_file())).map(|e| e.path()).collect();
        files.sort();
        for file in files {
            let name = file.file_name().and_then(|n| n.to_str()).expect("web-viewer file names are UTF-8");
            let path = file.canonicalize().expect("listed files exist");
            let _ = writeln!(table, "    ({:?}, include_bytes!({:?})),", format!("{folder}/{name}"), path.display().to_string());
        }
    }
    table.push_str("];\n");
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("viewer_assets.rs");
    std::fs::write(out, table).expect("OUT_DIR is writable");
}
