//! [`SynthConfig`]: everything that defines a synthetic data set (with the seed).
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::building::BuildingParams;
use super::checks::{Checks, within};
use super::field::FieldParams;
use super::sensor::SensorParams;
use super::survey::SurveyParams;
use super::walk::WalkParams;
use crate::error::{Error, Result};

/// A synthetic data set: building, field, walks and sensors.
///
/// Every table and key is optional in TOML (missing ones take the `sim-csl` defaults);
/// unknown keys are errors.
///
/// ```
/// use magcore::synth::SynthConfig;
/// let cfg = SynthConfig::from_toml_str("walks = 3\n[walk]\nspeed_mean_ms = 1.2\n", "x.toml").unwrap();
/// assert_eq!(cfg.walks, 3);
/// assert!(SynthConfig::from_toml_str("walkz = 3\n", "x.toml").is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SynthConfig {
    /// Building name, used as `TraceMeta::building` and as the output directory.
    pub name: String,
    /// Number of walks on random routes (unused with `survey`).
    pub walks: usize,
    /// Range of the durations of random-route walks, s (uniform per walk; unused with
    /// `survey`).
    pub walk_duration_s: [f64; 2],
    /// The field is evaluated exactly at every `field_eval_stride`-th 50 Hz sample and
    /// Catmull-Rom interpolated in between (1 = exact everywhere; default 2, i.e. 25 Hz,
    /// about 5 cm apart at walking speed, interpolation error below 0.01 µT).
    pub field_eval_stride: usize,
    /// Perfect sensors (no noise, bias, iron or quantization), for tests.
    pub ideal_sensors: bool,
    /// Building generator.
    pub building: BuildingParams,
    /// Magnetic field.
    pub field: FieldParams,
    /// Pedestrian and hand-held attitude.
    pub walk: WalkParams,
    /// Sensor errors.
    pub sensor: SensorParams,
    /// The MagPIE survey protocol (fixed paths, both directions, repeated trials, a few
    /// phones) instead of `walks` random routes; absent by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub survey: Option<SurveyParams>,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            name: "sim-csl".to_string(),
            walks: 24,
            walk_duration_s: [60.0, 90.0],
            field_eval_stride: 2,
            ideal_sensors: false,
            building: BuildingParams::default(),
            field: FieldParams::default(),
            walk: WalkParams::default(),
            sensor: SensorParams::default(),
            survey: None,
        }
    }
}

impl SynthConfig {
    /// Parses a TOML text; `path` only names the source in errors (which give the line and
    /// the offending key).
    pub fn from_toml_str(text: &str, path: impl AsRef<Path>) -> Result<SynthConfig> {
        let cfg: SynthConfig = parse_toml(text, path.as_ref())?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Parses a TOML text over `base` (a preset's configuration): the keys the text gives
    /// replace `base`'s, tables merge key by key, every other key keeps `base`'s value.
    /// Unknown keys and wrong types are errors with the line, as in
    /// [`SynthConfig::from_toml_str`].
    ///
    /// ```
    /// use magcore::synth::{Preset, SynthConfig};
    /// let base = Preset::SimLoomisPaths.config();
    /// let cfg = SynthConfig::from_toml_over(&base, "[survey]\nminutes = 10\n", "x.toml").unwrap();
    /// assert_eq!(cfg.survey.as_ref().map(|s| s.minutes), Some(10.0));
    /// assert_eq!((cfg.name, cfg.building), (base.name, base.building));
    /// ```
    pub fn from_toml_over(
        base: &SynthConfig,
        text: &str,
        path: impl AsRef<Path>,
    ) -> Result<SynthConfig> {
        let path = path.as_ref();
        // Keys and types are checked on the text alone first, so errors keep their lines.
        parse_toml::<SynthConfig>(text, path)?;
        let over: toml::Table = parse_toml(text, path)?;
        let bad = |e: &dyn std::fmt::Display| Error::data(path, format!("over the preset: {e}"));
        let mut merged = toml::Table::try_from(base).map_err(|e| bad(&e))?;
        merge(&mut merged, over);
        let cfg: SynthConfig = merged.try_into().map_err(|e| bad(&e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as TOML (written beside generated data).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks every parameter; errors name the key.
    pub fn validate(&self) -> Result<()> {
        let check = Checks("");
        if self.name.is_empty() || self.name.contains(['/', '\\']) || self.name.starts_with('.') {
            return check.bad(
                "name",
                "must be a non-empty file name (no slashes, not starting with '.')",
            );
        }
        within!(check, self.walks, 1..=10_000, "")?;
        check.ordered("walk_duration_s", self.walk_duration_s, 5.0..=7200.0, " s")?;
        within!(check, self.field_eval_stride, 1..=5, "")?;
        self.building.validate()?;
        self.field.validate()?;
        self.walk.validate()?;
        self.sensor.validate()?;
        match &self.survey {
            Some(s) if s.live_load_share > 0.0 && self.building.live_loads == 0 => Err(
                Error::config("survey.live_load_share", "needs building.live_loads > 0"),
            ),
            Some(s) => s.validate(),
            None => Ok(()),
        }
    }
}

/// Parses TOML `text` (from `path`, for errors) as a `T`; errors give the line.
fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(0);
        Error::data(path, format!("line {line}: {}", e.message().trim()))
    })
}

/// Puts `over`'s keys into `base`: tables present in both merge recursively, anything else
/// replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::err_containing;

    #[test]
    fn unknown_key_is_named_in_the_error() {
        let typo = SynthConfig::from_toml_str("walks = 2\n[walk]\nspeed_mean = 1.0\n", "c.toml");
        err_containing(typo, &["speed_mean", "c.toml", "line 3"]);
    }

    #[test]
    fn toml_round_trips() {
        let cfg = SynthConfig::default();
        let back = SynthConfig::from_toml_str(&cfg.to_toml(), "x").unwrap();
        assert_eq!(back, cfg);
    }

    #[test]
    fn survey_table_parses_and_live_loads_need_a_building_with_them() {
        let cfg = SynthConfig::from_toml_str("[survey]\nminutes = 20.0\n", "x").unwrap();
        assert_eq!(cfg.survey.as_ref().map(|s| s.minutes), Some(20.0));
        assert_eq!(
            SynthConfig::from_toml_str(&cfg.to_toml(), "x").unwrap(),
            cfg
        );
        let live = SynthConfig::from_toml_str("[survey]\nlive_load_share = 0.25\n", "x");
        err_containing(live, &["survey.live_load_share", "building.live_loads"]);
        let text = "[survey]\nlive_load_share = 0.25\n[building]\nlive_loads = 4\n";
        SynthConfig::from_toml_str(text, "x").unwrap();
    }

    #[test]
    fn toml_over_a_preset_keeps_every_key_it_does_not_give() {
        for p in super::super::Preset::ALL {
            let base = p.config();
            assert_eq!(
                SynthConfig::from_toml_over(&base, "", "x").unwrap(),
                base,
                "{p:?}"
            );
        }
        let base = super::super::Preset::SimTalbotPaths.config();
        let text = "walks = 3\n[survey]\nminutes = 5.0\n[walk]\nspeed_mean_ms = 1.1\n";
        let cfg = SynthConfig::from_toml_over(&base, text, "x").unwrap();
        let survey = cfg.survey.clone().unwrap();
        assert_eq!(
            (cfg.walks, survey.minutes, cfg.walk.speed_mean_ms),
            (3, 5.0, 1.1)
        );
        let kept = base.survey.clone().unwrap();
        assert_eq!(
            (survey.path_length_m, survey.devices),
            (kept.path_length_m, kept.devices)
        );
        assert_eq!(
            (&cfg.building, &cfg.field, &cfg.sensor),
            (&base.building, &base.field, &base.sensor)
        );
        assert_ne!(cfg.walk.speed_mean_ms, base.walk.speed_mean_ms);
        let typo = SynthConfig::from_toml_over(&base, "\n[survey]\nminute = 5\n", "c.toml");
        err_containing(typo, &["minute", "c.toml", "line 3"]);
        let wrong = SynthConfig::from_toml_over(&base, "[survey]\nminutes = 0.0\n", "c.toml");
        err_containing(wrong, &["survey.minutes"]);
    }

    #[test]
    fn invalid_value_is_rejected_with_its_key() {
        let reversed = SynthConfig::from_toml_str("walk_duration_s = [90.0, 60.0]\n", "x");
        err_containing(reversed, &["walk_duration_s"]);
    }
}
