//! Loading models: from a file, from memory through the VFS, and the errors of both.

use mujoco_sys::{MjError, Model, check_version};

const BALL: &str = r#"<mujoco model="ball">
  <worldbody>
    <geom type="plane" size="5 5 .1"/>
    <body name="ball" pos="0 0 1">
      <freejoint/>
      <geom type="sphere" size="0.1" mass="1"/>
    </body>
  </worldbody>
  <actuator/>
</mujoco>"#;

#[test]
fn library_matches_the_bindings() {
    check_version().unwrap();
    assert_eq!(mujoco_sys::library_version(), 222);
}

#[test]
fn model_from_memory_has_the_expected_sizes() {
    let m = Model::from_xml_str("ball.xml", BALL).unwrap();
    assert_eq!((m.nq(), m.nv(), m.nu(), m.nbody()), (7, 6, 0, 2));
    assert_eq!(m.body_id("ball"), Some(1));
    assert_eq!(m.body_id("nope"), None);
    assert_eq!(m.qpos0(), &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    assert_eq!(m.timestep(), 0.002);
}

#[test]
fn model_from_file_equals_model_from_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ball.xml");
    std::fs::write(&path, BALL).unwrap();
    let a = Model::from_file(&path).unwrap();
    let b = Model::from_xml_str("ball.xml", BALL).unwrap();
    assert_eq!(a.qpos0(), b.qpos0());
    assert_eq!(a.nbody(), b.nbody());
}

#[test]
fn missing_file_names_the_path_and_mujocos_message() {
    let err = Model::from_file("/nonexistent/dir/robot.xml")
        .err()
        .unwrap();
    let MjError::Load { path, message } = &err else {
        panic!("{err:?}")
    };
    assert_eq!(path, "/nonexistent/dir/robot.xml");
    assert!(!message.is_empty(), "MuJoCo gives a reason");
    assert!(
        err.to_string().contains("/nonexistent/dir/robot.xml"),
        "{err}"
    );
}

#[test]
fn broken_xml_gives_mujocos_message_not_an_abort() {
    // Unclosed element: a parse error.
    let err = Model::from_xml_str(
        "broken.xml",
        "<mujoco><worldbody><body></worldbody></mujoco>",
    )
    .err()
    .unwrap();
    let text = err.to_string();
    assert!(text.contains("broken.xml"), "{text}");
    assert!(
        text.to_lowercase().contains("error"),
        "MuJoCo's message is included: {text}"
    );
    // Well-formed XML, invalid model: an unknown attribute value.
    let err = Model::from_xml_str(
        "bad_type.xml",
        "<mujoco><worldbody><geom type=\"cube\" size=\"1\"/></worldbody></mujoco>",
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        err.contains("bad_type.xml") && err.contains("type"),
        "{err}"
    );
}

#[test]
fn names_with_nul_bytes_are_rejected() {
    assert!(matches!(
        Model::from_xml_str("a\0b.xml", BALL),
        Err(MjError::Invalid(_))
    ));
    let r = Model::from_file("a\0b.xml");
    assert!(matches!(r, Err(MjError::Invalid(_))), "{:?}", r.err());
}
