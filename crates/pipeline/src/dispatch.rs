//! Calls each stage crate's `run` with the artifacts of the store.

use crate::Error;
use crate::config::Config;
use crate::runner::Store;
use crate::stage::StageName;
use asfm_io::{Digest, Provenance};
use asfm_types::*;
use std::collections::BTreeMap;

fn stage_err(stage: StageName, e: impl std::fmt::Display) -> Error {
    Error::Stage {
        stage: stage.as_str().to_string(),
        reason: e.to_string(),
    }
}

macro_rules! need {
    ($store:expr, $ty:ty, $name:literal) => {
        $store
            .peek::<$ty>($name)
            .ok_or(Error::Internal(concat!($name, " was not loaded")))?
    };
}

/// The observations the stages after screen read: the given ones without the sightings the
/// screen rejected, and with rayspace's refined cameras when it refined them.
fn stage_observations(store: &mut Store) -> Result<Observations, Error> {
    store.load::<Observations>("observations")?;
    store.load::<TrackScreen>("screen")?;
    store.load_opt::<RaySpace>("rayspace")?;
    let obs = need!(store, Observations, "observations");
    let mut out = need!(store, TrackScreen, "screen").apply(obs);
    if let Some(r) = used_refinement(store, &out) {
        out.cameras = Some(r.cameras.clone());
    }
    Ok(out)
}

/// Rayspace's camera refinement when the stages after it use it for `obs` (observations with
/// cameras, one refined camera per frame).
fn used_refinement<'a>(store: &'a Store, obs: &Observations) -> Option<&'a CameraRefinement> {
    store
        .peek::<RaySpace>("rayspace")
        .and_then(|r| r.refinement.as_ref())
        .filter(|r| obs.has_cameras() && r.cameras.len() == obs.frames())
}

/// Runs `stage` and writes its outputs; returns (artifact name, payload digest) per output.
pub(crate) fn produce(
    stage: StageName,
    config: &Config,
    store: &mut Store,
    provenance: &Provenance,
    progress: &dyn Progress,
    timings_s: &BTreeMap<String, f64>,
) -> Result<Vec<(&'static str, Digest)>, Error> {
    let err = |e: &dyn std::fmt::Display| stage_err(stage, e);
    match stage {
        StageName::Sim => {
            let out = asfm_sim::run(&asfm_sim::Input::default(), &config.sim, progress)
                .map_err(|e| err(&e))?;
            let a = store.put("observations", out.observations, provenance)?;
            let b = store.put("truth", out.truth, provenance)?;
            Ok(vec![("observations", a), ("truth", b)])
        }
        StageName::Import => Err(Error::Usage(
            "import runs through `asfm import`, not inside a run".into(),
        )),
        StageName::Screen => {
            store.load::<Observations>("observations")?;
            let observations = need!(store, Observations, "observations");
            let out = asfm_screen::run(
                &asfm_screen::Input { observations },
                &config.screen,
                progress,
            )
            .map_err(|e| err(&e))?;
            Ok(vec![("screen", store.put("screen", out, provenance)?)])
        }
        StageName::Rayspace => {
            let observations = &stage_observations(store)?;
            let noise_px = Some(need!(store, TrackScreen, "screen").noise.sigma_px);
            let out = asfm_rayspace::run(
                &asfm_rayspace::Input {
                    observations,
                    noise_px,
                },
                &config.rayspace,
                progress,
            )
            .map_err(|e| err(&e))?;
            Ok(vec![("rayspace", store.put("rayspace", out, provenance)?)])
        }
        StageName::Segment => {
            store.load::<Observations>("observations")?;
            let has_rays = store.get::<Observations>("observations")?.has_cameras()
                && store.load_opt::<RaySpace>("rayspace")?;
            let observations = &stage_observations(store)?;
            let rayspace = if has_rays {
                store.peek::<RaySpace>("rayspace")
            } else {
                None
            };
            let out = asfm_segment::run(
                &asfm_segment::Input {
                    observations,
                    rayspace,
                },
                &config.segment,
                progress,
            )
            .map_err(|e| err(&e))?;
            Ok(vec![(
                "segmentation",
                store.put("segmentation", out, provenance)?,
            )])
        }
        StageName::Rigid => {
            store.load::<Observations>("observations")?;
            store.load::<RaySpace>("rayspace")?;
            store.load::<Segmentation>("segmentation")?;
            let observations = &stage_observations(store)?;
            let input = asfm_rigid::Input {
                observations,
                rayspace: need!(store, RaySpace, "rayspace"),
                segmentation: need!(store, Segmentation, "segmentation"),
            };
            let out = asfm_rigid::run(&input, &config.rigid, progress).map_err(|e| err(&e))?;
            Ok(vec![("rigid", store.put("rigid", out, provenance)?)])
        }
        StageName::Merge => {
            store.load::<Observations>("observations")?;
            store.load::<RaySpace>("rayspace")?;
            store.load::<Segmentation>("segmentation")?;
            store.load::<RigidBodies>("rigid")?;
            let observations = &stage_observations(store)?;
            let input = asfm_merge::Input {
                observations,
                rayspace: need!(store, RaySpace, "rayspace"),
                segmentation: need!(store, Segmentation, "segmentation"),
                rigid: need!(store, RigidBodies, "rigid"),
            };
            let out = asfm_merge::run(&input, &config.merge, progress).map_err(|e| err(&e))?;
            Ok(vec![("merged", store.put("merged", out, provenance)?)])
        }
        StageName::Chain => {
            store.load::<Observations>("observations")?;
            store.load::<Merged>("merged")?;
            store.load_opt::<RaySpace>("rayspace")?;
            let observations = &stage_observations(store)?;
            let input = asfm_chain::Input {
                observations,
                merged: need!(store, Merged, "merged"),
            };
            let out = asfm_chain::run(&input, &config.chain, progress).map_err(|e| err(&e))?;
            Ok(vec![("chain", store.put("chain", out, provenance)?)])
        }
        StageName::Articulate => {
            store.load::<Observations>("observations")?;
            store.load::<Merged>("merged")?;
            store.load::<KinematicChain>("chain")?;
            store.load_opt::<RaySpace>("rayspace")?;
            let observations = &stage_observations(store)?;
            // The refined cameras' joint posterior draws, with the cameras they belong to.
            let pose_draws = used_refinement(store, observations)
                .map_or(&[][..], |r| r.posterior_draws.as_slice());
            let input = asfm_articulate::Input {
                observations,
                merged: need!(store, Merged, "merged"),
                chain: need!(store, KinematicChain, "chain"),
                pose_draws,
            };
            let out =
                asfm_articulate::run(&input, &config.articulate, progress).map_err(|e| err(&e))?;
            Ok(vec![("model", store.put("model", out, provenance)?)])
        }
        StageName::Factor => {
            store.load::<Observations>("observations")?;
            store.load::<Segmentation>("segmentation")?;
            let observations = &stage_observations(store)?;
            let input = asfm_factor::stage::Input {
                observations,
                segmentation: need!(store, Segmentation, "segmentation"),
            };
            let out =
                asfm_factor::stage::run(&input, &config.factor, progress).map_err(|e| err(&e))?;
            Ok(vec![("factor", store.put("factor", out, provenance)?)])
        }
        StageName::Evaluate => {
            store.load::<Observations>("observations")?;
            store.load_opt::<GroundTruth>("truth")?;
            store.load_opt::<RaySpace>("rayspace")?;
            store.load_opt::<Segmentation>("segmentation")?;
            store.load_opt::<RigidBodies>("rigid")?;
            store.load_opt::<Merged>("merged")?;
            store.load_opt::<KinematicChain>("chain")?;
            store.load_opt::<ArticulatedModel>("model")?;
            store.load_opt::<Factorization>("factor")?;
            store.load_opt::<TrackScreen>("screen")?;
            let input = asfm_metrics::Input {
                observations: need!(store, Observations, "observations"),
                truth: store.peek("truth"),
                screen: store.peek("screen"),
                rayspace: store.peek("rayspace"),
                segmentation: store.peek("segmentation"),
                rigid: store.peek("rigid"),
                merged: store.peek("merged"),
                chain: store.peek("chain"),
                model: store.peek("model"),
                factor: store.peek("factor"),
                timings_s,
            };
            let out = asfm_metrics::run(&input, &config.evaluate, progress).map_err(|e| err(&e))?;
            Ok(vec![(
                "evaluation",
                store.put("evaluation", out, provenance)?,
            )])
        }
    }
}
