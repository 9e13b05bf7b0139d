//! Stepping: typed slices, warnings counted (not printed), MuJoCo errors as Rust errors, and one
//! model shared by threads that each own their data.

use std::sync::Arc;

use mujoco_sys::{Data, MjError, Model, WARNING_NAMES};

const PENDULUM: &str = r#"<mujoco model="pendulum">
  <option timestep="0.01"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/></actuator>
</mujoco>"#;

fn pendulum() -> Arc<Model> {
    Arc::new(Model::from_xml_str("pendulum.xml", PENDULUM).unwrap())
}

#[test]
fn slices_have_model_sizes_and_step_moves_time() {
    let m = pendulum();
    let mut d = Data::new(m.clone()).unwrap();
    assert_eq!(
        (
            d.qpos().len(),
            d.qvel().len(),
            d.ctrl().len(),
            d.act().len()
        ),
        (1, 1, 1, 0)
    );
    assert_eq!((d.xpos().len(), d.cfrc_ext().len()), (2, 2));
    assert_eq!(m.actuator_ctrlrange(), &[[-2.0, 2.0]]);
    d.qpos_mut()[0] = 0.3;
    d.forward().unwrap();
    let x0 = d.xpos()[1];
    for _ in 0..7 {
        d.step().unwrap();
    }
    assert!((d.time() - 0.07).abs() < 1e-12);
    assert!(d.qvel()[0] != 0.0, "gravity swings the pendulum");
    assert_eq!(x0, [0.0, 0.0, 1.0], "the body frame sits at the hinge");
    d.reset().unwrap();
    assert_eq!((d.time(), d.qpos()[0], d.qvel()[0]), (0.0, 0.0, 0.0));
}

#[test]
fn same_inputs_give_bitwise_same_states() {
    let m = pendulum();
    let run = || {
        let mut d = Data::new(m.clone()).unwrap();
        d.qpos_mut()[0] = 1.1;
        for k in 0..53 {
            d.ctrl_mut()[0] = (k as f64 * 0.37).sin() * 3.0;
            d.step().unwrap();
        }
        (d.qpos().to_vec(), d.qvel().to_vec())
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_velocity_is_a_counted_warning_not_silence() {
    let m = pendulum();
    let mut d = Data::new(m).unwrap();
    d.clear_warnings();
    d.qvel_mut()[0] = 1e11; // above mjMAXVAL: MuJoCo warns and resets the state
    d.step().unwrap();
    let counts = d.warning_counts();
    let badqvel = WARNING_NAMES.iter().position(|n| *n == "badqvel").unwrap();
    assert!(counts[badqvel] >= 1, "{counts:?}");
    assert!(d.warning_total() >= 1);
    assert!(d.qvel()[0].abs() < 1.0, "MuJoCo reset the state");
    let msg = mujoco_sys::handlers::take_last_warning().expect("the warning text is captured");
    assert!(msg.to_lowercase().contains("qvel"), "{msg}");
    d.clear_warnings();
    assert_eq!(d.warning_total(), 0);
}

#[test]
fn mujoco_error_becomes_a_rust_error_not_an_abort() {
    // A box resting on the floor with a 100-value arena: compiling works (no contact at qpos0
    // needs little), the first contact overflows MuJoCo's stack and it calls mju_error.
    let xml = r#"<mujoco><size nstack="100"/><worldbody><geom type="plane" size="5 5 .1"/>
      <body pos="0 0 0.15"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>"#;
    let m = Arc::new(Model::from_xml_str("tiny_stack.xml", xml).unwrap());
    let mut d = Data::new(m).unwrap();
    let err = (0..200)
        .find_map(|_| d.step().err())
        .expect("the arena overflows once the box touches down");
    assert!(
        matches!(&err, MjError::Fatal { during: "mj_step", message } if message.contains("Stack overflow")),
        "{err:?}"
    );
    // The data is poisoned until reset: no silent use of a half-updated state.
    let again = d.step().unwrap_err().to_string();
    assert!(again.contains("reset"), "{again}");
    d.reset().unwrap();
    assert_eq!(d.time(), 0.0);
    assert!(
        d.step().is_ok(),
        "after a reset the box is airborne again and needs little stack"
    );
}

#[test]
fn one_model_many_threads() {
    let m = pendulum();
    let handles: Vec<_> = (0..3)
        .map(|k| {
            let m = m.clone();
            std::thread::spawn(move || {
                let mut d = Data::new(m).unwrap();
                d.qpos_mut()[0] = 0.1 * k as f64;
                for _ in 0..100 {
                    d.step().unwrap();
                }
                d.qpos()[0]
            })
        })
        .collect();
    let results: Vec<f64> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let mut d = Data::new(m).unwrap();
    d.qpos_mut()[0] = 0.2;
    for _ in 0..100 {
        d.step().unwrap();
    }
    assert_eq!(
        results[2],
        d.qpos()[0],
        "threads give the single-threaded result"
    );
    assert_eq!(results[0], 0.0, "hanging straight down stays put");
}
