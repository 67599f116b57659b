//! The screened tracks: the measured noise level and the sightings a stage rejected.
//!
//! Real trackers give tracks of unknown noise with gross errors in them. The screen stage
//! measures the noise σ once ([`NoiseEstimate`]) and flags the sightings that are off their
//! own track ([`RejectedSighting`]); every later stage reads the observations with those
//! sightings removed ([`TrackScreen::apply`]) and derives its levels from the one σ, so no
//! stage keeps its own copy of "0.5 px" and none re-admits what the screen rejected.

use crate::{Artifact, ArtifactKind, FrameIdx, Observations, PointIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// How the noise level was obtained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NoiseMethod {
    /// Given by the user (a number for `screen.noise_px`); nothing was measured.
    Given,
    /// Measured from the tracks alone: the leave-one-out residuals of every sighting from a
    /// local polynomial of degree `degree` through up to `window` accepted sightings on each
    /// side, each divided by its prediction's standard deviation, over the accepted
    /// sightings (the χ² truncation at the rejection level corrected).
    TrackSmoothness {
        /// The polynomial degree.
        degree: usize,
        /// The sightings on each side.
        window: usize,
    },
    /// Derived from the truth (`--oracle screen`): the simulation's own σ.
    Oracle,
}

/// The pixel noise σ (per image coordinate) of the tracks, as measured or given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseEstimate {
    /// σ, pixels per coordinate, > 0.
    pub sigma_px: f64,
    /// How it was obtained.
    pub method: NoiseMethod,
    /// How many sightings the estimate rests on (0 when given).
    pub samples: usize,
}

/// Why a stage rejected a sighting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectReason {
    /// The sighting is off the smooth path its own track's other sightings describe: its
    /// leave-one-out residual fails the χ²(2) test at the screen's significance level.
    OffTrack,
}

impl RejectReason {
    /// A short name for tables and `asfm inspect`.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::OffTrack => "off-track",
        }
    }
}

/// One rejected sighting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RejectedSighting {
    /// The frame.
    pub frame: FrameIdx,
    /// The point (track column).
    pub point: PointIdx,
    /// The stage that rejected it (`screen`).
    pub stage: String,
    /// Why.
    pub reason: RejectReason,
    /// The test statistic (for `OffTrack`: the squared normalized residual, χ²(2) under the
    /// noise model).
    pub statistic: f64,
}

/// The screen stage's artifact: the noise level every later stage uses and the sightings
/// they never see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackScreen {
    /// The noise level.
    pub noise: NoiseEstimate,
    /// The rejected sightings, sorted by (point, frame).
    pub rejected: Vec<RejectedSighting>,
    /// The significance level of the per-sighting test (the share of good sightings it
    /// rejects), in (0, 1).
    pub alpha: f64,
    /// Sightings the test could not judge (too few neighbours on their track); kept.
    pub untested: usize,
    /// Sightings judged.
    pub tested: usize,
}

impl TrackScreen {
    /// The observations with every rejected sighting removed (the point columns stay, so
    /// the truth's indices still apply).
    pub fn apply(&self, observations: &Observations) -> Observations {
        let mut out = observations.clone();
        for r in &self.rejected {
            if r.frame < out.frames() && r.point < out.points() {
                out.tracks.clear(r.frame, r.point);
            }
        }
        out
    }
}

impl Artifact for TrackScreen {
    const KIND: ArtifactKind = ArtifactKind::Screen;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        ensure(
            self.noise.sigma_px.is_finite() && self.noise.sigma_px > 0.0,
            k,
            || "noise.sigma_px".into(),
            || format!("must be finite and > 0, is {}", self.noise.sigma_px),
        )?;
        ensure(
            self.alpha > 0.0 && self.alpha < 1.0,
            k,
            || "alpha".into(),
            || format!("must be in (0, 1), is {}", self.alpha),
        )?;
        for (i, w) in self.rejected.windows(2).enumerate() {
            ensure(
                (w[0].point, w[0].frame) < (w[1].point, w[1].frame),
                k,
                || format!("rejected[{}]", i + 1),
                || "must be sorted by (point, frame) without repeats".into(),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let method = match &self.noise.method {
            NoiseMethod::Given => "given".to_string(),
            NoiseMethod::TrackSmoothness { degree, window } => format!(
                "measured from {} sightings (local degree-{degree} fits, {window} each side)",
                self.noise.samples
            ),
            NoiseMethod::Oracle => "from the truth (oracle)".to_string(),
        };
        let mut lines = vec![
            format!("noise σ: {:.3} px, {method}", self.noise.sigma_px),
            format!(
                "rejected: {} of {} tested sightings at α = {} ({} untested, kept)",
                self.rejected.len(),
                self.tested,
                self.alpha,
                self.untested
            ),
        ];
        for r in self.rejected.iter().take(5) {
            lines.push(format!(
                "  point {} frame {}: {} by {} (statistic {:.1})",
                r.point,
                r.frame,
                r.reason.name(),
                r.stage,
                r.statistic
            ));
        }
        if self.rejected.len() > 5 {
            lines.push(format!("  … {} more", self.rejected.len() - 5));
        }
        lines
    }
}

/// A pixel level a stage either measures (`"auto"`) or is given (a number), as it appears in
/// the configuration: `noise_px = "auto"` or `noise_px = 0.5`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PxLevel {
    /// Derived from the data (the screen's measured σ).
    #[default]
    Auto,
    /// Given, pixels.
    Px(f64),
}

impl PxLevel {
    /// The given value, or `auto` when there is none.
    pub fn or(self, auto: f64) -> f64 {
        match self {
            PxLevel::Auto => auto,
            PxLevel::Px(v) => v,
        }
    }

    /// Whether a given value is finite and > 0 (auto always is); the error text when not.
    pub fn problem(self) -> Option<String> {
        match self {
            PxLevel::Px(v) if !(v.is_finite() && v > 0.0) => {
                Some(format!("must be \"auto\" or a finite number > 0, is {v}"))
            }
            _ => None,
        }
    }
}

impl std::fmt::Display for PxLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PxLevel::Auto => f.write_str("auto"),
            PxLevel::Px(v) => write!(f, "{v}"),
        }
    }
}

impl Serialize for PxLevel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            PxLevel::Auto => s.serialize_str("auto"),
            PxLevel::Px(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for PxLevel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = PxLevel;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("\"auto\" or a number of pixels")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<PxLevel, E> {
                if v == "auto" {
                    Ok(PxLevel::Auto)
                } else if let Ok(x) = v.parse::<f64>() {
                    Ok(PxLevel::Px(x))
                } else {
                    Err(E::custom(format!(
                        "expected \"auto\" or a number of pixels, found \"{v}\""
                    )))
                }
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<PxLevel, E> {
                Ok(PxLevel::Px(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<PxLevel, E> {
                Ok(PxLevel::Px(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<PxLevel, E> {
                Ok(PxLevel::Px(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}
