//! The artifact container: round trips of every kind, pinned header bytes, and every failure a
//! reader must name.

use asfm_io::{
    Error, FORMAT_VERSION, Provenance, decode, encode, inspect, read_artifact, write_artifact,
};
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::*;
use std::collections::BTreeMap;
use std::path::Path;

fn observations() -> Observations {
    let mut tracks = TrajectoryMatrix::new(2, 3);
    tracks.set(0, 0, [1.0, 2.0]);
    tracks.set(1, 2, [3.5, 4.25]);
    let intrinsics = Intrinsics {
        fx: 800.0,
        fy: 800.0,
        cx: 512.0,
        cy: 512.0,
        width: 1024,
        height: 1024,
    };
    let cam = |t: f64| Camera {
        time_s: t,
        w_from_cam: Iso3::translation(t, 0.0, -30.0),
        intrinsics,
        sun_in_w: Some(V3::x()),
        pose_prior: None,
    };
    Observations {
        times_s: vec![0.0, 1.0],
        cameras: Some(vec![cam(0.0), cam(1.0)]),
        tracks,
        point_ids: vec![0, 1, 2],
        source: "test".into(),
    }
}

fn truth() -> GroundTruth {
    GroundTruth {
        components: vec![
            ComponentTruth {
                name: "main".into(),
                parent: None,
                joint: None,
                part: 0,
            },
            ComponentTruth {
                name: "panel".into(),
                parent: Some(0),
                joint: Some(0),
                part: 1,
            },
        ],
        joints: vec![JointTruth {
            name: "joint_1".into(),
            parent_component: 0,
            child_component: 1,
            kind: JointKind::Revolute,
            axis_in_parent: V3::y(),
            location_in_parent: P3::new(0.0, 1.0, 0.0),
            angles: vec![0.0, 0.1],
            moving: true,
        }],
        parts: vec![
            PartTruth {
                name: "main".into(),
                components: vec![0],
                parent: None,
                joint: None,
            },
            PartTruth {
                name: "panel".into(),
                components: vec![1],
                parent: Some(0),
                joint: Some(0),
            },
        ],
        root_part: 0,
        point_component: vec![0, 0, 1],
        point_part: vec![0, 0, 1],
        point_face: vec![0, 1, 0],
        point_normal_in_part: vec![V3::x(); 3],
        points_in_part: Some(vec![P3::origin(); 3]),
        w_from_part: Some(vec![vec![Iso3::identity(); 2]; 2]),
        outliers: vec![(1, 2)],
        noise_px: None,
        w_from_cam: None,
        slides: vec![],
        drifting: vec![],
        redetected: vec![],
    }
}

fn segmentation() -> Segmentation {
    Segmentation {
        labels: vec![Some(0), Some(0), Some(1)],
        segments: 2,
        main_body: Some(0),
        method: "test".into(),
    }
}

fn rigid() -> RigidBodies {
    RigidBodies {
        bodies: vec![RigidBody {
            segment: 1,
            frames: vec![0, 1],
            w_from_body: vec![Iso3::identity(); 2],
            points: vec![2],
            shape_in_body: vec![P3::new(1.0, 2.0, 3.0)],
            inlier: vec![true],
            point_rms_px: vec![0.5],
            cost: 1.0,
            reprojection_rms_px: 0.5,
            smoothness_weight: 0.1,
            iterations: 3,
            rejected_sightings: vec![(1, 2)],
            residual_count: 12,
        }],
        failures: vec![(0, "too few points".into())],
    }
}

fn provenance() -> Provenance {
    Provenance {
        stage: "rigid".into(),
        stage_version: 3,
        params_digest: [7; 32],
        inputs: vec![
            ("observations".into(), [1; 32]),
            ("segmentation".into(), [2; 32]),
        ],
    }
}

fn roundtrip<A: Artifact + PartialEq + std::fmt::Debug>(value: A) {
    let bytes = encode(&value, &provenance()).unwrap();
    let (header, back): (_, A) = decode(&bytes, Path::new("mem")).unwrap();
    assert_eq!(header.kind, A::KIND);
    assert_eq!(header.provenance, provenance());
    assert_eq!(back, value, "{} did not round-trip", A::KIND);
    // Encoding is deterministic: same value, same bytes.
    assert_eq!(encode(&back, &provenance()).unwrap(), bytes);
}

#[test]
fn every_artifact_kind_round_trips() {
    roundtrip(observations());
    roundtrip(truth());
    roundtrip(RaySpace {
        points: vec![PointRays {
            status: RayStatus::Ok,
            epipolar_score_px: Some(0.1),
            stationary: true,
            behind_camera: false,
            static_position: Some(P3::new(1.0, 2.0, 3.0)),
            estimates: vec![Sighting3 {
                frame: 0,
                p_in_w: P3::new(1.0, 2.0, 3.0),
            }],
        }],
        gamma_s_px: 1.0,
        noise_px: 0.5,
        refinement: None,
    });
    roundtrip(segmentation());
    roundtrip(rigid());
    roundtrip(Merged {
        segmentation: segmentation(),
        bodies: rigid(),
        log: vec![MergeTrial {
            round: 0,
            a: 0,
            b: 1,
            segments_a: vec![0],
            segments_b: vec![1, 2],
            nominated_by: "centroid".into(),
            cost_a: 1.0,
            cost_b: 2.0,
            cost_union: 9.0,
            threshold: 3.0,
            decision: MergeDecision::Rejected,
            basis: asfm_types::TrialBasis::Probe,
        }],
        reassigned: vec![Reassignment {
            round: 0,
            point: 3,
            from: 1,
            to: 0,
            rms_from_px: 4.5,
            rms_to_px: 0.6,
        }],
    });
    roundtrip(KinematicChain {
        components: 2,
        root: 0,
        parent: vec![None, Some(0)],
        edges: vec![ChainEdge {
            parent: 0,
            child: 1,
            weight: 0.5,
        }],
        isolated: vec![],
    });
    roundtrip(ArticulatedModel {
        parts: vec![
            ModelPart {
                component: 0,
                points: vec![0, 1],
                shape_in_part: vec![P3::origin(); 2],
                parent: None,
                joint: None,
            },
            ModelPart {
                component: 1,
                points: vec![2],
                shape_in_part: vec![P3::origin()],
                parent: Some(0),
                joint: Some(0),
            },
        ],
        joints: vec![ModelJoint {
            parent: 0,
            child: 1,
            kind: JointKind::Revolute,
            axis_in_parent: V3::z(),
            axis_in_child: V3::z(),
            location_in_parent: P3::origin(),
            location_in_child: P3::origin(),
            angles: vec![0.0, 0.2],
            observed: vec![true, true],
            range: 0.2,
            axis_std_rad: Some(0.01),
            location_std: None,
            pose_spread: None,
            range_std: None,
        }],
        root: 0,
        w_from_part: vec![vec![Iso3::identity(); 2]; 2],
        reprojection_rms_px: 0.4,
    });
    let mut metrics = BTreeMap::new();
    metrics.insert("a.b".to_string(), Some(0.5));
    metrics.insert("a.c".to_string(), None);
    roundtrip(Evaluation {
        metrics,
        notes: vec!["n".into()],
    });
    roundtrip(Factorization {
        segments: vec![SegmentFactorization {
            segment: 0,
            points: vec![0],
            motion: vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]],
            translation: vec![[0.0, 0.0]],
            shape: vec![P3::origin()],
            rms_px: 0.0,
            rank: 3,
        }],
        singular_values: vec![3.0, 2.0, 1.0],
        total_rank: 3,
    });
}

/// The header layout is a file format: pin its bytes so a change is deliberate.
#[test]
fn header_bytes_are_pinned() {
    let bytes = encode(&segmentation(), &provenance()).unwrap();
    let mut expected = Vec::new();
    expected.extend_from_slice(b"ASFM");
    expected.extend_from_slice(&6u16.to_le_bytes()); // format version
    expected.extend_from_slice(&4u16.to_le_bytes()); // kind: segmentation
    let header_len: u32 =
        4 + 2 + 2 + 4 + (2 + 5) + 4 + 32 + 2 + (2 + 12 + 32) + (2 + 12 + 32) + 8 + 32 + 8;
    expected.extend_from_slice(&header_len.to_le_bytes());
    expected.extend_from_slice(&5u16.to_le_bytes());
    expected.extend_from_slice(b"rigid");
    expected.extend_from_slice(&3u32.to_le_bytes());
    expected.extend_from_slice(&[7; 32]);
    expected.extend_from_slice(&2u16.to_le_bytes());
    expected.extend_from_slice(&12u16.to_le_bytes());
    expected.extend_from_slice(b"observations");
    expected.extend_from_slice(&[1; 32]);
    expected.extend_from_slice(&12u16.to_le_bytes());
    expected.extend_from_slice(b"segmentation");
    expected.extend_from_slice(&[2; 32]);
    let payload = &bytes[header_len as usize..];
    expected.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    expected.extend_from_slice(blake3::hash(payload).as_bytes());
    let check = blake3::hash(&expected);
    expected.extend_from_slice(&check.as_bytes()[..8]);
    assert_eq!(FORMAT_VERSION, 6);
    assert_eq!(&bytes[..header_len as usize], &expected[..]);
}

fn write_tmp(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn every_damage_is_named_and_none_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = encode(&segmentation(), &provenance()).unwrap();
    let header_len = asfm_io::parse_header(&good, Path::new("x"))
        .unwrap()
        .header_len as usize;

    let truncated = write_tmp(dir.path(), "truncated.asfm", &good[..good.len() - 3]);
    let e = read_artifact::<Segmentation>(&truncated).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Truncated {
                what: "payload",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("truncated.asfm"), "{e}");
    let e = read_artifact::<Segmentation>(&write_tmp(dir.path(), "short.asfm", &good[..20]))
        .unwrap_err();
    assert!(matches!(e, Error::Truncated { what: "header", .. }), "{e}");

    let mut flipped = good.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x01;
    let e = read_artifact::<Segmentation>(&write_tmp(dir.path(), "flipped.asfm", &flipped))
        .unwrap_err();
    assert!(matches!(e, Error::ChecksumMismatch { .. }), "{e}");

    let mut header_flip = good.clone();
    header_flip[header_len - 20] ^= 0x10;
    let e = read_artifact::<Segmentation>(&write_tmp(dir.path(), "hdr.asfm", &header_flip))
        .unwrap_err();
    assert!(matches!(e, Error::CorruptHeader { .. }), "{e}");

    let other = write_tmp(
        dir.path(),
        "rigid.asfm",
        &encode(&rigid(), &provenance()).unwrap(),
    );
    let e = read_artifact::<Segmentation>(&other).unwrap_err();
    assert!(
        matches!(
            e,
            Error::WrongKind {
                expected: ArtifactKind::Segmentation,
                found: ArtifactKind::Rigid,
                ..
            }
        ),
        "{e}"
    );

    let random: Vec<u8> = (0..500u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let e =
        read_artifact::<Segmentation>(&write_tmp(dir.path(), "random.bin", &random)).unwrap_err();
    assert!(matches!(e, Error::NotAsfm { .. }), "{e}");
    let e = read_artifact::<Segmentation>(&write_tmp(dir.path(), "empty.bin", &[])).unwrap_err();
    assert!(matches!(e, Error::NotAsfm { .. }), "{e}");

    let mut newer = good.clone();
    newer[4..6].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let e =
        read_artifact::<Segmentation>(&write_tmp(dir.path(), "newer.asfm", &newer)).unwrap_err();
    assert!(matches!(e, Error::NewerFormat { found: 7, .. }), "{e}");
    assert!(e.to_string().contains("newer"), "{e}");

    let mut older = good.clone();
    older[4..6].copy_from_slice(&0u16.to_le_bytes());
    let e =
        read_artifact::<Segmentation>(&write_tmp(dir.path(), "older.asfm", &older)).unwrap_err();
    assert!(matches!(e, Error::OlderFormat { .. }), "{e}");

    let e = read_artifact::<Segmentation>(&dir.path().join("missing.asfm")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");

    // A well-formed container whose value breaks its own invariants.
    let bad = Segmentation {
        labels: vec![Some(5)],
        segments: 2,
        main_body: None,
        method: "x".into(),
    };
    let e = decode::<Segmentation>(&encode(&bad, &provenance()).unwrap(), Path::new("bad.asfm"))
        .unwrap_err();
    assert!(
        matches!(e, Error::Invalid { .. }) && e.to_string().contains("labels[0]"),
        "{e}"
    );

    // inspect reports the same failures without knowing the kind in advance.
    assert!(matches!(
        inspect(&truncated, None),
        Err(Error::Truncated { .. })
    ));
    assert!(inspect(&other, None).is_ok());
    assert!(matches!(
        inspect(&other, Some(ArtifactKind::Model)),
        Err(Error::WrongKind { .. })
    ));
}

/// Every prefix and every single-byte corruption of a file is an error, never a panic.
#[test]
fn no_prefix_or_byte_flip_panics() {
    let good = encode(&rigid(), &provenance()).unwrap();
    for cut in 0..good.len() {
        assert!(
            decode::<RigidBodies>(&good[..cut], Path::new("cut")).is_err(),
            "prefix {cut} decoded"
        );
    }
    for i in 0..good.len() {
        let mut bad = good.clone();
        bad[i] ^= 0xA5;
        assert!(
            decode::<RigidBodies>(&bad, Path::new("flip")).is_err(),
            "flip at {i} decoded"
        );
    }
}

/// A writer killed mid-write leaves its temporary file behind but never a partial artifact:
/// the destination holds the old artifact or none.
#[test]
fn interrupted_write_leaves_old_artifact_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("segmentation.asfm");
    // No artifact yet: simulate a crash after a partial temporary write (the rename never ran).
    let bytes = encode(&segmentation(), &provenance()).unwrap();
    std::fs::write(
        dir.path().join(".segmentation.asfm.999.tmp"),
        &bytes[..bytes.len() / 2],
    )
    .unwrap();
    assert!(
        !path.exists(),
        "a crashed writer must not create the destination"
    );

    write_artifact(&path, &segmentation(), &provenance()).unwrap();
    let before = std::fs::read(&path).unwrap();
    // Crash again while replacing it.
    std::fs::write(dir.path().join(".segmentation.asfm.1000.tmp"), &bytes[..10]).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "the old artifact must survive"
    );
    let (_, back): (_, Segmentation) = read_artifact(&path).unwrap();
    assert_eq!(back, segmentation());

    // A real child process killed while writing a large artifact in a loop.
    let big = {
        let mut s = segmentation();
        s.labels = vec![Some(1); 2_000_000];
        s
    };
    let exe = std::env::current_exe().unwrap();
    if std::env::var("ASFM_IO_WRITER_CHILD").is_ok() {
        return;
    }
    let mut child = std::process::Command::new(exe)
        .args(["--exact", "writer_child_loop", "--nocapture"])
        .env("ASFM_IO_WRITER_CHILD", path.to_str().unwrap())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    child.kill().unwrap();
    child.wait().unwrap();
    match read_artifact::<Segmentation>(&path) {
        Ok((_, s)) => assert!(s == segmentation() || s == big, "a mixed artifact was read"),
        Err(e) => panic!("after a killed writer the artifact must be whole: {e}"),
    }
}

/// Run only as the child of `interrupted_write_leaves_old_artifact_or_none`.
#[test]
fn writer_child_loop() {
    let Ok(path) = std::env::var("ASFM_IO_WRITER_CHILD") else {
        return;
    };
    let mut s = segmentation();
    s.labels = vec![Some(1); 2_000_000];
    loop {
        write_artifact(Path::new(&path), &s, &provenance()).unwrap();
    }
}
