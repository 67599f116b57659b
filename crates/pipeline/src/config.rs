//! The run configuration: every stage's `Params` under its stage name, as TOML.

use crate::Error;
use serde::{Deserialize, Serialize};

/// The full configuration of a run (`config.toml` in the run folder). Every table is one
/// stage's `Params`; missing keys take the stage's defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Stage 0: the simulated scene.
    pub sim: asfm_sim::Params,
    /// Track screening: the noise level and the gross outliers.
    pub screen: asfm_screen::Params,
    /// Ray-space triangulation.
    pub rayspace: asfm_rayspace::Params,
    /// Segmentation.
    pub segment: asfm_segment::Params,
    /// Rigid-body optimization.
    pub rigid: asfm_rigid::Params,
    /// Merging.
    pub merge: asfm_merge::Params,
    /// Kinematic chain.
    pub chain: asfm_chain::Params,
    /// Joints.
    pub articulate: asfm_articulate::Params,
    /// Affine factorization.
    pub factor: asfm_factor::stage::Params,
    /// Metrics.
    pub evaluate: asfm_metrics::Params,
}

/// Where each table's parameters are documented (printed into the commented TOML).
const TABLE_DOCS: [(&str, &str); 10] = [
    (
        "sim",
        "Stage 0: nominal satellite, route, Sun, visibility and camera. Docs: asfm_sim::Params.",
    ),
    (
        "screen",
        "The tracks' noise σ (\"auto\": measured) and their gross outliers. Docs: asfm_screen::Params.",
    ),
    (
        "rayspace",
        "Epipolar scores, stationary points, ray-space depths (seed 001 eqs. 1-4). Docs: asfm_rayspace::Params.",
    ),
    (
        "segment",
        "Spectral segmentation (affinity, k, k-means restarts). Docs: asfm_segment::Params.",
    ),
    (
        "rigid",
        "Per-segment rigid-body optimization (seed 001 eqs. 5-10). Docs: asfm_rigid::Params.",
    ),
    (
        "merge",
        "Merging of over-segmented parts (γc and trials). Docs: asfm_merge::Params.",
    ),
    (
        "chain",
        "Minimum spanning tree kinematic chain. Docs: asfm_chain::Params.",
    ),
    (
        "articulate",
        "Revolute joints and Incremental Joint Addition. Docs: asfm_articulate::Params.",
    ),
    (
        "factor",
        "Affine factorization for tracks without cameras. Docs: asfm_factor::Params.",
    ),
    (
        "evaluate",
        "Metrics and workspace grid. Docs: asfm_metrics::Params.",
    ),
];

impl Config {
    /// Parses a TOML text, then applies `--set stage.key=value` overrides. Keys the text does
    /// not give take the defaults, with one route-dependent default: `segment.k` is 10 for the
    /// fly-by and 22 for the NMC (seed 001) unless set, and `auto` when the sim hides the
    /// cameras (`sim.camera = "unknown"`: no merge stage follows the segmentation).
    pub fn resolve(text: Option<&str>, source: &str, sets: &[String]) -> Result<Config, Error> {
        let mut value: toml::Table = match text {
            Some(t) => toml::from_str(t).map_err(|e| Error::Config {
                source_name: source.to_string(),
                reason: e.to_string(),
            })?,
            None => toml::Table::new(),
        };
        let defaults = toml::Table::try_from(Config::default()).map_err(|e| Error::Config {
            source_name: "defaults".into(),
            reason: e.to_string(),
        })?;
        for set in sets {
            apply_set(&mut value, &defaults, set)?;
        }
        apply_route_defaults(&mut value);
        let text = toml::to_string(&value).map_err(|e| Error::Config {
            source_name: source.to_string(),
            reason: e.to_string(),
        })?;
        let config: Config = toml::from_str(&text).map_err(|e| Error::Config {
            source_name: source.to_string(),
            reason: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every stage's params; the error names the stage and field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |stage: &str, e: &dyn std::fmt::Display| Error::Params {
            stage: stage.to_string(),
            reason: e.to_string(),
        };
        self.sim.validate().map_err(|e| bad("sim", &e))?;
        self.rayspace.validate().map_err(|e| bad("rayspace", &e))?;
        self.segment.validate().map_err(|e| bad("segment", &e))?;
        self.rigid.validate().map_err(|e| bad("rigid", &e))?;
        self.merge.validate().map_err(|e| bad("merge", &e))?;
        self.chain.validate().map_err(|e| bad("chain", &e))?;
        self.articulate
            .validate()
            .map_err(|e| bad("articulate", &e))?;
        self.factor.validate().map_err(|e| bad("factor", &e))?;
        self.evaluate.validate().map_err(|e| bad("evaluate", &e))?;
        Ok(())
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self)
            .unwrap_or_else(|e| format!("# could not serialize the configuration: {e}\n"))
    }

    /// The configuration as TOML with a comment above every stage table.
    pub fn to_commented_toml(&self) -> String {
        let mut out = String::from(
            "# asfm run configuration. Every table is one stage's parameters; a missing key takes\n\
             # its default. Override any key on the command line with --set stage.key=value.\n\
             # Units: lengths in model units, angles in degrees where the name ends in _deg,\n\
             # pixels where it ends in _px, seconds where it ends in _s.\n\n",
        );
        let Ok(table) = toml::Table::try_from(self) else {
            return self.to_toml();
        };
        for (name, doc) in TABLE_DOCS {
            let Some(sub) = table.get(name) else { continue };
            let mut one = toml::Table::new();
            one.insert(name.to_string(), sub.clone());
            out.push_str(&format!("# [{name}] {doc}\n"));
            out.push_str(&toml::to_string(&one).unwrap_or_default());
            out.push('\n');
        }
        out
    }
}

/// `segment.k` follows the route unless the user gave it.
fn apply_route_defaults(value: &mut toml::Table) {
    let flyby = value
        .get("sim")
        .and_then(|s| s.get("route"))
        .and_then(|r| r.as_str())
        == Some("flyby");
    let cameraless = value
        .get("sim")
        .and_then(|s| s.get("camera"))
        .and_then(|r| r.as_str())
        == Some("unknown");
    let segment = value
        .entry("segment")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let Some(t) = segment.as_table_mut() {
        // Without cameras no merge stage follows: the count is estimated, not over-segmented.
        t.entry("k").or_insert(if cameraless {
            toml::Value::String("auto".into())
        } else {
            toml::Value::Integer(if flyby { 10 } else { 22 })
        });
    }
}

/// Applies one `stage.key=value` (keys may nest: `sim.satellite.panel_width`). The key must
/// exist in the defaults; the value is read as a TOML literal, or as a string when it is not one.
fn apply_set(value: &mut toml::Table, defaults: &toml::Table, set: &str) -> Result<(), Error> {
    let bad = |reason: String| Error::Set {
        set: set.to_string(),
        reason,
    };
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| bad("expected stage.key=value".into()))?;
    let path: Vec<&str> = key.trim().split('.').collect();
    if path.len() < 2 || path.iter().any(|p| p.is_empty()) {
        return Err(bad("the key must be stage.key, e.g. sim.noise_px".into()));
    }
    let mut known = defaults;
    for (depth, part) in path.iter().enumerate() {
        match known.get(*part) {
            Some(toml::Value::Table(t)) => known = t,
            Some(_) if depth == path.len() - 1 => {}
            // `segment.k` has no default entry when its default depends on the route.
            None if depth == path.len() - 1 && path == ["segment", "k"] => {}
            _ => {
                let names: Vec<_> = known.keys().map(|k| k.as_str()).collect();
                return Err(bad(format!(
                    "unknown parameter `{}`; known here: {}",
                    path[..=depth].join("."),
                    names.join(", ")
                )));
            }
        }
    }
    let raw = raw.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let mut table = value;
    for part in &path[..path.len() - 1] {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(format!("`{part}` is not a table")))?;
    }
    table.insert(path[path.len() - 1].to_string(), parsed);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        let c = Config::resolve(None, "test", &[]).unwrap();
        let again = Config::resolve(Some(&c.to_toml()), "test", &[]).unwrap();
        assert_eq!(c, again);
        let commented = Config::resolve(Some(&c.to_commented_toml()), "test", &[]).unwrap();
        assert_eq!(c, commented);
    }

    #[test]
    fn set_overrides_one_field_and_rejects_unknown_keys() {
        let c = Config::resolve(
            None,
            "test",
            &["sim.noise_px=1.5".into(), "sim.route=flyby".into()],
        )
        .unwrap();
        assert_eq!(c.sim.noise_px, 1.5);
        assert_eq!(c.sim.route, asfm_sim::Route::Flyby);
        let e = Config::resolve(None, "test", &["sim.nosie_px=1".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.nosie_px") && e.contains("noise_px"), "{e}");
        let e = Config::resolve(None, "test", &["sim.frames=0".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("frames"), "{e}");
        let e = Config::resolve(None, "test", &["noequals".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("stage.key=value"), "{e}");
    }
}
