//! Reading real descriptions: errors that name the place, meshes found or warned about.

use crate::file;
use strata_core::model::Model;
use strata_core::Error;

#[test]
fn malformed_xml_names_file_and_line() {
    let err = Model::from_urdf(file("tests/fixtures/bad.urdf")).unwrap_err();
    match &err {
        Error::Description {
            path,
            line,
            message,
        } => {
            assert!(path.ends_with("bad.urdf"));
            assert!(*line > 0, "{err}");
            assert!(message.contains("malformed XML"), "{message}");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn xacro_files_are_refused_with_the_fix() {
    let err = Model::from_urdf(file("tests/fixtures/robot.urdf.xacro")).unwrap_err();
    assert!(err.to_string().contains("run xacro first"), "{err}");
}

#[test]
fn semantic_errors_name_the_element() {
    let cases = [
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="hinge"><parent link="a"/><child link="b"/></joint></robot>"#,
            "unknown type `hinge`",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>"#,
            "needs a <limit",
        ),
        (
            r#"<robot name="r"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="c"/></joint></robot>"#,
            "child link `c`, which does not exist",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/></robot>"#,
            "several root links",
        ),
        (
            r#"<robot name="r"><link name="a"><collision><geometry><box size="1 -1 1"/></geometry></collision></link></robot>"#,
            "positive length",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="prismatic"><parent link="a"/><child link="b"/><limit lower="1" upper="0"/></joint></robot>"#,
            "exceeds upper limit",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0"/><limit lower="0" upper="1"/></joint></robot>"#,
            "must be 3 finite number(s)",
        ),
    ];
    for (text, expect) in cases {
        let err = Model::from_urdf_str(text).unwrap_err().to_string();
        assert!(err.contains(expect), "expected `{expect}` in: {err}");
    }
}

#[test]
fn missing_meshes_warn_but_kinematics_load() {
    let model = Model::from_urdf(file("tests/fixtures/nomesh.urdf")).unwrap();
    assert!(!model.warnings.is_empty());
    assert!(
        model.warnings[0].contains("not found"),
        "{}",
        model.warnings[0]
    );
    assert!(model.geometries.is_empty());
    assert_eq!(model.nq(), 2);
}

#[test]
fn package_and_relative_mesh_paths_resolve() {
    let model = Model::from_urdf(file("tests/fixtures/meshbot.urdf")).unwrap();
    assert!(model.warnings.is_empty(), "{:?}", model.warnings);
    assert_eq!(
        model.geometries.len(),
        3,
        "package://, relative and scaled .dae meshes"
    );
}

#[test]
fn robot_srdfs_parse() {
    for name in ["ur5_gripper", "panda", "mobile_manipulator"] {
        let s = strata_core::srdf::Srdf::from_file(&file(&format!("robots/{name}.srdf"))).unwrap();
        assert!(!s.disabled.is_empty(), "{name}");
        let model = Model::from_urdf(file(&format!("robots/{name}.urdf"))).unwrap();
        for (a, b, _) in &s.disabled {
            assert!(
                model.link_id(a).is_ok() && model.link_id(b).is_ok(),
                "{name}.srdf names unknown links {a} / {b}"
            );
        }
    }
}
