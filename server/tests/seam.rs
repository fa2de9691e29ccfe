//! The storage seam holds (docs/storage.md): every SQL statement and every reach into an
//! engine's pools lives under `server/src/db/`, and no macro in `server/src` is long enough to
//! hide engine code from rustdoc and the compiler's error messages. These read the sources, so a
//! handler that grows its own query fails here, not in review.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("server/src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn src() -> (PathBuf, Vec<PathBuf>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &mut files);
    files.sort();
    assert!(files.len() > 20, "found the sources: {files:?}");
    (root, files)
}

/// What only `db/` may write: statements, pools, the engine-matching macros, and matches on
/// the engine.
const STORAGE_ONLY: [&str; 12] = [
    "sqlx::query",
    "QueryBuilder",
    "with_pool!",
    "with_writer!",
    "on_tx!",
    "Store::Sqlite",
    "Store::Postgres",
    "SqlitePool",
    "PgPool",
    "SELECT ",
    "INSERT INTO",
    "DELETE FROM",
];

fn storage_words_in(text: &str) -> Vec<&'static str> {
    STORAGE_ONLY
        .iter()
        .copied()
        .filter(|w| text.contains(w))
        .collect()
}

#[test]
fn no_sql_outside_db() {
    let (root, files) = src();
    let db = root.join("db");
    let mut outside = 0;
    for f in files.iter().filter(|f| !f.starts_with(&db)) {
        outside += 1;
        let text = std::fs::read_to_string(f).expect("source");
        let found = storage_words_in(&text);
        assert!(
            found.is_empty(),
            "{} uses {found:?}: move it behind server/src/db/",
            f.display()
        );
    }
    assert!(outside > 10, "the handlers were read");
    // The check sees what it looks for: db/ itself is full of it.
    let api = std::fs::read_to_string(db.join("api.rs")).expect("db/api.rs");
    assert!(storage_words_in(&api).contains(&"SELECT "));
}

/// Lines of each `macro_rules!` definition in `text`, by its braces.
fn macro_lengths(text: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let Some(at) = line.find("macro_rules!") else {
            continue;
        };
        let name: String = line[at + "macro_rules!".len()..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let mut depth = 0i32;
        let mut opened = false;
        for (j, l) in lines[i..].iter().enumerate() {
            for c in l.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if opened && depth <= 0 {
                out.push((name.clone(), j + 1));
                break;
            }
        }
    }
    out
}

#[test]
fn no_macro_holds_engine_code() {
    let (_, files) = src();
    let mut seen = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).expect("source");
        for (name, lines) in macro_lengths(&text) {
            seen += 1;
            assert!(
                lines <= 40,
                "{}: macro {name} is {lines} lines (at most 40)",
                f.display()
            );
        }
    }
    assert!(seen >= 5, "the macros were found: {seen}");
}

#[test]
fn macro_lengths_are_counted_by_braces() {
    let text = "macro_rules! a {\n    () => {\n        1\n    };\n}\nfn x() {}\nmacro_rules! b { () => {} }\n";
    assert_eq!(
        macro_lengths(text),
        [("a".to_owned(), 5), ("b".to_owned(), 1)]
    );
}
