//! The MAT v5 reader and the Hopkins-style import on the fixtures written by
//! fixtures/make_mat_fixtures.py (scipy.io.savemat), compared with the CSV files the same
//! script wrote from the same arrays.

use asfm_io::mat::{MatClass, parse_mat};
use asfm_io::{ImportError, MatError, import_csv, import_mat, read_mat};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(name)
}

#[test]
fn hopkins_fixtures_hold_what_the_script_wrote() {
    let (expected, expected_truth) = import_csv(
        &fixture("hopkins_two_body_tracks.csv"),
        None,
        Some(&fixture("hopkins_two_body_labels.csv")),
    )
    .unwrap();
    let expected_truth = expected_truth.unwrap();
    for (file, labels_class) in [
        ("hopkins_two_body.mat", MatClass::UInt8),
        ("hopkins_two_body_compressed.mat", MatClass::UInt16),
    ] {
        let m = read_mat(&fixture(file)).unwrap();
        let s = m.get("s").unwrap();
        assert_eq!(s.class, labels_class, "{file}");
        let y = m.get("y").unwrap();
        assert_eq!(y.class, MatClass::Double);
        assert_eq!(
            y.dims,
            vec![3, expected.points(), expected.frames()],
            "{file}"
        );

        let imported = import_mat(&fixture(file)).unwrap();
        assert_eq!(imported.points_variable, "y");
        assert!(imported.observations.cameras.is_none());
        // Bit-equal to the values the script wrote in shortest round-trip form.
        assert_eq!(imported.observations.tracks, expected.tracks, "{file}");
        assert_eq!(imported.observations.point_ids, expected.point_ids);
        assert_eq!(imported.observations.times_s, expected.times_s);
        let truth = imported.truth.unwrap();
        assert_eq!(truth.point_part, expected_truth.point_part, "{file}");
        assert_eq!(truth.parts.len(), 2);
    }

    // The uncompressed file also holds K, width, height and x = K⁻¹ y.
    let m = read_mat(&fixture("hopkins_two_body.mat")).unwrap();
    let k = m.get("K").unwrap();
    assert_eq!(k.dims, vec![3, 3]);
    let (x, y) = (m.get("x").unwrap(), m.get("y").unwrap());
    let (fx, cx) = (k.at(&[0, 0]).unwrap(), k.at(&[0, 2]).unwrap());
    for p in 0..y.dims[1] {
        for f in 0..y.dims[2] {
            let back = x.at(&[0, p, f]).unwrap() * fx + cx;
            assert!((back - y.at(&[0, p, f]).unwrap()).abs() < 1e-9);
        }
    }
    assert_eq!(m.get("width").unwrap().values, vec![640.0]);
    let notes = import_mat(&fixture("hopkins_two_body.mat")).unwrap().notes;
    assert!(notes.iter().any(|n| n.contains("`K`")), "{notes:?}");
}

#[test]
fn single_precision_x_is_read_when_there_is_no_y() {
    let (expected, _) = import_csv(&fixture("hopkins_x_single_tracks.csv"), None, None).unwrap();
    let m = read_mat(&fixture("hopkins_x_single.mat")).unwrap();
    assert_eq!(m.get("x").unwrap().class, MatClass::Single);
    assert_eq!(m.get("s").unwrap().dims, vec![1, expected.points()]);
    let imported = import_mat(&fixture("hopkins_x_single.mat")).unwrap();
    assert_eq!(imported.points_variable, "x");
    assert_eq!(imported.observations.tracks, expected.tracks);
}

#[test]
fn a_truncated_mat_file_is_a_clear_error() {
    for file in ["hopkins_two_body.mat", "hopkins_two_body_compressed.mat"] {
        let bytes = std::fs::read(fixture(file)).unwrap();
        // Every cut gives an error (never a panic), naming the file.
        for cut in (0..bytes.len()).step_by(61).skip(1) {
            if cut == 128 {
                continue; // a bare header is a valid, empty file
            }
            let e = parse_mat(&bytes[..cut], Path::new(file)).unwrap_err();
            assert!(e.to_string().starts_with(file), "{e}");
        }
        // A cut inside the first variable's data names it and the byte offset.
        let e = parse_mat(&bytes[..128 + 400], Path::new(file)).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("variable `y`") && msg.contains("truncated") && msg.contains("byte 128"),
            "{msg}"
        );
        assert!(
            matches!(e, MatError::Truncated { offset: 128, .. }),
            "{e:?}"
        );
    }
    // Through the importer, from a file on disk.
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("hopkins_two_body.mat")).unwrap();
    let cut = dir.path().join("cut.mat");
    std::fs::write(&cut, &bytes[..bytes.len() - 20]).unwrap();
    let e = import_mat(&cut).unwrap_err();
    assert!(
        matches!(e, ImportError::Mat(MatError::Truncated { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("cut.mat"), "{e}");
}

#[test]
fn a_file_without_points_or_with_bad_labels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("hopkins_two_body.mat")).unwrap();
    let not_mat = dir.path().join("text.mat");
    std::fs::write(&not_mat, vec![b'a'; 200]).unwrap();
    let e = import_mat(&not_mat).unwrap_err().to_string();
    assert!(
        e.contains("text.mat") && e.contains("not a MAT v5 file"),
        "{e}"
    );
    // Only the header: no `y` or `x`.
    let empty = dir.path().join("empty.mat");
    std::fs::write(&empty, &bytes[..128]).unwrap();
    let e = import_mat(&empty).unwrap_err().to_string();
    assert!(e.contains("empty.mat") && e.contains("`y`"), "{e}");
}

#[test]
fn the_example_fixtures_import() {
    let (obs, truth) = import_csv(
        &fixture("tracks.csv"),
        Some(&fixture("cameras.csv")),
        Some(&fixture("labels.csv")),
    )
    .unwrap();
    asfm_types::Artifact::validate(&obs).unwrap();
    assert_eq!((obs.frames(), obs.points()), (6, 16));
    assert!(obs.has_cameras());
    // Points declared by a `0,<id>,,` row are kept without a sighting.
    assert!((0..obs.points()).any(|p| obs.tracks.track_len(p) == 0));
    assert_eq!(truth.unwrap().point_part.len(), 16);

    // The measurement matrix, in CSV and .npy, holds the Hopkins scene's pixels.
    let csv = asfm_io::read_matrix(&fixture("measurement_two_body.csv")).unwrap();
    let npy = asfm_io::read_matrix(&fixture("measurement_two_body.npy")).unwrap();
    let (tracks, _) = import_csv(&fixture("hopkins_two_body_tracks.csv"), None, None).unwrap();
    assert_eq!((csv.rows, csv.cols), (2 * tracks.frames(), tracks.points()));
    assert_eq!((npy.rows, npy.cols), (csv.rows, csv.cols));
    let mut missing = 0;
    for (i, (a, b)) in csv.values.iter().zip(&npy.values).enumerate() {
        let (row, p) = (i / csv.cols, i % csv.cols);
        if a.is_nan() {
            assert!(b.is_nan());
            missing += 1;
            continue;
        }
        assert_eq!(a, b);
        assert_eq!(*a, tracks.tracks.get(row / 2, p).unwrap()[row % 2]);
    }
    assert!(missing > 0 && missing < csv.values.len() / 4);
}
