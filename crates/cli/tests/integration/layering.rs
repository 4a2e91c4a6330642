//! Every import inside a crate runs one way: no two modules of a crate use each other, directly
//! or around a circle. Each crate's source files are read as modules (`a/b.rs` and `a/b/mod.rs`
//! are `a::b`), every `crate::…` and `super::…` path outside comments, strings and the unit
//! tests is an edge to the longest module it names, and the test fails naming each circle with
//! its edges. Why: a circle means a helper lives in the wrong module, and the module that owns a
//! concept can no longer be read (or moved) on its own.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// The crates whose modules are checked.
const CRATES: [&str; 4] = ["engine", "model", "analysis", "cli"];

/// Module name (`""` for the crate root) to its source file, for the `src` tree of a crate.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in fs::read_dir(&dir).expect("a source directory") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path.strip_prefix(src).expect("below src").with_extension("");
                let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
                if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
                    parts.pop();
                }
                out.insert(parts.join("::"), path);
            }
        }
    }
    out
}

/// The code of a file without comments, string literals and its `#[cfg(test)] mod tests`.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(k) => &text[..k],
        None => text,
    };
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut k = 0;
    while k < bytes.len() {
        if text[k..].starts_with("//") {
            k += text[k..].find('\n').unwrap_or(text.len() - k);
        } else if text[k..].starts_with("/*") {
            k += text[k..].find("*/").map_or(text.len() - k, |e| e + 2);
        } else if bytes[k] == b'"' && (k == 0 || bytes[k - 1] != b'\'') {
            // Skip to the closing quote, past escaped ones.
            k += 1;
            while k < bytes.len() && bytes[k] != b'"' {
                k += if bytes[k] == b'\\' { 2 } else { 1 };
            }
            k += 1;
            out.push_str("\"\"");
        } else {
            let c = text[k..].chars().next().expect("a character");
            out.push(c);
            k += c.len_utf8();
        }
    }
    out
}

/// The paths (`a::b::c`) that follow `prefix` in `code`, groups `prefix{x, y::z}` expanded.
fn paths_after(code: &str, prefix: &str) -> Vec<String> {
    let ident = |c: char| c.is_alphanumeric() || c == '_' || c == ':';
    let mut out = Vec::new();
    for (k, _) in code.match_indices(prefix) {
        if k > 0 && code[..k].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let rest = &code[k + prefix.len()..];
        let head: String = rest.chars().take_while(|&c| ident(c)).collect();
        if let Some(group) = rest[head.len()..].strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            out.extend(inner.split(',').map(|p| format!("{head}{}", p.trim())));
        } else {
            out.push(head);
        }
    }
    out
}

/// Each module's edges to the other modules of its crate.
fn edges(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules(src);
    let mut graph = BTreeMap::new();
    for (name, file) in &mods {
        let code = code(&fs::read_to_string(file).expect("a source file"));
        let parent = name.rsplit_once("::").map_or("", |(p, _)| p);
        let mut refs = paths_after(&code, "crate::");
        if !name.is_empty() {
            let sup = paths_after(&code, "super::");
            refs.extend(sup.into_iter().map(|p| if parent.is_empty() { p } else { format!("{parent}::{p}") }));
        }
        let mut to = BTreeSet::new();
        for r in refs {
            let segs: Vec<&str> = r.split("::").filter(|s| !s.is_empty()).collect();
            if let Some(m) = (1..=segs.len()).rev().map(|n| segs[..n].join("::")).find(|m| mods.contains_key(m))
                && &m != name
            {
                to.insert(m);
            }
        }
        graph.insert(name.clone(), to);
    }
    graph
}

/// The strongly connected components of more than one module (Tarjan).
fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct State<'g> {
        graph: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on_stack: BTreeSet<&'g str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'g>(s: &mut State<'g>, v: &'g str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in &s.graph[v] {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = s.stack.pop().expect("on the stack");
                s.on_stack.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

#[test]
fn no_two_modules_of_a_crate_import_each_other() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut found = Vec::new();
    for krate in CRATES {
        let graph = edges(&root.join(krate).join("src"));
        assert!(graph.len() > 3, "{krate}: too few modules found ({})", graph.len());
        for comp in circles(&graph) {
            let links: Vec<String> = comp
                .iter()
                .map(|m| {
                    let to: Vec<&str> = graph[m].iter().filter(|t| comp.contains(t)).map(String::as_str).collect();
                    format!("{m} → {}", to.join(", "))
                })
                .collect();
            found.push(format!("{krate}: {}", links.join("; ")));
        }
    }
    assert!(found.is_empty(), "modules that import each other:\n{}", found.join("\n"));
}

#[test]
fn a_circle_is_found_and_comments_strings_and_tests_are_not_imports() {
    let dir = std::env::temp_dir().join(format!("biofilm-layering-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(dir.join("files")).unwrap();
    fs::write(dir.join("lib.rs"), "pub mod a;\npub mod b;\npub mod files;\n").unwrap();
    fs::write(dir.join("a.rs"), "use crate::b::thing;\n// crate::files::x\nlet s = \"crate::files\";\n").unwrap();
    fs::write(dir.join("b.rs"), "pub fn thing() { crate::files::table::read(); }\n").unwrap();
    fs::write(dir.join("files/mod.rs"), "pub mod table;\n").unwrap();
    fs::write(dir.join("files/table.rs"), "use crate::a;\n#[cfg(test)]\nmod tests {\n    use crate::b;\n}\n").unwrap();
    let graph = edges(&dir);
    assert_eq!(graph["a"], BTreeSet::from(["b".to_string()]));
    assert_eq!(graph["b"], BTreeSet::from(["files::table".to_string()]));
    assert_eq!(graph["files::table"], BTreeSet::from(["a".to_string()]));
    assert_eq!(circles(&graph), vec![vec!["a".to_string(), "b".to_string(), "files::table".to_string()]]);
    fs::remove_dir_all(&dir).unwrap();
}
