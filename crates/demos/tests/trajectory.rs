//! `Trajectory::new` accepts only valid data.
mod common;
use common::synthetic;
use demos::{End, Trajectory};

fn v(n: usize) -> Vec<f32> {
    (0..n).map(|i| i as f32 * 0.5).collect()
}

#[test]
fn valid_trajectory_keeps_each_steps_own_next_state() {
    let t = Trajectory::new(
        3,
        2,
        v(15),
        v(10),
        v(15).iter().map(|x| x + 100.0).collect(),
        End::Terminated,
    )
    .unwrap();
    assert_eq!(t.len(), 5);
    assert_eq!(t.state(2), &[3.0, 3.5, 4.0]);
    assert_eq!(t.action(4), &[4.0, 4.5]);
    assert_eq!(t.next_state(2), &[103.0, 103.5, 104.0]);
    assert!(t.is_terminal_step(4));
    assert!(!t.is_terminal_step(3));
    let tr = synthetic(0, 5, 3, 2, End::Truncated);
    assert!(!tr.is_terminal_step(4), "a time-limit end is not terminal");
}

#[test]
fn rejects_bad_shapes_and_values() {
    let cases: Vec<(Result<Trajectory, demos::DemoError>, &str)> = vec![
        (
            Trajectory::new(3, 2, vec![], vec![], vec![], End::Truncated),
            "at least one step",
        ),
        (
            Trajectory::new(0, 2, v(3), v(2), v(3), End::Truncated),
            "dimensions must be",
        ),
        (
            Trajectory::new(3, 0, v(3), v(2), v(3), End::Truncated),
            "dimensions must be",
        ),
        (
            Trajectory::new(3, 2, v(14), v(10), v(14), End::Truncated),
            "not a multiple of obs_dim 3",
        ),
        (
            Trajectory::new(3, 2, v(15), v(10), v(12), End::Truncated),
            "next_states has 12 values, expected 5×3",
        ),
        (
            Trajectory::new(3, 2, v(15), v(8), v(15), End::Truncated),
            "actions has 8 values, expected 5×2",
        ),
    ];
    for (r, msg) in cases {
        let e = r.unwrap_err().to_string();
        assert!(e.contains(msg), "{e:?} should mention {msg:?}");
    }
    let mut s = v(15);
    s[7] = f32::NAN;
    let e = Trajectory::new(3, 2, s, v(10), v(15), End::Truncated)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("states has a non-finite value (NaN) at step 2, column 1"),
        "{e}"
    );
    let mut a = v(10);
    a[9] = f32::INFINITY;
    let e = Trajectory::new(3, 2, v(15), a, v(15), End::Truncated)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("actions has a non-finite value (inf) at step 4, column 1"),
        "{e}"
    );
    let mut n = v(15);
    n[0] = f32::NEG_INFINITY;
    let e = Trajectory::new(3, 2, v(15), v(10), n, End::Truncated)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("next_states has a non-finite value (-inf) at step 0, column 0"),
        "{e}"
    );
}
