//! Every committed resolved config (`results/**/config.yaml`) parses and prints back as the
//! same text: the results store and resumed runs compare configs read from these files.

use std::path::{Path, PathBuf};
use trainer::Config;

/// Keys added after some of the committed runs: their files lack these lines, and the default
/// printed here is what those runs used.
const ADDED_LATER: [&str; 13] = [
    "  state_slope_weight: 0.0",
    "    bc_weight: 0.0",
    "    sac_expert_fraction: null",
    "  disc_ratio: null",
    "    reward: logit",
    "    disc_state_slope_weight: 0.0",
    "    disc_pu_prior: 0.0",
    "    critic_layer_norm: false",
    "normalize_std_floor: 0.0",
    "normalize_drop_constant: false",
    "  actor_avg_rate: 0.0",
    "  actor_avg_window: 0",
    "checkpoint_keep_interval: 0",
];

fn config_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            config_files(&p, out);
        } else if p.file_name().is_some_and(|n| n == "config.yaml") {
            out.push(p);
        }
    }
}

/// Where `printed` differs from `file` other than by the lines of [`ADDED_LATER`].
fn difference(file: &str, printed: &str) -> Option<String> {
    let mut file_lines = file.lines().peekable();
    for line in printed.lines() {
        if file_lines.peek() == Some(&line) {
            file_lines.next();
        } else if !ADDED_LATER.contains(&line) {
            return Some(format!(
                "printed `{line}`, file has `{}`",
                file_lines.peek().unwrap_or(&"<end>")
            ));
        }
    }
    if let Some(rest) = file_lines.next() {
        return Some(format!("file has `{rest}` after the printed text"));
    }
    (file.ends_with('\n') != printed.ends_with('\n')).then(|| "final newline differs".into())
}

#[test]
fn committed_results_configs_print_back_unchanged() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results");
    let mut files = Vec::new();
    config_files(&root, &mut files);
    assert!(!files.is_empty(), "no config.yaml under {}", root.display());
    let texts: Vec<String> = files
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    // Keys newer than every stored run: no file has their lines yet.
    let unseen: Vec<&str> = ADDED_LATER
        .iter()
        .copied()
        .filter(|l| !texts.iter().any(|t| t.lines().any(|x| x == *l)))
        .collect();
    let (mut exact, mut bad) = (0, Vec::new());
    for (p, text) in files.iter().zip(&texts) {
        let cfg =
            Config::from_yaml(text, &p.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        let printed = cfg.to_yaml().unwrap();
        let mut without_unseen: String = printed
            .lines()
            .filter(|l| !unseen.contains(l))
            .collect::<Vec<_>>()
            .join("\n");
        without_unseen.push('\n');
        if printed == *text || without_unseen == *text {
            exact += 1;
        } else if let Some(d) = difference(text, &printed) {
            bad.push(format!("{}: {d}", p.display()));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    assert!(
        exact > 0,
        "no committed config printed back byte for byte (but for keys no stored run has yet)"
    );
}

#[test]
fn difference_allows_only_the_later_keys() {
    let printed = "a: 1\nlearner:\n  disc_ratio: null\n";
    assert_eq!(difference(printed, printed), None);
    assert_eq!(difference("a: 1\nlearner:\n", printed), None);
    assert!(difference("a: 2\nlearner:\n", printed).is_some());
    assert!(difference("a: 1\nlearner:\n  disc_ratio: null\nb: 0\n", printed).is_some());
    assert!(difference("a: 1\nlearner:\n  disc_ratio: null", printed).is_some());
}
