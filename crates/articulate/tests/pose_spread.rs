//! The camera poses' share of the joint uncertainty (stage version 4): re-fits with the
//! cameras drawn from their pose covariances.
mod common;

use asfm_articulate::{Input, Params, run};
use asfm_types::{NoProgress, PosePrior};

#[test]
fn uncertain_poses_widen_the_joint_uncertainty_and_exact_ones_do_not() {
    let (mut obs, truth) = common::scene(&asfm_sim::Params {
        frames: 20,
        points: 600,
        ..asfm_sim::Params::default()
    });
    let (merged, chain) = common::oracle(&obs, &truth, 1);
    let fit = |obs: &asfm_types::Observations| {
        let input = Input {
            observations: obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        };
        run(&input, &Params::default(), &NoProgress).unwrap()
    };
    // The sim states its exact poses as exact: no pose spread, the LM standard deviations.
    let exact = fit(&obs);
    assert!(exact.joints.iter().all(|j| j.pose_spread.is_none()));
    // The same cameras stated uncertain to 0.05° and 0.05 units.
    for c in obs.cameras.as_mut().unwrap() {
        c.pose_prior = Some(PosePrior::isotropic(0.05, 0.05));
    }
    let uncertain = fit(&obs);
    assert_eq!(uncertain.joints.len(), exact.joints.len());
    for (u, e) in uncertain.joints.iter().zip(&exact.joints) {
        // The reported fit itself does not change; only its uncertainty does.
        assert_eq!(u.axis_in_parent, e.axis_in_parent);
        let s = u.pose_spread.expect("a spread for every joint");
        assert!(s.samples >= 2);
        assert!(
            s.axis_rad > 0.0 && s.location > 0.0 && s.range > 0.0,
            "{s:?}"
        );
        let (ua, ea) = (u.axis_std_rad.unwrap(), e.axis_std_rad.unwrap());
        assert!(
            (ua - ea.hypot(s.axis_rad)).abs() < 1e-12 * ua,
            "{ua} vs {ea} ⊕ {}",
            s.axis_rad
        );
        assert!(u.location_std.unwrap() > e.location_std.unwrap());
        // The range's σ: the LM's (from the two frames that set the range) ⊕ the spread's.
        let (ur, er) = (u.range_std.unwrap(), e.range_std.expect("an LM range σ"));
        assert!(er > 0.0);
        assert!(
            (ur - er.hypot(s.range)).abs() < 1e-12 * ur,
            "{ur} vs {er} ⊕ {}",
            s.range
        );
    }
    // Poses known 10 times worse spread the joints more.
    for c in obs.cameras.as_mut().unwrap() {
        c.pose_prior = Some(PosePrior::isotropic(0.5, 0.5));
    }
    let worse = fit(&obs);
    let mean = |m: &asfm_types::ArticulatedModel| {
        m.joints
            .iter()
            .map(|j| j.pose_spread.unwrap().axis_rad)
            .sum::<f64>()
            / m.joints.len() as f64
    };
    assert!(
        mean(&worse) > 3.0 * mean(&uncertain),
        "{} vs {}",
        mean(&worse),
        mean(&uncertain)
    );
}

#[test]
fn joint_pose_draws_replace_the_per_frame_draws() {
    let (obs, truth) = common::scene(&asfm_sim::Params {
        frames: 20,
        points: 600,
        ..asfm_sim::Params::default()
    });
    let (merged, chain) = common::oracle(&obs, &truth, 1);
    let frames = obs.frames();
    let fit = |draws: &[Vec<[f64; 6]>]| {
        let input = Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: draws,
        };
        run(&input, &Params::default(), &NoProgress)
    };
    // Draws that move no camera re-fit the reported model exactly: no spread, though the
    // cameras state exact poses (the draws are what counts).
    let still = fit(&vec![vec![[0.0; 6]; frames]; 3]).unwrap();
    for j in &still.joints {
        let s = j.pose_spread.expect("a spread from the draws");
        assert_eq!(s.samples, 3);
        assert!(s.axis_rad < 1e-9 && s.range < 1e-9, "{s:?}");
    }
    // One common turn of every camera by 0.05° about an axis along no joint's (a gauge
    // motion) moves every part in w with it, so the spread in w (evaluate's frame) shows it,
    // though no joint moves relative to its parent.
    let turn = 0.05f64.to_radians();
    let k = turn / 14f64.sqrt();
    let common = vec![vec![[k, 2.0 * k, 3.0 * k, 0.0, 0.0, 0.0]; frames]; 2];
    let turned = fit(&common).unwrap();
    for j in &turned.joints {
        let s = j.pose_spread.unwrap();
        assert!(s.axis_rad > 0.1 * turn, "{s:?}");
    }
    // A draw of the wrong length is a clear error.
    let short = vec![vec![[0.0; 6]; frames - 1]];
    assert!(fit(&short).unwrap_err().to_string().contains("pose_draws"));
}
