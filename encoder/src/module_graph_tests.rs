//! The encoder's module graph, read from its sources: no two modules import each other in a
//! loop, the stages import only stages before them, and the modules under the stages (model,
//! context, backends, scene) import no stage. Tests and `#[cfg(test)] mod` blocks may reach
//! anywhere and are left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The stages in pipeline order (the crate doc's list).
const STAGES: [&str; 12] = [
    "kd_tree",
    "srb_construction",
    "srb_combination",
    "un_compression1",
    "crb_generation",
    "un_compression2",
    "un_prediction",
    "reference_coding",
    "face_coding",
    "file_writer",
    "verify",
    "pipeline",
];

/// Module name → the crate modules it names (`crate::x`), submodules folded into their top module.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// The top-level modules `source` names through `crate::`, outside comments and test modules.
fn imports(source: &str) -> BTreeSet<String> {
    let code = match source.find("#[cfg(test)]\nmod ").or_else(|| source.find("#[cfg(test)]\npub(crate) mod ")) {
        Some(end) => &source[..end],
        None => source,
    };
    let code: String = code.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let module = |path: &str| path.trim().split("::").next().unwrap_or("").to_string();
    let mut out = BTreeSet::new();
    for (at, _) in code.match_indices("crate::") {
        let rest = &code[at + "crate::".len()..];
        let names: Vec<String> = match rest.strip_prefix('{') {
            Some(group) => group[..group.find('}').unwrap_or(group.len())].split(',').map(module).collect(),
            None => vec![module(&rest[..rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len())])],
        };
        // Modules are lower case; `crate::{encode, Scene}` also names items of the root.
        out.extend(names.into_iter().filter(|n| n.starts_with(|c: char| c.is_ascii_lowercase())));
    }
    out
}

/// The graph of the `.rs` files under `src` (test-only files left out).
fn graph(src: &Path) -> Graph {
    fn walk(dir: &Path, files: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, files);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut graph = Graph::new();
    for path in files {
        let rel = path.strip_prefix(src).unwrap();
        let name = rel.file_name().unwrap().to_str().unwrap();
        if name == "lib.rs" || name.ends_with("tests.rs") {
            continue;
        }
        let top = rel.components().next().unwrap().as_os_str().to_str().unwrap().trim_end_matches(".rs").to_string();
        let used = imports(&std::fs::read_to_string(&path).unwrap());
        graph.entry(top).or_default().extend(used);
    }
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for (name, used) in graph.iter_mut() {
        used.retain(|u| u != name && modules.contains(u));
    }
    graph
}

/// A loop of imports in `graph`, as the modules along it (the first repeated at the end).
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit<'a>(graph: &'a Graph, at: &'a str, path: &mut Vec<&'a str>, done: &mut BTreeSet<&'a str>) -> Option<Vec<String>> {
        if let Some(start) = path.iter().position(|&m| m == at) {
            return Some(path[start..].iter().chain([&at]).map(|m| m.to_string()).collect());
        }
        if !done.insert(at) {
            return None;
        }
        path.push(at);
        let found = graph.get(at).into_iter().flatten().find_map(|next| visit(graph, next, path, done));
        path.pop();
        found
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|m| visit(graph, m, &mut Vec::new(), &mut done))
}

/// Every import that reaches up: a stage naming a later stage, or a module under the stages
/// naming any stage.
fn upward_imports(graph: &Graph) -> Vec<(String, String)> {
    let rank = |m: &str| STAGES.iter().position(|&s| s == m);
    let mut out = Vec::new();
    for (from, used) in graph {
        for to in used {
            let up = match (rank(from), rank(to)) {
                (Some(a), Some(b)) => b > a,
                (None, Some(_)) => true,
                _ => false,
            };
            if up {
                out.push((from.clone(), to.clone()));
            }
        }
    }
    out
}

fn encoder_graph() -> Graph {
    graph(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"))
}

#[test]
fn no_two_encoder_modules_import_each_other_in_a_loop() {
    let graph = encoder_graph();
    assert!(graph.contains_key("model") && graph["pipeline"].contains("kd_tree"), "the sources were read: {graph:?}");
    assert_eq!(find_cycle(&graph), None);
}

#[test]
fn no_encoder_module_imports_a_stage_after_it() {
    assert_eq!(upward_imports(&encoder_graph()), Vec::<(String, String)>::new());
}

#[test]
fn a_loop_or_an_upward_import_is_found() {
    let g = |edges: &[(&str, &str)]| {
        let mut graph = Graph::new();
        for &(a, b) in edges {
            graph.entry(a.to_string()).or_default().insert(b.to_string());
            graph.entry(b.to_string()).or_default();
        }
        graph
    };
    assert_eq!(find_cycle(&g(&[("backend", "context"), ("context", "error"), ("error", "backend")])).unwrap(), ["backend", "context", "error", "backend"]);
    assert_eq!(find_cycle(&g(&[("pipeline", "kd_tree"), ("kd_tree", "scene")])), None);
    let up = g(&[("reference_coding", "file_writer"), ("model", "un_compression2"), ("file_writer", "reference_coding")]);
    assert_eq!(upward_imports(&up), [("model".to_string(), "un_compression2".to_string()), ("reference_coding".to_string(), "file_writer".to_string())]);
    // How imports are read: groups, paths in code, not comments or test modules.
    let source = "use crate::{model::Body, scene, Scene};\nlet x = crate::error::Result::Ok(()); // crate::gpu\n#[cfg(test)]\nmod tests {\n    use crate::verify;\n}\n";
    assert_eq!(imports(source), BTreeSet::from(["error", "model", "scene"].map(String::from)));
}
