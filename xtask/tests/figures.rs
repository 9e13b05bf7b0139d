//! `cargo xtask figures` on a hand-written store: 2 envs (cols) × 2 methods (series) × 2 seeds.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use xtask::figures::{self, FigError};
use xtask::plot;

/// Evaluations at env steps 0, 100, …, 600.
const CURVES: [(&str, &str, u64, [f64; 7]); 8] = [
    ("hopper", "a", 0, [10., 30., 50., 70., 90., 100., 80.]),
    ("hopper", "a", 1, [10., 50., 70., 90., 90., 80., 40.]),
    ("hopper", "b", 0, [0., 10., 20., 30., 40., 50., 60.]),
    ("hopper", "b", 1, [0., 20., 40., 60., 80., 100., 120.]),
    ("walker", "a", 0, [5.; 7]),
    ("walker", "a", 1, [15.; 7]),
    ("walker", "b", 0, [1., 2., 3., 4., 5., 6., 7.]),
    ("walker", "b", 1, [1., 2., 3., 4., 5., 6., 7.]),
];

const FIGURE: &str = r#"{"experiment": "fig", "scale": "tiny", "title": "Tiny & test",
  "claim": "A beats B on Hopper.", "x": "env_step", "rows": null, "cols": "env",
  "series": "method",
  "axes": {"env": ["hopper", "walker"], "method": ["a", "b"], "sampler": ["p20"]},
  "labels": {"hopper": "Hopper", "a": "Method A"}}"#;

fn write(p: &Path, text: &str) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

/// The run directory of one (env, method, seed).
fn run_dir(scale: &Path, env: &str, method: &str, seed: u64) -> PathBuf {
    scale.join(format!("{env}-{method}-s{seed}"))
}

/// `results/fig/tiny/` with FIGURE and the runs of CURVES; returns `results`.
fn store(root: &Path) -> PathBuf {
    let results = root.join("results");
    let scale = results.join("fig/tiny");
    write(&scale.join("figure.json"), FIGURE);
    for (env, method, seed, ys) in CURVES {
        let d = run_dir(&scale, env, method, seed);
        let expert = if env == "hopper" { "100.0" } else { "null" };
        write(
            &d.join("run.json"),
            &format!(
                r#"{{"experiment": "fig", "scale": "tiny", "axes": {{"env": "{env}", "method": "{method}", "sampler": "p20"}}, "seed": {seed}, "expert_return": {expert}}}"#
            ),
        );
        let rev = if seed == 0 { "rev-a" } else { "rev-b-dirty" };
        write(
            &d.join("meta.json"),
            &format!(r#"{{"git_revision": "{rev}", "seed": {seed}}}"#),
        );
        let mut csv = String::from("env_step,update,eval_return_mean,wall_s\n");
        for (i, y) in ys.iter().enumerate() {
            // Seed 1 ran twice as long: wall 2 min (seed 0) and 4 min at the last row.
            let wall = 20.0 * i as f64 * (seed + 1) as f64;
            csv += &format!("{},{},{y},{wall}\n", 100 * i, 500 * i);
        }
        write(&d.join("metrics.csv"), &csv);
    }
    results
}

fn no_fonts() -> Arc<figures::FontDb> {
    Arc::new(figures::FontDb::new())
}

fn err_of(results: &Path, names: &[&str], out: &Path) -> String {
    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    figures::figures(results, &names, out, no_fonts(), |_| {})
        .unwrap_err()
        .to_string()
}

/// `(width, height)` from a PNG's IHDR chunk, after checking the signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    (be(16), be(20))
}

/// The `stroke` colours of the curves (polylines), in drawing order.
fn curve_colours(svg: &str) -> Vec<String> {
    svg.lines()
        .filter(|l| l.starts_with("<polyline"))
        .map(|l| l.split("stroke=\"").nth(1).unwrap()[..7].to_string())
        .collect()
}

#[test]
fn computes_curves_panels_and_expert_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let f = figures::load(&results.join("fig/tiny")).unwrap();
    assert_eq!(f.runs.len(), 8);
    assert_eq!(f.panels.len(), 2);
    let titles: Vec<&str> = f.panels.iter().map(|p| p.title.as_str()).collect();
    assert_eq!(titles, ["Hopper", "walker"]);
    for p in &f.panels {
        assert_eq!(p.curves.len(), 2, "curves in panel {}", p.title);
        let idx: Vec<usize> = p.curves.iter().map(|c| c.0).collect();
        assert_eq!(idx, [0, 1]);
    }
    // The expert line: Hopper's runs know it, Walker's don't.
    assert_eq!(f.panels[0].experts, [100.0]);
    assert!(f.panels[1].experts.is_empty());

    // Hopper / A: mean, min, max over the two seeds at each env step.
    let ha = &f.panels[0].curves[0].1;
    assert_eq!((ha.label.as_str(), ha.runs), ("Method A", 2));
    let want = [
        (0., 10., 10., 10.),
        (100., 40., 30., 50.),
        (200., 60., 50., 70.),
        (300., 80., 70., 90.),
        (400., 90., 90., 90.),
        (500., 90., 80., 100.),
        (600., 60., 40., 80.),
    ];
    assert_eq!(ha.points, want);
    let wb = &f.panels[1].curves[1].1;
    assert_eq!(wb.label, "b");
    assert_eq!(wb.points[6], (600., 7., 7., 7.));

    assert_eq!(f.cells.len(), 4);
    assert_eq!(f.revisions, ["rev-a", "rev-b-dirty"]);

    let svg = figures::svg(&f);
    assert_eq!(svg.matches("<polyline").count(), 4);
    // Bands: every curve has two seeds.
    assert_eq!(svg.matches("<polygon").count(), 4);
    assert_eq!(svg.matches("stroke-dasharray").count(), 1);
    assert!(svg.contains(">expert 100<"), "{svg}");
    assert!(svg.contains(">Tiny &amp; test<"));
    // One legend: each series label once (besides the panel curves, which carry none).
    assert_eq!(svg.matches(">Method A<").count(), 1);
    assert_eq!(svg.matches(">b<").count(), 1);
    let (c0, c1) = (plot::color(0), plot::color(1));
    assert_eq!(curve_colours(&svg), [c0, c1, c0, c1]);
}

#[test]
fn table_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let f = figures::load(&results.join("fig/tiny")).unwrap();
    let r = f.cells[0].row_stats.as_ref().unwrap();
    // Last 5 of seed 0: 50 70 90 100 80 → 78; of seed 1: 70 90 90 80 40 → 74.
    assert_eq!(r.last_means, [78.0, 74.0]);
    assert_eq!((r.mean(), r.std()), (76.0, 2.0));
    assert_eq!(r.final_mean(), 60.0);
    assert_eq!(r.best(), 100.0);
    // Mean curve 10 40 60 80 …: 80% of 100 first at env step 300.
    assert_eq!(r.first_80, Some(300.0));
    assert_eq!(r.late_min, 40.0);
    assert_eq!(r.wall_min, 3.0);
    // Hopper / B: mean 0 15 30 45 60 75 90 reaches 80 only at the last evaluation.
    assert_eq!(f.cells[1].row_stats.as_ref().unwrap().first_80, Some(600.0));
    // No expert: no 80% step.
    assert_eq!(f.cells[2].expert, None);
    assert_eq!(f.cells[2].row_stats.as_ref().unwrap().first_80, None);

    let md = figures::markdown(&f);
    assert!(md.starts_with("# Tiny & test (tiny)\n"), "{md}");
    assert!(md.contains("Claim: A beats B on Hopper."));
    assert_eq!(md.matches("`rev-a`").count(), 1, "{md}");
    assert_eq!(md.matches("`rev-b-dirty`").count(), 1, "{md}");
    assert!(md.contains("| env | method | seeds | final |"), "{md}");
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| Hopper") || l.starts_with("| walker"))
        .collect();
    assert_eq!(
        rows,
        [
            "| Hopper | Method A | 2 | 60 | 76 ± 2 (78, 74) | 76% | 100 | 300 | 40 | 600 | 3.0 |",
            "| Hopper | b | 2 | 90 | 60 ± 20 (40, 80) | 60% | 120 | 600 | 30 | 600 | 3.0 |",
            "| walker | Method A | 2 | 10 | 10 ± 5 (5, 15) | – | 15 | – | 5 | 600 | 3.0 |",
            "| walker | b | 2 | 7 | 5 ± 0 (5, 5) | – | 7 | – | 4 | 600 | 3.0 |",
        ]
    );
}

#[test]
fn empty_cell_is_a_dash_and_keeps_colours() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let scale = results.join("fig/tiny");
    for seed in [0, 1] {
        std::fs::remove_dir_all(run_dir(&scale, "walker", "a", seed)).unwrap();
    }
    let f = figures::load(&scale).unwrap();
    assert_eq!(f.panels[1].curves.len(), 1);
    assert!(f.cells[2].curve.is_none() && f.cells[2].runs.is_empty());
    let md = figures::markdown(&f);
    assert!(
        md.contains("| walker | Method A | 0 | – | – | – | – | – | – | – | – |"),
        "{md}"
    );
    let svg = figures::svg(&f);
    let (c0, c1) = (plot::color(0), plot::color(1));
    assert_eq!(curve_colours(&svg), [c0, c1, c1]);
}

#[test]
fn writes_svg_png_md_and_png_is_twice_the_svg() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let out = tmp.path().join("out/figs");
    let mut printed = Vec::new();
    let written = figures::figures(&results, &[], &out, figures::system_fonts(), |p| {
        printed.push(p.to_path_buf())
    })
    .unwrap();
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["fig-tiny.svg", "fig-tiny.png", "fig-tiny.md"]);
    assert_eq!(printed, written);
    // Nothing else (no temporary files) in the output directory.
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 3);

    let svg = std::fs::read_to_string(out.join("fig-tiny.svg")).unwrap();
    // 2 columns of 490 px + the legend (60 + 7 × "Method A"); 40 px title + one row of 346.
    assert!(
        svg.starts_with(r#"<svg xmlns="http://www.w3.org/2000/svg" width="1096" height="386""#)
    );
    let png = std::fs::read(out.join("fig-tiny.png")).unwrap();
    assert_eq!(png_size(&png), (2192, 772));
}

#[test]
fn png_without_fonts_is_still_written() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let f = figures::load(&results.join("fig/tiny")).unwrap();
    let svg = figures::svg(&f);
    let bare = figures::png(&svg, no_fonts()).unwrap();
    assert_eq!(png_size(&bare), (2192, 772));
    let fonts = figures::system_fonts();
    if !fonts.is_empty() {
        // With fonts the text is drawn, so the picture differs.
        let with = figures::png(&svg, fonts).unwrap();
        assert_eq!(png_size(&with), (2192, 772));
        assert_ne!(with, bare);
    }
}

#[test]
fn fixed_axis_with_two_values_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    write(
        &results.join("fig/tiny/figure.json"),
        &FIGURE.replace(r#""sampler": ["p20"]"#, r#""sampler": ["p20", "p100"]"#),
    );
    let e = err_of(&results, &[], &tmp.path().join("out"));
    assert!(
        e.contains("figure.json") && e.contains("axis `sampler` has 2 values"),
        "{e}"
    );
    assert!(!tmp.path().join("out").exists());
}

#[test]
fn run_with_unknown_value_or_missing_axis_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let d = run_dir(&results.join("fig/tiny"), "hopper", "b", 1);
    let rj = d.join("run.json");
    let good = std::fs::read_to_string(&rj).unwrap();
    write(&rj, &good.replace(r#""method": "b""#, r#""method": "c""#));
    let e = err_of(&results, &[], &tmp.path().join("out"));
    assert!(
        e.contains(&d.display().to_string()) && e.contains("`method` = `c`"),
        "{e}"
    );
    write(&rj, &good.replace(r#", "sampler": "p20""#, ""));
    let e = err_of(&results, &[], &tmp.path().join("out"));
    assert!(
        e.contains(&d.display().to_string()) && e.contains("lacks axis `sampler`"),
        "{e}"
    );
    write(&rj, "{\"experiment\": ");
    let e = err_of(&results, &[], &tmp.path().join("out"));
    assert!(e.contains("run.json: malformed"), "{e}");
}

#[test]
fn unknown_experiment_lists_the_known_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    // A flat older store (run directories without run.json) is not an experiment.
    write(&results.join("sparse/bc-s0/metrics.csv"), "env_step\n");
    let names = vec!["nope".to_string()];
    let e = figures::figures(
        &results,
        &names,
        &tmp.path().join("out"),
        no_fonts(),
        |_| {},
    )
    .unwrap_err();
    assert!(matches!(e, FigError::UnknownExperiment { .. }));
    let e = e.to_string();
    assert!(e.contains("`nope`") && e.contains("known: fig)"), "{e}");
    // Naming the known one works.
    let names = vec!["fig".to_string()];
    let w = figures::figures(
        &results,
        &names,
        &tmp.path().join("out"),
        no_fonts(),
        |_| {},
    );
    assert_eq!(w.unwrap().len(), 3);
}

#[test]
fn missing_x_column_or_figure_json_is_an_error_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let results = store(tmp.path());
    let out = tmp.path().join("out");
    // A second experiment that is broken: the first one is not written either.
    let other = results.join("zz/full");
    std::fs::create_dir_all(&other).unwrap();
    let src = results.join("fig/tiny");
    for e in std::fs::read_dir(&src).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            let d = other.join(e.file_name());
            std::fs::create_dir_all(&d).unwrap();
            for f in std::fs::read_dir(e.path()).unwrap() {
                let f = f.unwrap();
                let text = std::fs::read_to_string(f.path()).unwrap();
                let text = text.replace(
                    r#""experiment": "fig", "scale": "tiny""#,
                    r#""experiment": "zz", "scale": "full""#,
                );
                std::fs::write(d.join(f.file_name()), text).unwrap();
            }
        }
    }
    // No figure.json.
    let e = err_of(&results, &[], &out);
    assert!(
        e.contains(&other.join("figure.json").display().to_string()),
        "{e}"
    );
    assert!(!out.exists(), "an error must leave no output");
    // figure.json with x = `episodes`, a column the metrics lack.
    let fig = FIGURE
        .replace(
            r#""experiment": "fig", "scale": "tiny""#,
            r#""experiment": "zz", "scale": "full""#,
        )
        .replace(r#""x": "env_step""#, r#""x": "episodes""#);
    write(&other.join("figure.json"), &fig);
    let e = err_of(&results, &[], &out);
    assert!(
        e.contains("metrics.csv") && e.contains("no `episodes` column"),
        "{e}"
    );
    assert!(!out.exists());
    // Malformed figure.json.
    write(&other.join("figure.json"), "{");
    let e = err_of(&results, &[], &out);
    assert!(e.contains("figure.json: malformed"), "{e}");
    // Fixed: both experiments are written.
    write(
        &other.join("figure.json"),
        &fig.replace("episodes", "update"),
    );
    let names: Vec<String> = Vec::new();
    let w = figures::figures(&results, &names, &out, no_fonts(), |_| {}).unwrap();
    assert_eq!(w.len(), 6);
    assert!(out.join("zz-full.md").exists());
}
