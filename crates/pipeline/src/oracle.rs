//! `--oracle STAGE`: a stage's output derived from the ground truth, so each later stage can be
//! measured alone (an ablation: "how good is rigid when segmentation is perfect?").

use crate::Error;
use crate::runner::Store;
use crate::stage::StageName;
use asfm_io::{Digest, Provenance};
use asfm_types::*;

/// The truth's answer for `stage`, written in place of the stage's output.
pub(crate) fn produce(
    stage: StageName,
    store: &mut Store,
    provenance: &Provenance,
) -> Result<Vec<(&'static str, Digest)>, Error> {
    store.load::<Observations>("observations")?;
    if !store.load_opt::<GroundTruth>("truth")? {
        return Err(Error::Usage(format!(
            "--oracle {stage} needs the truth, and this run folder has no truth.asfm"
        )));
    }
    let observations = store
        .peek::<Observations>("observations")
        .ok_or(Error::Internal("observations"))?;
    let truth = store
        .peek::<GroundTruth>("truth")
        .ok_or(Error::Internal("truth"))?;
    if truth.w_from_part.is_none() && stage != StageName::Segment {
        return Err(Error::Usage(format!(
            "--oracle {stage} needs a truth with 3D motion; this one has labels only"
        )));
    }
    let bad = |e: &dyn std::fmt::Display| Error::Stage {
        stage: format!("oracle {stage}"),
        reason: e.to_string(),
    };
    match stage {
        StageName::Rayspace => {
            let out = oracle_rayspace(truth, observations);
            Ok(vec![("rayspace", store.put("rayspace", out, provenance)?)])
        }
        StageName::Segment => {
            let out = asfm_metrics::oracle_segmentation(truth);
            Ok(vec![(
                "segmentation",
                store.put("segmentation", out, provenance)?,
            )])
        }
        StageName::Rigid => {
            let out = asfm_metrics::oracle_rigid(truth, observations).map_err(|e| bad(&e))?;
            Ok(vec![("rigid", store.put("rigid", out, provenance)?)])
        }
        StageName::Merge => {
            let out = asfm_metrics::oracle_merged(truth, observations).map_err(|e| bad(&e))?;
            Ok(vec![("merged", store.put("merged", out, provenance)?)])
        }
        StageName::Chain => {
            let out = asfm_metrics::oracle_chain(truth);
            Ok(vec![("chain", store.put("chain", out, provenance)?)])
        }
        StageName::Articulate => {
            let out = asfm_metrics::oracle_model(truth).map_err(|e| bad(&e))?;
            Ok(vec![("model", store.put("model", out, provenance)?)])
        }
        _ => Err(Error::Usage(format!("stage `{stage}` has no oracle"))),
    }
}

/// Ray-space estimates from the truth: every sighting's true position, stationary = on the
/// root part.
fn oracle_rayspace(truth: &GroundTruth, observations: &Observations) -> RaySpace {
    let tracks = &observations.tracks;
    let points = (0..tracks.points())
        .map(|p| {
            let track = tracks.track(p);
            let stationary = truth.point_part[p] == truth.root_part && track.len() >= 2;
            let estimates: Vec<Sighting3> = track
                .iter()
                .filter_map(|&(frame, _)| {
                    truth
                        .point_in_w(frame, p)
                        .map(|p_in_w| Sighting3 { frame, p_in_w })
                })
                .collect();
            PointRays {
                status: if track.len() >= 2 {
                    RayStatus::Ok
                } else {
                    RayStatus::TooFewSightings
                },
                epipolar_score_px: None,
                stationary,
                behind_camera: false,
                static_position: if stationary {
                    estimates.first().map(|e| e.p_in_w)
                } else {
                    None
                },
                estimates,
            }
        })
        .collect();
    RaySpace {
        points,
        gamma_s_px: 0.0,
        noise_px: 0.5,
        refinement: None,
    }
}
