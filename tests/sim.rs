//! The MuJoCo wrapper: loading, errors, named lookup, state save/restore, threads.

use std::sync::Arc;

use tempdata::envs::{AntMaze, AntMazeVariant};
use tempdata::sim::{Data, JointKind, Model, ObjectKind, SimError};

fn ant() -> Arc<Model> {
    Arc::new(AntMaze::compile(AntMazeVariant::UMaze).expect("ant model compiles"))
}

/// Steps `data` `n` times with a fixed, varying control pattern; returns the final qpos.
fn drive(data: &mut Data, start: usize, n: usize) -> Vec<f64> {
    for t in start..start + n {
        for (i, c) in data.ctrl_mut().iter_mut().enumerate() {
            *c = 30.0 * ((t * 7 + i * 3) as f64 * 0.37).sin();
        }
        data.step().expect("stable");
    }
    data.qpos().to_vec()
}

#[test]
fn bad_xml_reports_mujocos_own_message() {
    let err = Model::from_xml_str("broken", "<mujoco><worldbody><bogus/></worldbody></mujoco>")
        .unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, SimError::Load { .. }), "{err:?}");
    assert!(
        text.contains("broken") && text.to_lowercase().contains("unrecognized"),
        "{text}"
    );

    let err = Model::from_xml_str("unclosed", "<mujoco><worldbody>").unwrap_err();
    assert!(
        matches!(err, SimError::Load { ref message, .. } if !message.is_empty()),
        "{err:?}"
    );

    let err = Model::from_xml_file(std::path::Path::new("/nonexistent/model.xml")).unwrap_err();
    assert!(
        matches!(err, SimError::Io { .. }) && err.to_string().contains("/nonexistent/model.xml"),
        "{err}"
    );
}

#[test]
fn model_loads_from_file_too() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ball.xml");
    std::fs::write(&path, r#"<mujoco><worldbody><body name="b"><freejoint name="j"/><geom size="0.1"/></body></worldbody></mujoco>"#).unwrap();
    let m = Model::from_xml_file(&path).unwrap();
    assert_eq!((m.nq(), m.nv()), (7, 6));
    assert_eq!(m.joint("j").unwrap().kind, JointKind::Free);
}

#[test]
fn named_lookup_matches_the_d4rl_ant_layout() {
    let m = ant();
    assert_eq!((m.nq(), m.nv(), m.nu()), (15, 14, 8));
    let root = m.joint("root").unwrap();
    assert_eq!(
        (root.kind, root.qpos_adr, root.dof_adr, root.qpos_len()),
        (JointKind::Free, 0, 0, 7)
    );
    // qpos order hip_1, ankle_1, ..., hip_4, ankle_4 after the 7 free-joint coordinates.
    for (k, name) in [
        "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4",
    ]
    .iter()
    .enumerate()
    {
        let j = m.joint(name).unwrap();
        assert_eq!(
            (j.kind, j.qpos_adr, j.dof_adr),
            (JointKind::Hinge, 7 + k, 6 + k),
            "{name}"
        );
    }
    // D4RL's actuator order: hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.
    let order: Vec<String> = (0..8)
        .map(|a| {
            m.name_of(ObjectKind::Joint, m.actuator_joint(a).unwrap())
                .unwrap()
        })
        .collect();
    assert_eq!(
        order,
        ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]
    );
    assert!(m.ctrl_ranges().iter().all(|&r| r == (-30.0, 30.0)));
    assert!(m.id(ObjectKind::Body, "torso").is_ok());
    assert!(m.id(ObjectKind::Geom, "block_0_0").is_ok());
    assert!(m.id(ObjectKind::Site, "goal").is_ok());
    let err = m.id(ObjectKind::Joint, "hip_9").unwrap_err();
    assert!(
        matches!(err, SimError::UnknownName { kind: "joint", .. })
            && err.to_string().contains("hip_9")
    );
    assert!((m.timestep() - 0.02).abs() < 1e-12);
}

#[test]
fn restored_state_replays_bit_identically() {
    let m = ant();
    let mut d = Data::new(m.clone()).unwrap();
    drive(&mut d, 0, 40);
    let saved = d.state();
    let first = drive(&mut d, 40, 60);
    let first_vel = d.qvel().to_vec();
    d.set_state(&saved).unwrap();
    assert_eq!(d.state(), saved);
    let second = drive(&mut d, 40, 60);
    assert_eq!(first, second, "qpos after restore differs");
    assert_eq!(first_vel, d.qvel(), "qvel after restore differs");
    assert_ne!(first, saved.qpos, "the drive must move the ant");
}

#[test]
fn bad_state_is_rejected_and_leaves_data_untouched() {
    let mut d = Data::new(ant()).unwrap();
    drive(&mut d, 0, 5);
    let before = d.state();
    let mut wrong = before.clone();
    wrong.qvel.pop();
    assert!(matches!(
        d.set_state(&wrong),
        Err(SimError::StateShape {
            field: "qvel",
            expected: 14,
            got: 13
        })
    ));
    let mut nan = before.clone();
    nan.qpos[3] = f64::NAN;
    assert!(matches!(
        d.set_state(&nan),
        Err(SimError::NonFinite {
            field: "qpos",
            index: 3,
            ..
        })
    ));
    assert_eq!(d.state(), before);
}

#[test]
fn unstable_simulation_is_an_error_not_silent() {
    let mut d = Data::new(ant()).unwrap();
    d.qvel_mut()[0] = 1e300;
    let mut failed = false;
    for _ in 0..10 {
        if let Err(e) = d.step() {
            assert!(matches!(e, SimError::Unstable { .. }), "{e}");
            failed = true;
            break;
        }
    }
    assert!(failed, "a 1e300 velocity must be reported");
}

#[test]
fn one_model_many_threads_give_the_single_thread_result() {
    let m = ant();
    let mut reference = Data::new(m.clone()).unwrap();
    let expected = drive(&mut reference, 0, 100);
    let results: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let m = m.clone();
                s.spawn(move || drive(&mut Data::new(m).unwrap(), 0, 100))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in results {
        assert_eq!(r, expected);
    }
}

#[test]
fn reset_restores_the_reference_pose() {
    let m = ant();
    let mut d = Data::new(m.clone()).unwrap();
    drive(&mut d, 0, 20);
    d.reset();
    assert_eq!(d.qpos(), m.qpos0());
    assert!(d.qvel().iter().all(|&v| v == 0.0));
    assert_eq!(d.time(), 0.0);
    assert_eq!(&m.qpos0()[..7], &[0.0, 0.0, 0.75, 1.0, 0.0, 0.0, 0.0]);
}
