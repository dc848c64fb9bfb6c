//! The `[run]` table: where `vgyro run` gets its bytes ([`RunSource`]) and the periods of
//! its log lines. Raw serde struct ([`RunRaw`]), validated type ([`RunConfig`]) and the
//! validation, owned by the daemon whose pipeline ([`crate::daemon::pipeline`]) and
//! output thread use them; `config/vgyro.toml` documents every key with its unit.

use crate::config::key::KeyError;
use serde::Deserialize;

/// The `[run]` table as written.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RunRaw {
    source: Option<String>,
    report_period_s: Option<f64>,
    health_period_s: Option<f64>,
}

/// Where `vgyro run` gets its bytes.
#[derive(Clone, Debug, PartialEq)]
pub enum RunSource {
    /// The configured serial ports.
    Serial,
    /// The built-in simulated board, written to a pseudo-terminal and read back through the
    /// real serial code path.
    Simulator,
}

/// Validated `[run]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    pub source: RunSource,
    /// Board time between the per-second summary lines, s.
    pub report_period_s: f64,
    /// Host time between health lines, s.
    pub health_period_s: f64,
}

impl RunRaw {
    /// The validated table, given how many `[[serial]]` ports the file configures and
    /// whether it has a `[simulator]` table; errors name the key under `run.`.
    pub fn validate(&self, n_serial: usize, has_simulator: bool) -> Result<RunConfig, KeyError> {
        let source = match self.source.as_deref() {
            None if n_serial == 0 && has_simulator => RunSource::Simulator,
            None => RunSource::Serial,
            Some("serial") if n_serial == 0 => {
                return Err(KeyError::new(
                    "run.source",
                    "source is serial but no [[serial]] port is configured",
                ))
            }
            Some("serial") => RunSource::Serial,
            Some("simulator") if !has_simulator => {
                return Err(KeyError::new(
                    "run.source",
                    "source is simulator but the file has no [simulator] section",
                ))
            }
            Some("simulator") => RunSource::Simulator,
            Some(other) => {
                return Err(KeyError::new(
                    "run.source",
                    format!("`{other}`: expected serial or simulator"),
                ))
            }
        };
        let report_period_s = self.report_period_s.unwrap_or(1.0);
        if !(report_period_s.is_finite() && report_period_s > 0.0) {
            return Err(KeyError::new(
                "run.report_period_s",
                format!("{report_period_s} s must be finite and > 0"),
            ));
        }
        let health_period_s = self.health_period_s.unwrap_or(10.0);
        if !(health_period_s.is_finite() && (0.1..=86_400.0).contains(&health_period_s)) {
            return Err(KeyError::new(
                "run.health_period_s",
                format!("{health_period_s} s must be in [0.1, 86400]"),
            ));
        }
        Ok(RunConfig {
            source,
            report_period_s,
            health_period_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(text: &str, n_serial: usize, sim: bool) -> Result<RunConfig, KeyError> {
        toml::from_str::<RunRaw>(text)
            .unwrap()
            .validate(n_serial, sim)
    }

    #[test]
    fn the_source_defaults_to_the_ports_then_the_simulator() {
        assert_eq!(run("", 1, true).unwrap().source, RunSource::Serial);
        assert_eq!(run("", 0, true).unwrap().source, RunSource::Simulator);
        assert_eq!(run("", 0, false).unwrap().source, RunSource::Serial);
        let d = run("source = \"simulator\"", 2, true).unwrap();
        assert_eq!(
            d,
            RunConfig {
                source: RunSource::Simulator,
                report_period_s: 1.0,
                health_period_s: 10.0
            }
        );
    }

    #[test]
    fn errors_name_the_full_key_and_the_value_in_its_unit() {
        let cases = [
            (
                "source = \"tcp\"",
                "run.source",
                "`tcp`: expected serial or simulator",
            ),
            (
                "source = \"simulator\"",
                "run.source",
                "source is simulator but the file has no [simulator] section",
            ),
            (
                "report_period_s = -2.0",
                "run.report_period_s",
                "-2 s must be finite and > 0",
            ),
            (
                "health_period_s = 0.05",
                "run.health_period_s",
                "0.05 s must be in [0.1, 86400]",
            ),
        ];
        for (text, key, message) in cases {
            let e = run(text, 1, false).unwrap_err();
            assert_eq!(e, KeyError::new(key, message), "{text}");
        }
        let e = run("source = \"serial\"", 0, true).unwrap_err();
        assert_eq!(e.key, "run.source");
    }
}
