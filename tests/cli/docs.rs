//! Every `arm-cli` command line the tool's own text shows (the README's usage lines and
//! every `--help` text) names a command, subcommand and options that exist (issue 24: the
//! text named `calibrate joints --arm`, which has no `--arm`).

use std::collections::BTreeMap;

use crate::arm_cli;

fn help(path: &[&str]) -> String {
    let mut args: Vec<&str> = path.to_vec();
    args.push("--help");
    let out = arm_cli(&args);
    assert!(out.status.success(), "arm-cli {args:?} failed");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The subcommand names a `--help` text lists under "Commands:".
fn commands(help: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line.starts_with("Commands:") {
            inside = true;
            continue;
        }
        if inside {
            if !line.starts_with("  ") {
                break;
            }
            if let Some(name) = line.split_whitespace().next() {
                if name != "help" {
                    out.push(name.to_owned());
                }
            }
        }
    }
    out
}

/// The `arm-cli ...` command lines in `text`: the words after `arm-cli` up to a comment,
/// a backtick, a quote or the end of the line.
fn command_lines(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut rest = line;
        while let Some(i) = rest.find("arm-cli ") {
            let tail = &rest[i + "arm-cli ".len()..];
            let end = tail.find(['#', '`', '"', '\'', ';']).unwrap_or(tail.len());
            let words: Vec<String> = tail[..end]
                .split_whitespace()
                .map(|w| w.trim_end_matches([',', '.', ')', ':']).to_owned())
                .collect();
            if !words.is_empty() {
                out.push(words);
            }
            rest = &tail[end..];
        }
    }
    out
}

/// Checks one command line against the tool; `Err` says what does not exist.
fn check(words: &[String], helps: &mut BTreeMap<String, String>) -> Result<(), String> {
    let top = commands(
        &helps
            .entry(String::new())
            .or_insert_with(|| help(&[]))
            .clone(),
    );
    let Some(cmd) = words.first() else {
        return Ok(());
    };
    if cmd.starts_with('-') || cmd.chars().all(|c| c.is_ascii_uppercase()) {
        return Ok(()); // `arm-cli --version`, `arm-cli NAME`: not a command line
    }
    if !top.contains(cmd) {
        return Err(format!("no command {cmd:?}"));
    }
    let mut path = vec![cmd.as_str()];
    let h = helps
        .entry(cmd.clone())
        .or_insert_with(|| help(&[cmd]))
        .clone();
    let subs = commands(&h);
    if !subs.is_empty() {
        // Placeholders (`<COMMAND>`, `[OPTIONS]`) are not subcommands.
        if let Some(sub) = words.get(1).filter(|w| !w.starts_with(['-', '<', '['])) {
            if !subs.contains(sub) {
                return Err(format!("no subcommand {cmd} {sub:?}"));
            }
            path.push(sub);
        }
    }
    let key = path.join(" ");
    let text = helps
        .entry(key.clone())
        .or_insert_with(|| help(&path))
        .clone();
    for w in words.iter().filter(|w| w.starts_with("--")) {
        let flag = w.split(['=', '[', ']']).next().unwrap_or(w);
        let known = [" ", ",", "=", "\n", " <"]
            .iter()
            .any(|end| text.contains(&format!("{flag}{end}")));
        if !known {
            return Err(format!("`arm-cli {key}` has no {flag}"));
        }
    }
    Ok(())
}

#[test]
fn every_command_line_the_readme_and_the_help_texts_show_exists() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let mut helps = BTreeMap::new();
    let mut lines = command_lines(&readme);
    assert!(
        lines.len() >= 30,
        "only {} command lines in the README",
        lines.len()
    );
    // Every command's and subcommand's own help text.
    let top = commands(&help(&[]));
    for c in &top {
        let h = help(&[c]);
        lines.extend(command_lines(&h));
        for s in commands(&h) {
            lines.extend(command_lines(&help(&[c, &s])));
        }
    }
    let mut bad = Vec::new();
    for words in &lines {
        if let Err(e) = check(words, &mut helps) {
            bad.push(format!("arm-cli {}: {e}", words.join(" ")));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // The check can fail: a made-up option and command are caught.
    let mut h = BTreeMap::new();
    assert!(check(&["circle".into(), "--no-such-flag".into()], &mut h).is_err());
    assert!(
        check(
            &["calibrate".into(), "joints".into(), "--arm".into()],
            &mut h
        )
        .is_err()
    );
    assert!(check(&["circel".into()], &mut h).is_err());
}
