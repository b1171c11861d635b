//! ARCHITECTURE.md's layer table is data: each module may name (`crate::…`) only the modules its
//! row lists, or every row above it for "everything above". This test reads the table and the
//! sources and fails on an import against it, so the document and the code cannot drift apart.
//! Tests (a `#[cfg(test)] mod`, to the end of its file, and `*_test.rs`) are exempt: a test may
//! reach up to build its fixture.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The table's rows in order: module → the modules it may import.
fn layer_table(text: &str) -> Vec<(String, BTreeSet<String>)> {
    let section = text.split("## Layers").nth(1).expect("ARCHITECTURE.md has a Layers section");
    let mut rows: Vec<(String, BTreeSet<String>)> = vec![];
    for line in section.lines().take_while(|l| !l.starts_with("## ")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 || !cells[1].starts_with('`') {
            continue;
        }
        let module = cells[1].trim_matches('`').to_string();
        let imports = cells[cells.len() - 2];
        let allowed = if imports.starts_with("everything above") {
            let mut all: BTreeSet<String> = rows.iter().map(|(m, _)| m.clone()).collect();
            // "everything above; of `experiment`, only …" keeps the named exception's module.
            all.extend(imports.split(';').skip(1).flat_map(backticked));
            all
        } else {
            imports.split(',').filter_map(|item| item.split_whitespace().next()).filter(|w| *w != "—").map(String::from).collect()
        };
        rows.push((module, allowed));
    }
    rows
}

/// The `word` of each `` `word` `` or `` `word::…` `` in `s`.
fn backticked(s: &str) -> Vec<String> {
    s.split('`').skip(1).step_by(2).map(|w| w.split("::").next().unwrap_or(w).to_string()).collect()
}

/// The module's source files: `src/m.rs` and everything under `src/m/`.
fn sources(root: &Path, module: &str) -> Vec<PathBuf> {
    let mut files = vec![];
    let file = root.join(format!("{module}.rs"));
    if file.exists() {
        files.push(file);
    }
    let mut dirs = vec![root.join(module)];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    files
}

/// The code before the file's test module (`#[cfg(test)] mod …`, which runs to the file's end).
fn before_tests(text: &str) -> &str {
    let starts_tests = |rest: &str| {
        let rest = rest.trim_start();
        rest.starts_with("mod ") || rest.starts_with("pub(crate) mod ")
    };
    let cut = text.match_indices("#[cfg(test)]").map(|(i, m)| i + m.len()).find(|&i| starts_tests(&text[i..]));
    cut.map_or(text, |i| &text[..i])
}

/// The top-level modules `text` names as `crate::m`, outside its test module and comments (a
/// doc link is not an import).
fn named_modules(text: &str) -> BTreeSet<String> {
    let code: String = before_tests(text).lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let code = code.as_str();
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            continue; // `super::crate::` cannot occur; this skips `$crate::` and identifiers ending in "crate"
        }
        let rest = &code[i + "crate::".len()..];
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if !name.is_empty() {
            out.insert(name);
        }
        // `use crate::{a, b::c}`: every group member.
        if rest.starts_with('{') {
            let group = &rest[1..rest.find('}').unwrap_or(rest.len())];
            for item in group.split(',') {
                let w: String = item.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                if !w.is_empty() {
                    out.insert(w);
                }
            }
        }
    }
    out
}

#[test]
fn imports_follow_the_layer_table() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let table = layer_table(&std::fs::read_to_string(manifest.join("ARCHITECTURE.md")).unwrap());
    let modules: BTreeSet<String> = table.iter().map(|(m, _)| m.clone()).collect();
    assert!(table.len() >= 15, "the layer table was not read: {table:?}");
    let mut violations: BTreeSet<String> = BTreeSet::new();
    for (module, allowed) in &table {
        let files = sources(&manifest.join("src"), module);
        assert!(!files.is_empty(), "ARCHITECTURE.md lists `{module}`, which has no source");
        for f in files {
            if f.file_name().is_some_and(|n| n.to_string_lossy().ends_with("_test.rs")) {
                continue;
            }
            let text = std::fs::read_to_string(&f).unwrap();
            for named in named_modules(&text) {
                if named != *module && modules.contains(&named) && !allowed.contains(&named) {
                    violations.insert(format!("{} → {named}", f.strip_prefix(manifest).unwrap().display()));
                }
            }
        }
    }
    assert!(violations.is_empty(), "imports against ARCHITECTURE.md's layer table: {violations:#?}");
}

#[test]
fn every_library_module_is_in_the_table() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let table = layer_table(&std::fs::read_to_string(manifest.join("ARCHITECTURE.md")).unwrap());
    let lib = std::fs::read_to_string(manifest.join("src/lib.rs")).unwrap();
    for line in lib.lines().filter_map(|l| l.strip_prefix("pub mod ")) {
        let m = line.trim_end_matches(';');
        assert!(table.iter().any(|(t, _)| t == m), "`{m}` (src/lib.rs) has no row in ARCHITECTURE.md's layer table");
    }
}

#[test]
fn the_table_reader_reads_the_three_forms() {
    let text = "## Layers\n| module | job | imports |\n|---|---|---|\n| `a` | x | — |\n| `b` | y | a (its trait), a |\n\
                | `c` | z | everything above; of `q`, only `q::Loop` |\n## Next\n| `d` | w | — |\n";
    let t = layer_table(text);
    assert_eq!(t.len(), 3, "rows stop at the next section");
    assert!(t[0].1.is_empty());
    assert_eq!(t[1].1, BTreeSet::from(["a".to_string()]));
    assert_eq!(t[2].1, BTreeSet::from(["a".to_string(), "b".to_string(), "q".to_string()]));
    let named = named_modules(
        "use crate::{x::Y, z};\n/// [`crate::doc`]\n#[cfg(test)]\nfn h() { crate::v::f() }\nfn f() { crate::w::g(); $crate::no; }\n#[cfg(test)]\nmod tests { use crate::t; }",
    );
    let names = ["v", "w", "x", "z"].map(String::from);
    assert_eq!(named, BTreeSet::from(names), "a test-only item counts, the test module does not");
}

/// The explorer's rule (ARCHITECTURE.md, "The explorer"): the panels and the input systems
/// observe the state and push requests; none of them takes the state mutably.
#[test]
fn panels_and_input_systems_never_take_the_state_mutably() {
    let explorer = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/explorer");
    let mut files: Vec<PathBuf> = std::fs::read_dir(explorer.join("ui")).unwrap().map(|e| e.unwrap().path()).collect();
    files.extend(["keys.rs", "camera.rs"].map(|f| explorer.join(f)));
    assert!(files.len() > 4, "the panels and the input systems: {files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        // `ResMut<ExplorerState>` by any path (`state::…`, `crate::explorer::state::…`).
        let mutable = text.split("ResMut<").skip(1).filter_map(|rest| rest.split('>').next()).any(|t| t.ends_with("ExplorerState"));
        assert!(!mutable, "{} takes ResMut<ExplorerState>: push a Request instead", f.display());
    }
}
