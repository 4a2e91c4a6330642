//! The user guide's generated reference pages (docs/guide/src/reference) say what this binary
//! does: each is the output of the command that generates it, byte for byte.

use crate::common::biofilm;
use std::path::Path;

/// The repository's root.
const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// Fails, naming the command that regenerates it, unless `page` (relative to the root) holds
/// what `biofilm ARGS` prints.
fn check(page: &str, args: &[&str]) {
    let out = biofilm(args);
    assert!(out.status.success(), "biofilm {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    let generated = String::from_utf8(out.stdout).unwrap();
    let committed = std::fs::read_to_string(Path::new(ROOT).join(page)).unwrap_or_default();
    if committed != generated {
        let line = committed.lines().zip(generated.lines()).position(|(a, b)| a != b);
        let line = line.unwrap_or(committed.lines().count().min(generated.lines().count())) + 1;
        panic!(
            "{page} is out of date (first difference at line {line}): run `target/release/biofilm {} > {page}`",
            args.join(" ")
        );
    }
}

#[test]
fn the_configuration_reference_is_up_to_date() {
    check("docs/guide/src/reference/config.md", &["config", "--markdown"]);
}

#[test]
fn the_command_line_reference_is_up_to_date() {
    check("docs/guide/src/reference/cli.md", &["reference", "cli"]);
}

#[test]
fn both_commands_print_the_same_configuration_reference() {
    let [a, b] = [&["config", "--markdown"][..], &["reference", "config"]].map(|args| biofilm(args).stdout);
    assert!(!a.is_empty());
    assert_eq!(a, b);
}
