//! Every relative link and image of the user guide (docs/guide/src) and of README.md, and every
//! mdBook `{{#include}}`, points at a file or directory that exists.

use std::fs;
use std::path::{Path, PathBuf};

/// The repository's root.
const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// The relative targets in the Markdown `text`, with their 1-based line numbers: inline links
/// and images `[..](target)`, reference definitions `[..]: target` and mdBook includes
/// `{{#include target}}` (without a `:anchor` or line range); outside fenced code blocks and
/// code spans. Web addresses (`scheme:`) and anchors alone are left out; `#anchor` and
/// `?query` are cut off the rest.
fn relative_targets(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    let mut fenced = false;
    for (k, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Code spans hold examples, not links (mdBook's includes are never in one).
        let plain: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut targets = Vec::new();
        for (i, _) in plain.match_indices("](") {
            let rest = &plain[i + 2..];
            let target = match rest.strip_prefix('<') {
                Some(bracketed) => bracketed.split('>').next(),
                None => rest.split([')', ' ']).next(),
            };
            targets.push(target.unwrap_or("").to_string());
        }
        let trimmed = plain.trim_start();
        if trimmed.starts_with('[')
            && let Some((_, target)) = trimmed.split_once("]:")
        {
            targets.push(target.split_whitespace().next().unwrap_or("").to_string());
        }
        for directive in ["{{#include ", "{{#rustdoc_include "] {
            for (i, _) in line.match_indices(directive) {
                let rest = &line[i + directive.len()..];
                let path = rest.split("}}").next().unwrap_or("").trim();
                targets.push(path.split(':').next().unwrap_or("").to_string());
            }
        }
        for target in targets {
            let path = target.split(['#', '?']).next().unwrap_or("");
            let web = target.split_once(':').is_some_and(|(scheme, _)| {
                !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+.-".contains(c))
            });
            if !path.is_empty() && !web {
                found.push((k + 1, path.to_string()));
            }
        }
    }
    found
}

/// Every `.md` file under `dir`, recursively.
fn markdown_files(dir: &Path, into: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            markdown_files(&path, into);
        } else if path.extension().is_some_and(|e| e == "md") {
            into.push(path);
        }
    }
}

#[test]
fn every_relative_link_of_the_guide_and_the_readme_exists() {
    let root = Path::new(ROOT);
    let mut files = vec![root.join("README.md")];
    markdown_files(&root.join("docs/guide/src"), &mut files);
    assert!(files.len() > 2, "no guide pages under docs/guide/src");
    let mut broken = Vec::new();
    for file in &files {
        let text = fs::read_to_string(file).unwrap();
        for (line, target) in relative_targets(&text) {
            if !file.parent().unwrap().join(&target).exists() {
                let shown = file.strip_prefix(root).unwrap_or(file).display().to_string();
                broken.push(format!("{shown}:{line}: {target}"));
            }
        }
    }
    assert!(broken.is_empty(), "links to files that do not exist:\n{}", broken.join("\n"));
}

#[test]
fn links_images_and_includes_are_found_and_web_addresses_left_out() {
    let text = "\
See [the model](model.md#units) and ![a picture](<images/a b.png> \"title\").
[web](https://example.org/x.md), [anchor](#here), `[code](not/a/link.md)`, [mail](mailto:a@b.c)
```sh
[fenced](not/a/link.md)
```
[ref]: ../other.md
{{#include ../../model.md}} and {{#include part.rs:anchor}}
";
    let found = relative_targets(text);
    let want = [(1, "model.md"), (1, "images/a b.png"), (6, "../other.md"), (7, "../../model.md"), (7, "part.rs")];
    assert_eq!(found, want.map(|(l, t)| (l, t.to_string())));
}
