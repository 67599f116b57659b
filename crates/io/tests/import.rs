//! Import of CSV tracks, cameras and labels: round trip with export, and every bad input named
//! by file, line and column.

use asfm_io::export::{cameras_csv, labels_csv, tracks_csv};
use asfm_io::{ImportError, import_csv, import_csv_noted};
use asfm_types::geom::{Iso3, V3};
use asfm_types::{Artifact, Camera, Intrinsics, Observations, PosePrior, TrajectoryMatrix};
use std::path::{Path, PathBuf};

fn scene() -> Observations {
    let mut tracks = TrajectoryMatrix::new(3, 4);
    for f in 0..3 {
        for p in 0..4 {
            if (f + p) % 3 != 0 {
                tracks.set(
                    f,
                    p,
                    [
                        100.0 + f as f64 * 1.25 + p as f64 / 3.0,
                        200.0 - 0.1 * p as f64,
                    ],
                );
            }
        }
    }
    let intrinsics = Intrinsics {
        fx: 1800.0,
        fy: 1790.5,
        cx: 512.0,
        cy: 511.5,
        width: 1024,
        height: 1024,
    };
    let cameras = (0..3)
        .map(|f| Camera {
            time_s: 36.36 * f as f64,
            w_from_cam: Iso3::new(
                V3::new(-25.0, f as f64 * 0.7, 0.1),
                V3::new(0.3, -1.2 + 0.01 * f as f64, 0.4),
            ),
            intrinsics,
            sun_in_w: Some(V3::new(1.0, 0.2 * f as f64, 0.0).normalize()),
            pose_prior: None,
        })
        .collect();
    Observations {
        times_s: (0..3).map(|f| 36.36 * f as f64).collect(),
        cameras: Some(cameras),
        tracks,
        point_ids: vec![10, 11, 12, 13],
        source: "test".into(),
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn export_then_import_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let obs = scene();
    let t = write(dir.path(), "tracks.csv", &tracks_csv(&obs));
    let c = write(dir.path(), "cameras.csv", &cameras_csv(&obs).unwrap());
    let (back, truth) = import_csv(&t, Some(&c), None).unwrap();
    assert!(truth.is_none());
    back.validate().unwrap();
    assert_eq!(back.tracks, obs.tracks);
    assert_eq!(back.point_ids, obs.point_ids);
    assert_eq!(back.times_s, obs.times_s);
    for (a, b) in back
        .cameras
        .unwrap()
        .iter()
        .zip(obs.cameras.as_ref().unwrap())
    {
        assert_eq!(a.intrinsics, b.intrinsics);
        assert_eq!(a.w_from_cam.translation, b.w_from_cam.translation);
        assert!(a.w_from_cam.rotation.angle_to(&b.w_from_cam.rotation) < 1e-12);
        assert!((a.sun_in_w.unwrap() - b.sun_in_w.unwrap()).norm() < 1e-12);
    }
}

#[test]
fn rows_in_any_order_and_labels_give_a_labels_only_truth() {
    let dir = tempfile::tempdir().unwrap();
    let t = write(
        dir.path(),
        "t.csv",
        "frame,point,u,v\n5,9,1,2\n2,7,3,4\n5,7,5,6\n",
    );
    let l = write(dir.path(), "l.csv", "point,part\n9,1\n7,0\n");
    let (obs, truth) = import_csv(&t, None, Some(&l)).unwrap();
    assert!(!obs.has_cameras());
    assert_eq!(obs.point_ids, vec![7, 9]);
    assert_eq!(obs.times_s, vec![2.0, 5.0]);
    assert_eq!(obs.tracks.get(1, 0), Some([5.0, 6.0]));
    assert_eq!(obs.tracks.get(0, 1), None);
    let truth = truth.unwrap();
    truth.validate().unwrap();
    assert_eq!(truth.point_part, vec![0, 1]);
    assert!(truth.w_from_part.is_none());
}

/// `record` is 1-based with the header not counted (0 = the header); the line is the
/// record's + 1 in these single-line-record files.
fn expect_bad(err: ImportError, file: &str, record: u64, column: &str, words: &str) {
    let msg = err.to_string();
    match &err {
        ImportError::Bad {
            path,
            record: r,
            line,
            column: c,
            problem,
        } => {
            assert!(path.ends_with(file), "{msg}");
            assert_eq!(*r, record, "{msg}");
            assert_eq!(*line, record + 1, "{msg}");
            assert_eq!(c, column, "{msg}");
            assert!(problem.contains(words), "{msg}");
        }
        other => panic!("expected a Bad error, got {other}"),
    }
}

#[test]
fn each_bad_input_is_named_by_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cams = cameras_csv(&scene()).unwrap();
    let c = write(d, "cameras.csv", &cams);

    let e = import_csv(&write(d, "a.csv", "frame,point,u\n0,1,2\n"), None, None).unwrap_err();
    expect_bad(e, "a.csv", 0, "v", "missing");
    let e = import_csv(
        &write(d, "b.csv", "frame,point,u,v\n0,1,2,3\n0,2,x7,3\n"),
        None,
        None,
    )
    .unwrap_err();
    expect_bad(e, "b.csv", 2, "u", "not a number");
    let e = import_csv(
        &write(d, "c.csv", "frame,point,u,v\n0,1,NaN,3\n"),
        None,
        None,
    )
    .unwrap_err();
    expect_bad(e, "c.csv", 1, "u", "not finite");
    let e = import_csv(
        &write(d, "d.csv", "frame,point,u,v\n0,1,2,inf\n"),
        None,
        None,
    )
    .unwrap_err();
    expect_bad(e, "d.csv", 1, "v", "not finite");
    let e = import_csv(
        &write(d, "e.csv", "frame,point,u,v\n0,1,2,3\n1,1,2,3\n0,1,4,5\n"),
        None,
        None,
    )
    .unwrap_err();
    expect_bad(e, "e.csv", 3, "point", "duplicate");
    let e = import_csv(
        &write(d, "f.csv", "frame,point,u,v\n0,1,2,3\n7,1,2,3\n"),
        Some(&c),
        None,
    )
    .unwrap_err();
    expect_bad(e, "f.csv", 2, "frame", "no camera");
    let e = import_csv(
        &write(d, "g.csv", "frame,point,u,v\n-1,1,2,3\n"),
        None,
        None,
    )
    .unwrap_err();
    expect_bad(e, "g.csv", 1, "frame", "integer");

    let mut lines: Vec<String> = cams.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[2].split(',').map(String::from).collect();
    fields[5] = "0.9".into();
    lines[2] = fields.join(",");
    let bad_q = write(d, "badq.csv", &(lines.join("\n") + "\n"));
    let t = write(d, "t.csv", "frame,point,u,v\n0,1,2,3\n");
    expect_bad(
        import_csv(&t, Some(&bad_q), None).unwrap_err(),
        "badq.csv",
        2,
        "qw",
        "norm",
    );

    let l = write(d, "labels.csv", "point,part\n1,0\n99,1\n1,2\n");
    expect_bad(
        import_csv(&t, None, Some(&l)).unwrap_err(),
        "labels.csv",
        3,
        "part",
        "point 1 is labelled 2 here and 0 in record 1",
    );

    let ragged = write(d, "ragged.csv", "frame,point,u,v\n0,1,2\n");
    assert!(matches!(
        import_csv(&ragged, None, None).unwrap_err(),
        ImportError::Bad { .. }
    ));
    assert!(matches!(
        import_csv(&d.join("none.csv"), None, None).unwrap_err(),
        ImportError::Io { .. }
    ));
}

#[test]
fn labels_export_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let t = write(dir.path(), "t.csv", "frame,point,u,v\n0,4,1,2\n0,8,3,4\n");
    let l = write(dir.path(), "l.csv", "point,part\n4,2\n8,0\n");
    let (obs, truth) = import_csv(&t, None, Some(&l)).unwrap();
    let truth = truth.unwrap();
    assert_eq!(labels_csv(&obs, &truth), "point,part\n4,1\n8,0\n");
}

#[test]
fn never_seen_points_and_camera_poses_survive_export_then_import_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let mut obs = scene();
    for f in 0..obs.frames() {
        obs.tracks.clear(f, 2); // point id 12 is never seen
    }
    let text = tracks_csv(&obs);
    assert!(text.contains("\n0,12,,\n"), "{text}");
    let t = write(dir.path(), "tracks.csv", &text);
    let c = write(dir.path(), "cameras.csv", &cameras_csv(&obs).unwrap());
    let (back, _) = import_csv(&t, Some(&c), None).unwrap();
    assert_eq!(back.point_ids, obs.point_ids);
    assert_eq!(back.tracks, obs.tracks);
    // Unit quaternions and Sun directions come back with the same bits.
    assert_eq!(back.cameras, obs.cameras);
    // A duplicate names both lines (the first is found by reading the file again).
    let dup = write(
        dir.path(),
        "dup.csv",
        "frame,point,u,v\n0,1,,\n1,1,2,3\n0,1,5,6\n0,2,1,1\n1,1,4,4\n",
    );
    expect_bad(
        import_csv(&dup, None, None).unwrap_err(),
        "dup.csv",
        5,
        "point",
        "point 1 in frame 1 (first in record 2)",
    );
    // A half-empty sighting is still an error.
    let half = write(dir.path(), "half.csv", "frame,point,u,v\n0,1,,3\n");
    expect_bad(
        import_csv(&half, None, None).unwrap_err(),
        "half.csv",
        1,
        "u",
        "not a number",
    );
}

/// `cams` (an exported cameras.csv) with the prior columns appended: `att` and `pos` per
/// record, the cell of record `bad_record` (1-based) replaced by `bad`.
fn with_priors(cams: &str, att: &str, pos: &str, bad_record: usize, bad: &str) -> String {
    let mut out = String::new();
    for (i, line) in cams.lines().enumerate() {
        if i == 0 {
            out.push_str(&format!("{line},sigma_att_deg,sigma_pos_units\n"));
        } else if i == bad_record {
            out.push_str(&format!("{line},{bad},{pos}\n"));
        } else {
            out.push_str(&format!("{line},{att},{pos}\n"));
        }
    }
    out
}

#[test]
fn pose_prior_columns_are_read_and_default_when_absent_or_empty() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let obs = scene();
    let t = write(d, "tracks.csv", &tracks_csv(&obs));
    let cams = cameras_csv(&obs).unwrap();
    // Without the columns the cameras state no prior (consumers take the documented default).
    let (back, _) = import_csv(&t, Some(&write(d, "c0.csv", &cams)), None).unwrap();
    assert!(back.cameras.unwrap().iter().all(|c| c.pose_prior.is_none()));
    // With them every camera carries its prior; an empty cell takes the default.
    let c = write(d, "c1.csv", &with_priors(&cams, "0.05", "0.02", 2, ""));
    let (back, _) = import_csv(&t, Some(&c), None).unwrap();
    back.validate().unwrap();
    let cams_back = back.cameras.unwrap();
    let p = cams_back[0].pose_prior.unwrap();
    assert!((p.attitude_sigma_rad().to_degrees() - 0.05).abs() < 1e-12);
    assert!((p.position_sigma() - 0.02).abs() < 1e-12);
    let p = cams_back[1].pose_prior.unwrap();
    assert!((p.attitude_sigma_rad().to_degrees() - PosePrior::DEFAULT_ATTITUDE_DEG).abs() < 1e-12);
    assert!((p.position_sigma() - 0.02).abs() < 1e-12);
    // Export writes them back.
    let again = cameras_csv(&Observations {
        cameras: Some(cams_back),
        ..obs.clone()
    })
    .unwrap();
    assert!(
        again
            .lines()
            .next()
            .unwrap()
            .ends_with(",sigma_att_deg,sigma_pos_units")
    );
    assert!(again.lines().nth(1).unwrap().ends_with(",0.02"), "{again}");
}

#[test]
fn a_bad_prior_value_names_the_line_the_column_and_the_record() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let obs = scene();
    let t = write(d, "tracks.csv", &tracks_csv(&obs));
    // Five records: frames 3 and 4 (no sightings) copy frame 0's camera.
    let mut cams = cameras_csv(&obs).unwrap();
    let first = cams.lines().nth(1).unwrap().to_string();
    for f in [3, 4] {
        cams.push_str(&format!("{f}{}\n", &first[1..]));
    }
    // The fourth record is the fifth line (the header is line 1): the error says `:4`, names
    // its frame, and says `(line 5)`, the line `sed -n 5p` shows.
    for bad in ["-0.01", "x", "NaN", "inf"] {
        let c = write(
            d,
            "cameras.csv",
            &with_priors(&cams, "0.01", "0.01", 4, bad),
        );
        let fifth = std::fs::read_to_string(&c)
            .unwrap()
            .lines()
            .nth(4)
            .unwrap()
            .to_string();
        assert!(fifth.contains(&format!(",{bad},")), "{fifth}");
        let e = import_csv(&t, Some(&c), None).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("cameras.csv:4: column `sigma_att_deg`"),
            "{msg}"
        );
        assert!(msg.contains("(line 5)"), "{msg}");
        assert!(msg.contains("frame 3"), "{msg}");
        expect_bad(e, "cameras.csv", 4, "sigma_att_deg", "standard deviation");
    }
}

#[test]
fn labels_for_untracked_points_are_accepted_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = write(d, "t.csv", "frame,point,u,v\n0,4,1,2\n0,8,3,4\n");
    // Points 5, 6 and 7 are model points never tracked; 8 is labelled twice alike.
    let l = write(d, "l.csv", "point,part\n4,2\n5,2\n6,9\n8,0\n7,1\n8,0\n");
    let i = import_csv_noted(&t, None, Some(&l), None).unwrap();
    assert_eq!(i.labels_without_tracks, 3);
    assert_eq!(i.repeated_rows, 1);
    let truth = i.truth.as_ref().unwrap();
    // The truth covers the tracked points only; labels 9 and 1 (untracked) make no part.
    assert_eq!(truth.point_part, vec![1, 0]);
    assert_eq!(truth.parts.len(), 2);
    let notes = i.notes();
    assert!(
        notes
            .iter()
            .any(|n| n.contains("3 labelled points not in the tracks")),
        "{notes:?}"
    );
    // A contradiction on an untracked point is still one.
    let l = write(d, "l2.csv", "point,part\n4,2\n8,0\n5,1\n5,3\n");
    expect_bad(
        import_csv(&t, None, Some(&l)).unwrap_err(),
        "l2.csv",
        4,
        "part",
        "point 5 is labelled 3 here and 1 in record 3",
    );
}

#[test]
fn cameras_for_frames_without_sightings_are_accepted_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let obs = scene();
    let t = write(d, "tracks.csv", &tracks_csv(&obs));
    let mut cams = cameras_csv(&obs).unwrap();
    let first = cams.lines().nth(1).unwrap().to_string();
    // Frames 7 and 8 have no sighting; frame 0 is repeated exactly.
    for f in [7, 8] {
        cams.push_str(&format!("{f}{}\n", &first[1..]));
    }
    cams.push_str(&format!("{first}\n"));
    let c = write(d, "cameras.csv", &cams);
    let i = import_csv_noted(&t, Some(&c), None, None).unwrap();
    assert_eq!(i.cameras_without_tracks, 2);
    assert_eq!(i.repeated_rows, 1);
    assert_eq!(i.observations.frames(), 5);
    assert_eq!(
        i.observations.tracks.visible_count(),
        obs.tracks.visible_count()
    );
    i.observations.validate().unwrap();
    assert!(
        i.notes()
            .iter()
            .any(|n| n.contains("2 camera frames with no sighting")),
        "{:?}",
        i.notes()
    );
    // Two different poses for one frame are a contradiction.
    let mut moved: Vec<String> = first.split(',').map(String::from).collect();
    moved[2] = "-24.5".into(); // px
    let c2 = write(d, "c2.csv", &format!("{cams}{}\n", moved.join(",")));
    let records = std::fs::read_to_string(&c2).unwrap().lines().count() as u64 - 1;
    expect_bad(
        import_csv(&t, Some(&c2), None).unwrap_err(),
        "c2.csv",
        records,
        "frame",
        "frame 0 has two different cameras (the first in record 1)",
    );
}

/// A full covariance with cross terms: `A Aᵀ` for a lower-triangular `A` that differs per
/// frame (symmetric positive definite, not a multiple of the identity).
fn full_covariance(f: usize) -> PosePrior {
    let a = nalgebra::Matrix6::<f64>::from_fn(|i, j| {
        if j > i {
            0.0
        } else {
            let scale = if i < 3 { 1e-3 } else { 1e-2 };
            scale * (1.0 + 0.1 * (i + 2 * j + f) as f64) / (1 + i + j) as f64
        }
    });
    let c = a * a.transpose();
    PosePrior::independent(std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)])))
}

#[test]
fn the_pose_covariance_side_file_round_trips_and_names_bad_records() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut obs = scene();
    for (f, c) in obs.cameras.as_mut().unwrap().iter_mut().enumerate() {
        c.pose_prior = Some(full_covariance(f));
    }
    let t = write(d, "tracks.csv", &tracks_csv(&obs));
    let c = write(d, "cameras.csv", &cameras_csv(&obs).unwrap());
    let side = asfm_io::export::pose_covariance_csv(&obs).unwrap();
    let p = write(d, "pose_covariance.csv", &side);
    // The σ columns alone keep only the RMS; the side file keeps every entry bit for bit.
    let rms = import_csv_noted(&t, Some(&c), None, None).unwrap();
    assert_ne!(rms.observations.cameras, obs.cameras);
    let full = import_csv_noted(&t, Some(&c), None, Some(&p)).unwrap();
    assert_eq!(full.observations.cameras, obs.cameras);

    // A matrix that is not positive semi-definite: record 3 (line 4), named with its frame.
    let mut rows: Vec<String> = side.lines().map(String::from).collect();
    let header: Vec<&str> = rows[0].split(',').collect();
    let col = header.iter().position(|h| *h == "cov_att_x_att_y").unwrap();
    let mut fields: Vec<String> = rows[3].split(',').map(String::from).collect();
    fields[col] = "1".into();
    rows[3] = fields.join(",");
    let bad_psd = write(d, "psd.csv", &(rows.join("\n") + "\n"));
    let e = import_csv_noted(&t, Some(&c), None, Some(&bad_psd)).unwrap_err();
    assert!(e.to_string().contains("psd.csv:3:"), "{e}");
    assert!(e.to_string().contains("(line 4)"), "{e}");
    expect_bad(
        e,
        "psd.csv",
        3,
        "row",
        "frame 2 is not positive semi-definite",
    );

    // A value that is not a number names its column.
    fields[col] = "x".into();
    rows[3] = fields.join(",");
    let bad_num = write(d, "num.csv", &(rows.join("\n") + "\n"));
    let e = import_csv_noted(&t, Some(&c), None, Some(&bad_num)).unwrap_err();
    expect_bad(e, "num.csv", 3, "cov_att_x_att_y", "not a number");

    // A missing entry, a frame the cameras do not have, and a side file without cameras.
    let short = write(d, "short.csv", "frame,cov_att_x_att_x\n0,1e-6\n");
    let e = import_csv_noted(&t, Some(&c), None, Some(&short)).unwrap_err();
    expect_bad(e, "short.csv", 0, "cov_att_x_att_y", "missing");
    let extra_frame = side.lines().nth(1).unwrap().replacen('0', "99", 1);
    let extra = write(d, "extra.csv", &format!("{side}{extra_frame}\n"));
    let e = import_csv_noted(&t, Some(&c), None, Some(&extra)).unwrap_err();
    let records = side.lines().count() as u64;
    expect_bad(
        e,
        "extra.csv",
        records,
        "frame",
        "frame 99 is not in the cameras file",
    );
    let e = import_csv_noted(&t, None, None, Some(&p)).unwrap_err();
    assert!(e.to_string().contains("need the cameras file"), "{e}");
}

#[test]
fn drift_columns_round_trip_and_the_side_file_keeps_the_drift() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut obs = scene();
    let frames = obs.frames();
    for (f, c) in obs.cameras.as_mut().unwrap().iter_mut().enumerate() {
        let walked = 0.2 * (f as f64 / (frames - 1) as f64).sqrt();
        c.pose_prior = Some(PosePrior {
            drift: PosePrior::isotropic(walked, 0.5 * walked).covariance,
            ..PosePrior::isotropic(0.01, 0.02)
        });
    }
    let t = write(d, "tracks.csv", &tracks_csv(&obs));
    let text = cameras_csv(&obs).unwrap();
    assert!(
        text.lines()
            .next()
            .unwrap()
            .ends_with(",sigma_att_deg,sigma_pos_units,drift_att_deg,drift_pos_units"),
        "{text}"
    );
    let c = write(d, "cameras.csv", &text);
    let close = |a: &[[f64; 6]; 6], b: &[[f64; 6]; 6]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(1e-300))
    };
    let (back, _) = import_csv(&t, Some(&c), None).unwrap();
    for (a, b) in back
        .cameras
        .unwrap()
        .iter()
        .zip(obs.cameras.as_ref().unwrap())
    {
        let (pa, pb) = (a.pose_prior.unwrap(), b.pose_prior.unwrap());
        assert!(close(&pa.covariance, &pb.covariance), "{pa:?} vs {pb:?}");
        assert!(close(&pa.drift, &pb.drift), "{pa:?} vs {pb:?}");
    }
    // The side file replaces the per-frame part only: the drift stays.
    let p = write(
        d,
        "pose_covariance.csv",
        &asfm_io::export::pose_covariance_csv(&obs).unwrap(),
    );
    let full = import_csv_noted(&t, Some(&c), None, Some(&p)).unwrap();
    for (a, b) in full
        .observations
        .cameras
        .unwrap()
        .iter()
        .zip(obs.cameras.as_ref().unwrap())
    {
        let (pa, pb) = (a.pose_prior.unwrap(), b.pose_prior.unwrap());
        assert_eq!(pa.covariance, pb.covariance);
        assert!(close(&pa.drift, &pb.drift));
    }
    // A bad drift value names its record and column.
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<String> = rows[2].split(',').map(String::from).collect();
    let n = fields.len();
    fields[n - 2] = "-1".into();
    rows[2] = fields.join(",");
    let bad = write(d, "bad_drift.csv", &(rows.join("\n") + "\n"));
    let e = import_csv(&t, Some(&bad), None).unwrap_err();
    expect_bad(e, "bad_drift.csv", 2, "drift_att_deg", "standard deviation");
}
