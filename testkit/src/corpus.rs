//! The corpus of malformed files the bad-input tests refuse (testkit/corpus/).

use crate::workspace_root;

/// The path of corpus file `name`.
pub fn path(name: &str) -> String {
    workspace_root()
        .join("testkit/corpus")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// The malformed policies and what each refusal must say (malformed-policies.tsv).
pub fn malformed_policies() -> Vec<(String, String)> {
    let table = std::fs::read_to_string(path("malformed-policies.tsv"))
        .expect("testkit/corpus/malformed-policies.tsv");
    table
        .lines()
        .filter(|line| !line.starts_with('#'))
        .filter_map(|line| line.split_once('\t'))
        .map(|(file, said)| (file.to_owned(), said.to_owned()))
        .collect()
}
