//! Per-part view of the hierarchical factorization of the simulated hand (no refinement):
//! each part's reprojection RMS, linked-ends gap and worst rotation error against the truth,
//! and with self-occlusion how many points each part shows per frame:
//! `cargo run -p asfm-factor --example hand_parts -- [seed] [occlusion 0/1] [noise_px]
//! [points_per_part]`.
use asfm_factor::hierarchy::hierarchical_factorization;
use asfm_factor::{HierarchyParams, MetricFrom, Refine, RefineParams};
use asfm_sim::hand::{HandParams, simulate};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let occlusion = arg(2, 0.0) > 0.0;
    let sim = simulate(&HandParams {
        seed: arg(1, 0.0) as u64,
        self_occlusion: occlusion,
        noise_px: arg(3, 0.5),
        points_per_part: arg(4, 12.0) as usize,
        ..HandParams::default()
    })
    .expect("hand parameters");
    let t = &sim.truth;
    let tracks = &sim.observations.tracks;
    let parts = asfm_factor::hand::articulated_parts(t);
    if occlusion {
        for p in &parts {
            let per_frame: Vec<usize> = (0..tracks.frames())
                .map(|f| {
                    p.columns
                        .iter()
                        .filter(|&&c| tracks.is_visible(f, c))
                        .count()
                })
                .collect();
            let lens: Vec<usize> = p.columns.iter().map(|&c| tracks.track_len(c)).collect();
            println!("{:18} shown per frame {per_frame:?}", p.name);
            println!("{:18} track lengths   {lens:?}", "");
        }
    }
    for metric in [MetricFrom::Orthonormality, MetricFrom::Model] {
        let hp = HierarchyParams {
            metric,
            refine: RefineParams {
                mode: Refine::Off,
                ..RefineParams::default()
            },
            ..HierarchyParams::default()
        };
        match hierarchical_factorization(tracks, &parts, &hp) {
            Ok(motions) => {
                for (k, m) in motions.iter().enumerate() {
                    let err = (0..tracks.frames())
                        .map(|f| {
                            let rt = t.cam_from_part_rot[f][k].to_rotation_matrix().into_inner();
                            let d = rt.transpose() * m.cam_from_part[f];
                            ((d.trace() - 1.0) / 2.0)
                                .clamp(-1.0, 1.0)
                                .acos()
                                .to_degrees()
                        })
                        .fold(0.0, f64::max);
                    println!(
                        "{metric:?} {:18} rms {:8.4} px, link gap {:8.4} px, mirrored {}, \
                         worst rotation error {err:7.3}°",
                        parts[k].name, m.factorization_rms_px, m.link_gap_px, m.reflected
                    );
                }
            }
            Err(e) => println!("{metric:?}: {e}"),
        }
    }
}
