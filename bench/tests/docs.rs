//! Every command the documentation tells a reader to type is checked here,
//! so a renamed package, binary, test target, flag or test fails CI before
//! it fails a reader.
//!
//! Data comes from README.md and docs/*.md (commands in code blocks and
//! code spans that start with `cargo`, `phong` or `phong-bench`), from
//! `cargo metadata` (packages and their targets), from the `phong` binary's
//! clap definition (`phong_game::cli`, parsed in process), from
//! `phong-bench SUBCOMMAND --help` and from the test sources (`#[test]`
//! functions and their module paths, for test-name filters). It goes to
//! the assertions: each failure names the file, the command and what is
//! wrong. Documentation notation is read as a reader reads it: `[...]`
//! optional, `a|b` alternatives (the first is checked), `...` repeats and
//! UPPER-CASE placeholders for values.
//!
//! Also here: README.md stays a page a newcomer reads (at most 300 lines),
//! its embedding snippet is the compiled example `readme_embed` word for
//! word, and its key table is the demo's own (`phong_game::controls::KEYS`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use clap::Parser;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

/// README.md and every docs/*.md, with their text.
fn documents() -> Vec<(String, String)> {
    let root = root();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let name = p.strip_prefix(&root).unwrap().display().to_string();
            (name, text)
        })
        .collect()
}

/// The commands in a Markdown text: lines of code blocks and code spans,
/// split at `&&`, `;` and `|` pipes, from the first word that is `cargo`,
/// `phong` or `phong-bench` (environment assignments and `cd DIR` before
/// it are dropped), comments and redirections cut.
fn commands(text: &str) -> Vec<String> {
    let mut pieces: Vec<String> = Vec::new();
    let mut in_block = false;
    let mut continued = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            // A shell line continued with `\` joins the next.
            let (body, more) = match line.trim_end().strip_suffix('\\') {
                Some(b) => (b, true),
                None => (line, false),
            };
            match (continued, pieces.last_mut()) {
                (true, Some(last)) => last.push_str(body),
                _ => pieces.push(body.to_string()),
            }
            continued = more;
        } else {
            let mut spans = Vec::new();
            let mut rest = line;
            while let Some(a) = rest.find('`') {
                let Some(len) = rest[a + 1..].find('`') else {
                    break;
                };
                spans.push(rest[a + 1..a + 1 + len].replace("\\|", "|"));
                rest = &rest[a + 2 + len..];
            }
            // A table row naming a command and, in later cells, its
            // options (`--frames N`): checked as one command line.
            if line.starts_with('|') && spans.first().is_some_and(|c| c.starts_with("phong")) {
                let options: Vec<String> = spans[1..]
                    .iter()
                    .filter(|o| o.starts_with("--"))
                    .cloned()
                    .collect();
                spans.truncate(1);
                spans[0] = format!("{} {}", spans[0], options.join(" "));
            }
            pieces.extend(spans);
        }
    }
    let mut out = Vec::new();
    for piece in pieces {
        let piece = match piece.find(" #") {
            Some(i) => &piece[..i],
            None => &piece[..],
        };
        for part in piece.split("&&").flat_map(|p| p.split(';')) {
            // A pipe, not an alternative: `|` with spaces round it.
            let part = part.split(" | ").next().unwrap();
            let part = part.split(" > ").next().unwrap();
            let words: Vec<&str> = part.split_whitespace().collect();
            let Some(start) = words
                .iter()
                .position(|w| matches!(*w, "cargo" | "phong" | "phong-bench"))
            else {
                continue;
            };
            // Only a command at the start (after VAR=value words).
            if !words[..start].iter().all(|w| w.contains('=')) {
                continue;
            }
            out.push(words[start..].join(" "));
        }
    }
    out
}

/// Documentation notation turned into one concrete command line: `[`
/// and `]` dropped, `a|b` as `a`, `X...` as `X`, a bare `...` dropped.
fn concrete(words: &[&str]) -> Vec<String> {
    words
        .iter()
        .map(|w| w.trim_matches(|c| c == '[' || c == ']'))
        .filter(|w| !w.is_empty() && *w != "..." && *w != "…")
        .map(|w| {
            let w = w.trim_end_matches("...");
            match w.split_once('|') {
                Some((first, _)) if !first.is_empty() => first.to_string(),
                _ => w.to_string(),
            }
        })
        .collect()
}

/// A package of the workspace and its targets, from `cargo metadata`.
#[derive(Debug, Default)]
struct Package {
    /// Target name -> (kinds, root source file).
    targets: BTreeMap<String, (Vec<String>, PathBuf)>,
}

fn metadata() -> BTreeMap<String, Package> {
    let out = Command::new(std::env::var("CARGO").unwrap_or("cargo".into()))
        .args([
            "metadata",
            "--no-deps",
            "--format-version",
            "1",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("running cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut packages = BTreeMap::new();
    for p in v["packages"].as_array().unwrap() {
        let mut package = Package::default();
        for t in p["targets"].as_array().unwrap() {
            let kinds = t["kind"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap().to_string())
                .collect();
            package.targets.insert(
                t["name"].as_str().unwrap().to_string(),
                (kinds, PathBuf::from(t["src_path"].as_str().unwrap())),
            );
        }
        packages.insert(p["name"].as_str().unwrap().to_string(), package);
    }
    packages
}

/// The `#[test]` functions of a target whose root file is `root_file`, by
/// their full names (`module::path::name`, as `--list` prints them): the
/// `.rs` files beside the root and under its folder, module paths from
/// the file paths and inline `mod NAME {` blocks.
fn test_names(root_file: &Path) -> Vec<String> {
    let dir = root_file.parent().unwrap();
    let single = root_file
        .file_name()
        .is_some_and(|n| n != "lib.rs" && n != "main.rs");
    let files: Vec<PathBuf> = if single {
        vec![root_file.to_path_buf()]
    } else {
        let mut v = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    v.push(p);
                }
            }
        }
        v
    };
    let mut names = Vec::new();
    for file in files {
        let mut module: Vec<String> = if single {
            Vec::new()
        } else {
            let rel = file.strip_prefix(dir).unwrap().with_extension("");
            rel.components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .filter(|c| c != "lib" && c != "main" && c != "mod")
                .collect()
        };
        let base = module.len();
        // Inline modules: (name, brace depth at which they close).
        let mut open: Vec<usize> = Vec::new();
        let mut depth = 0usize;
        let mut test_next = false;
        let text = std::fs::read_to_string(&file).unwrap();
        for line in text.lines() {
            let t = line.trim_start();
            if t.starts_with("//") {
                continue;
            }
            if t.starts_with("#[test]") {
                test_next = true;
            }
            let words: Vec<&str> = t.split_whitespace().collect();
            if let Some(i) = words.iter().position(|w| *w == "mod")
                && words.get(i + 2) == Some(&"{")
            {
                module.push(words[i + 1].to_string());
                open.push(depth);
            }
            if test_next && let Some(i) = words.iter().position(|w| *w == "fn") {
                let name = words[i + 1].split(['(', '<']).next().unwrap();
                let mut full = module.clone();
                full.push(name.to_string());
                names.push(full.join("::"));
                test_next = false;
            }
            for c in line.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth = depth.saturating_sub(1);
                        if open.last() == Some(&depth) {
                            open.pop();
                            module.truncate(base + open.len());
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    names
}

/// `cargo` options that take a value.
const CARGO_VALUED: [&str; 12] = [
    "-p",
    "--package",
    "--bin",
    "--example",
    "--test",
    "--bench",
    "--profile",
    "--features",
    "--manifest-path",
    "--target",
    "-j",
    "--jobs",
];

/// What is wrong with one `cargo` command, if anything.
fn check_cargo(words: &[String], packages: &BTreeMap<String, Package>) -> Result<(), String> {
    let Some(sub) = words.get(1) else {
        return Ok(()); // `cargo` alone
    };
    let (cargo_args, after) = match words.iter().position(|w| w == "--") {
        Some(i) => (&words[2..i], &words[i + 1..]),
        None => (&words[2..], &words[words.len()..]),
    };
    match sub.as_str() {
        "install" | "fmt" | "clippy" | "doc" | "metadata" | "update" => return Ok(()),
        "fuzz" => {
            // `cargo fuzz run TARGET`: a [[bin]] of fuzz/Cargo.toml (the
            // fuzz crate is outside the workspace).
            let target = cargo_args.get(1).ok_or("cargo fuzz without a target")?;
            let manifest = std::fs::read_to_string(root().join("fuzz/Cargo.toml")).unwrap();
            return if manifest.contains(&format!("name = \"{target}\"")) {
                Ok(())
            } else {
                Err(format!("no fuzz target {target} in fuzz/Cargo.toml"))
            };
        }
        "run" | "test" | "build" | "bench" | "check" => {}
        other => return Err(format!("unknown cargo subcommand {other}")),
    }
    let mut selected: Vec<&str> = Vec::new();
    let mut wanted: Vec<(&str, &str)> = Vec::new(); // (kind, name)
    let mut filters: Vec<&str> = Vec::new();
    let mut i = 0;
    while i < cargo_args.len() {
        let a = cargo_args[i].as_str();
        let value = cargo_args.get(i + 1).map(String::as_str);
        match a {
            "-p" | "--package" => selected.push(value.ok_or("-p without a package")?),
            "--bin" => wanted.push(("bin", value.ok_or("--bin without a name")?)),
            "--example" => wanted.push(("example", value.ok_or("--example without a name")?)),
            "--test" => wanted.push(("test", value.ok_or("--test without a name")?)),
            "--bench" => wanted.push(("bench", value.ok_or("--bench without a name")?)),
            "--lib" => wanted.push(("lib", "")),
            "--manifest-path" => {
                let m = value.ok_or("--manifest-path without a path")?;
                // Beside the checkout (../shared): checked where it is.
                let beside = m.starts_with("../shared/");
                let checkable = !beside || root().join("../shared").exists();
                if checkable && !root().join(m).exists() {
                    return Err(format!("{m} does not exist"));
                }
                return Ok(()); // another workspace's targets
            }
            _ if !a.starts_with('-') && sub == "test" => filters.push(a),
            _ => {}
        }
        i += if CARGO_VALUED.contains(&a) { 2 } else { 1 };
    }
    for p in &selected {
        if !packages.contains_key(*p) {
            return Err(format!("no package {p} in the workspace"));
        }
    }
    let scope: Vec<&Package> = if selected.is_empty() {
        packages.values().collect()
    } else {
        selected.iter().map(|p| &packages[*p]).collect()
    };
    let mut roots: Vec<&PathBuf> = Vec::new();
    for (kind, name) in &wanted {
        let found: Vec<&PathBuf> = scope
            .iter()
            .flat_map(|p| &p.targets)
            .filter(|(n, (kinds, _))| {
                kinds
                    .iter()
                    .any(|k| k == kind || (*kind == "lib" && k.ends_with("lib")))
                    && (kind == &"lib" || n == name)
            })
            .map(|(_, (_, src))| src)
            .collect();
        if found.is_empty() {
            return Err(format!("no {kind} target {name} in {selected:?}"));
        }
        roots.extend(found);
    }
    // `cargo run` with no --bin: the package's one binary.
    let bin = match (sub.as_str(), wanted.iter().find(|(k, _)| *k == "bin")) {
        ("run", Some((_, b))) => Some(b.to_string()),
        ("run", None) if !wanted.iter().any(|(k, _)| *k == "example") => {
            let bins: Vec<&String> = scope
                .iter()
                .flat_map(|p| &p.targets)
                .filter(|(_, (k, _))| k.iter().any(|k| k == "bin"))
                .map(|(n, _)| n)
                .collect();
            match bins.as_slice() {
                [one] => Some(one.to_string()),
                _ => return Err(format!("cargo run picks no single binary among {bins:?}")),
            }
        }
        _ => None,
    };
    if let Some(bin) = bin {
        let mut line = vec![bin.clone()];
        line.extend(after.iter().cloned());
        check_binary(&line)?;
    }
    if sub == "test" {
        filters.extend(
            after
                .iter()
                .map(String::as_str)
                .filter(|a| !a.starts_with('-')),
        );
        if !filters.is_empty() {
            let names: Vec<String> = if roots.is_empty() {
                scope
                    .iter()
                    .flat_map(|p| p.targets.values())
                    .filter(|(k, _)| k.iter().any(|k| k.ends_with("lib") || k == "test"))
                    .flat_map(|(_, src)| test_names(src))
                    .collect()
            } else {
                roots.iter().flat_map(|src| test_names(src)).collect()
            };
            for f in filters {
                if !names.iter().any(|n| n.contains(f)) {
                    return Err(format!("the test filter {f:?} matches no test"));
                }
            }
        }
    }
    Ok(())
}

/// What is wrong with one `phong ...` or `phong-bench ...` command line.
fn check_binary(words: &[String]) -> Result<(), String> {
    match words[0].as_str() {
        "phong" => {
            // Placeholder values (`N`, `SCENE`) may not parse as numbers:
            // only unknown names and conflicts are errors.
            match phong_game::cli::Cli::try_parse_from(words) {
                Ok(_) => Ok(()),
                Err(e) => {
                    use clap::error::ErrorKind as K;
                    match e.kind() {
                        K::UnknownArgument | K::InvalidSubcommand | K::ArgumentConflict => {
                            Err(e.to_string())
                        }
                        _ => Ok(()),
                    }
                }
            }
        }
        "phong-bench" => {
            let sub: Vec<&String> = words[1..]
                .iter()
                .take_while(|w| !w.starts_with('-'))
                .take(1)
                .collect();
            let mut help = Command::new(env!("CARGO_BIN_EXE_phong-bench"));
            help.args(&sub).arg("--help");
            let out = help.output().expect("running phong-bench --help");
            if !out.status.success() {
                return Err(format!(
                    "phong-bench {sub:?}: {}",
                    String::from_utf8_lossy(&out.stderr)
                ));
            }
            let text = String::from_utf8_lossy(&out.stdout);
            for flag in words.iter().filter(|w| w.starts_with("--")) {
                let flag = flag.split('=').next().unwrap();
                if flag != "--help"
                    && !text.contains(&format!("{flag} "))
                    && !text.contains(&format!("{flag}\n"))
                {
                    return Err(format!("phong-bench {sub:?} has no {flag}"));
                }
            }
            Ok(())
        }
        other => Err(format!("unknown binary {other}")),
    }
}

#[test]
fn every_documented_command_names_real_packages_targets_flags_and_tests() {
    let packages = metadata();
    let mut checked = BTreeSet::new();
    let mut problems = Vec::new();
    for (file, text) in documents() {
        for command in commands(&text) {
            let words: Vec<&str> = command.split_whitespace().collect();
            let line = concrete(&words);
            let result = match line[0].as_str() {
                "cargo" => check_cargo(&line, &packages),
                _ => check_binary(&line),
            };
            if let Err(e) = result {
                problems.push(format!("{file}: `{command}`: {e}"));
            }
            checked.insert(format!("{file}: {command}"));
        }
    }
    eprintln!("documented commands checked: {}", checked.len());
    for c in &checked {
        eprintln!("  {c}");
    }
    assert!(checked.len() >= 20, "only {} commands found", checked.len());
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

#[test]
fn the_checker_refuses_what_a_reader_would_trip_on() {
    let packages = metadata();
    let bad = |line: &str| {
        let words: Vec<&str> = line.split_whitespace().collect();
        let line = concrete(&words);
        match line[0].as_str() {
            "cargo" => check_cargo(&line, &packages),
            _ => check_binary(&line),
        }
        .is_err()
    };
    // The issue's own example: a filter that runs no test.
    assert!(bad("cargo test -p phong_engine --lib bake::uv"));
    assert!(!bad("cargo test -p phong_bake --lib uv"));
    assert!(bad("cargo test -p phong_tests --test stability"));
    assert!(!bad("cargo test -p phong_tests --test engine -- stability"));
    assert!(bad("cargo run -p phong_nothing"));
    assert!(bad(
        "cargo run --release -p phong_game -- render x.ron --no-such-flag"
    ));
    assert!(!bad(
        "cargo run --release -p phong_game -- render SCENE [--width W --height H] [--shading flat|auto]"
    ));
    assert!(bad("phong render SCENE --frames 3 --reference"));
    assert!(bad("phong-bench fill --no-such-flag"));
    assert!(!bad("phong-bench fill --lights 1,4"));
    assert!(bad("cargo run -p phong_examples --example no_such_host"));
    assert!(bad("cargo fuzz run no_such_target"));
}

/// The first ```rust block after `marker` in the README.
fn block_after<'a>(readme: &'a str, marker: &str) -> &'a str {
    let at = readme
        .find(marker)
        .unwrap_or_else(|| panic!("{marker} not in README.md"));
    let start = readme[at..].find("```rust\n").unwrap() + at + "```rust\n".len();
    let len = readme[start..].find("```").unwrap();
    &readme[start..start + len]
}

#[test]
fn the_readme_is_short_its_snippet_compiles_and_its_keys_are_the_demo_s() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(
        lines <= 300,
        "README.md is {lines} lines: move detail to docs/"
    );
    // The embedding snippet is the example's opening, word for word.
    let snippet = block_after(
        &readme,
        "<!-- compiled: engine/examples/readme_embed.rs -->",
    );
    let example = std::fs::read_to_string(root().join("engine/examples/readme_embed.rs")).unwrap();
    assert!(
        example.starts_with(snippet),
        "README.md's embedding snippet differs from engine/examples/readme_embed.rs"
    );
    // The key table: one row per entry of the demo's own list.
    let rows: Vec<(String, String)> = readme
        .lines()
        .skip_while(|l| !l.starts_with("| key | action |"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split(" | ").map(str::trim).collect();
            (cells[0].to_string(), cells[1].to_string())
        })
        .collect();
    let keys: Vec<(String, String)> = phong_game::controls::KEYS
        .iter()
        .map(|(k, what)| (k.to_string(), what.to_string()))
        .collect();
    assert_eq!(rows, keys, "README.md's key table against controls::KEYS");
}

/// Each crate's modules refer to each other one way: the top-level
/// modules of every crate's `src/` (a file `src/m.rs` or a folder `src/m/`)
/// and the `crate::OTHER` paths their code (before its test module) names
/// form no circle. docs/architecture.md draws these graphs.
#[test]
fn no_crate_has_an_import_circle_between_its_modules() {
    let root = root();
    let mut circles = Vec::new();
    for krate in [
        "engine/core",
        "engine/render",
        "engine/reference",
        "engine/io",
        "engine/bake",
        "engine/phong_engine",
        "game",
        "bench",
        "tools",
        "tools/corridor",
    ] {
        let src = root.join(krate).join("src");
        let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        let mut stack = vec![src.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                    continue;
                }
                if p.extension().is_none_or(|x| x != "rs") {
                    continue;
                }
                let rel = p.strip_prefix(&src).unwrap();
                let first = rel
                    .components()
                    .next()
                    .unwrap()
                    .as_os_str()
                    .to_string_lossy();
                let module = first.trim_end_matches(".rs").to_string();
                if module == "lib" || module == "main" {
                    continue;
                }
                let text = std::fs::read_to_string(&p).unwrap();
                // Code only: before the test module, without comments (doc
                // links name other modules without depending on them).
                let code: String = text
                    .split("#[cfg(test)]")
                    .next()
                    .unwrap()
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join("\n");
                let named = uses.entry(module.clone()).or_default();
                for (i, _) in code.match_indices("crate::") {
                    let other: String = code[i + 7..]
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    // `crate::{a, b}` groups are not used here; a name
                    // of this module's own is no edge.
                    if !other.is_empty() && other != module {
                        named.insert(other);
                    }
                }
            }
        }
        // Depth-first search for a back edge.
        fn visit(
            m: &str,
            uses: &BTreeMap<String, BTreeSet<String>>,
            path: &mut Vec<String>,
            done: &mut BTreeSet<String>,
            circles: &mut Vec<String>,
        ) {
            if let Some(i) = path.iter().position(|p| p == m) {
                circles.push(path[i..].join(" -> ") + " -> " + m);
                return;
            }
            if !done.insert(m.to_string()) {
                return;
            }
            path.push(m.to_string());
            for o in uses.get(m).into_iter().flatten() {
                if uses.contains_key(o) {
                    visit(o, uses, path, done, circles);
                }
            }
            path.pop();
        }
        let mut done = BTreeSet::new();
        let mut found = Vec::new();
        for m in uses.keys() {
            visit(m, &uses, &mut Vec::new(), &mut done, &mut found);
        }
        circles.extend(found.into_iter().map(|c| format!("{krate}: {c}")));
    }
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

/// The house stays one a newcomer can hold: no source file of the
/// libraries, binaries and tools holds over 800 lines of code (non-blank,
/// non-comment lines before its test module) and no function outside
/// tests runs over 80 lines. Test code (`tests/`, `tests.rs`, a
/// `#[cfg(test)] mod`) is not counted.
#[test]
fn no_file_over_800_code_lines_and_no_function_over_80() {
    let root = root();
    let mut files = Vec::new();
    let mut stack: Vec<PathBuf> = ["engine", "game/src", "bench/src", "tools", "shaders"]
        .iter()
        .map(|d| root.join(d))
        .collect();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                if name != "tests" && name != "target" {
                    stack.push(p);
                }
            } else if name.ends_with(".rs") && name != "tests.rs" {
                files.push(p);
            }
        }
    }
    let mut problems = Vec::new();
    for p in &files {
        let text = std::fs::read_to_string(p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let end = (0..lines.len())
            .find(|&i| {
                lines[i].trim() == "#[cfg(test)]"
                    && lines
                        .get(i + 1)
                        .is_some_and(|l| l.trim_start().starts_with("mod "))
            })
            .unwrap_or(lines.len());
        let code = lines[..end]
            .iter()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with("//"))
            .count();
        let rel = p.strip_prefix(&root).unwrap().display().to_string();
        if code > 800 {
            problems.push(format!("{rel}: {code} lines of code"));
        }
        // Functions: from the `fn` line to the line closing its body.
        let mut i = 0;
        while i < end {
            let t = lines[i].trim_start();
            let is_fn = t.split_whitespace().take(4).any(|w| w == "fn")
                && !t.starts_with("//")
                && !t.starts_with("let ");
            if is_fn {
                let (mut depth, mut opened, mut j) = (0i32, false, i);
                while j < end {
                    for c in lines[j].chars() {
                        match c {
                            '{' => (depth, opened) = (depth + 1, true),
                            '}' => depth -= 1,
                            _ => {}
                        }
                    }
                    if (opened && depth <= 0) || (!opened && lines[j].trim_end().ends_with(';')) {
                        break;
                    }
                    j += 1;
                }
                if j + 1 - i > 80 {
                    problems.push(format!(
                        "{rel}:{}: a function of {} lines",
                        i + 1,
                        j + 1 - i
                    ));
                }
            }
            i += 1;
        }
    }
    assert!(files.len() > 100, "only {} files found", files.len());
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}
