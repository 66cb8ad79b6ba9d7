//! Configuration: every parameter of the core in one TOML file, built from the core's
//! own field tables ([`Params::SECTIONS`]), so a field added to a stage appears here,
//! in `--set` and in `snowline config --print-default` without a second list.
//!
//! ```toml
//! seed = 0            # seed of every random stream
//!
//! [detect]
//! gamma_detect = 0.02 # minimum Gabor edge strength of a detection (0..=1)
//! ```
//!
//! Precedence: defaults < `--config FILE` < `--set section.field=value` < the dedicated
//! flags of `snowline run` (`--crop`, `--deinterlace`, `--downscale`, `--seed`). Every
//! value is checked against its field's range when it is read; the rules between fields
//! when the whole set is complete. Errors name the field and its allowed range.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Map, Value};
use snowline_core::param::FieldInfo;
use snowline_core::Params;

use crate::cli::{CliError, CliResult};

/// The pipeline preset the host runs (its capacity bounds every frame).
pub type Preset = snowline_core::Sd;

/// Arguments of `snowline config`.
#[derive(Debug, clap::Args)]
pub struct ConfigArgs {
    /// Print every parameter with its default and a comment saying what it does.
    #[arg(long)]
    pub print_default: bool,
    /// Check a configuration file and print the configuration it gives.
    #[arg(long, value_name = "FILE", conflicts_with = "print_default")]
    pub check: Option<std::path::PathBuf>,
    /// Override one field (`section.field=value`, or `seed=N`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Runs `snowline config`.
pub fn main(args: ConfigArgs) -> CliResult {
    if !args.print_default && args.check.is_none() && args.set.is_empty() {
        return Err(CliError(
            "say what to do: `snowline config --print-default` prints the defaults, \
             `snowline config --check FILE [--set k=v]...` checks a file"
                .into(),
        ));
    }
    let p = build(args.check.as_deref(), &args.set)?;
    let text = if args.print_default {
        to_toml(&Params::DEFAULT, true)
    } else {
        to_toml(&p, true)
    };
    crate::run::print_stdout(&text)?;
    Ok(0)
}

/// Defaults, then `file` (if any), then each `--set`, validated as a whole.
pub fn build(file: Option<&Path>, sets: &[String]) -> Result<Params, CliError> {
    let mut p = Params::DEFAULT;
    if let Some(f) = file {
        let text = std::fs::read_to_string(f)
            .map_err(|e| CliError(format!("cannot read config file {}: {e}", f.display())))?;
        apply_toml(&mut p, &text)
            .map_err(|e| CliError(format!("config file {}: {e}", f.display())))?;
    }
    for s in sets {
        apply_set(&mut p, s).map_err(|e| CliError(format!("--set {s}: {e}")))?;
    }
    validate(&p)?;
    Ok(p)
}

/// Checks `p` as a whole (ranges, rules between fields, the preset's capacities).
pub fn validate(p: &Params) -> Result<(), CliError> {
    p.validate(Preset::T_MAX).map_err(|e| {
        // name the section when the field name is unique to one
        let field = match e {
            snowline_core::param::ParamError::OutOfRange { field, .. }
            | snowline_core::param::ParamError::NotInteger { field, .. }
            | snowline_core::param::ParamError::Inconsistent { field, .. } => Some(field),
            _ => None,
        };
        let sections: Vec<&str> = Params::SECTIONS
            .iter()
            .filter(|(_, fs)| fs.iter().any(|f| Some(f.name) == field))
            .map(|(s, _)| *s)
            .collect();
        match sections.as_slice() {
            [s] => CliError(format!("invalid configuration: {s}.{e}")),
            _ => CliError(format!("invalid configuration: {e}")),
        }
    })
}

fn section_fields(section: &str) -> Option<&'static [FieldInfo]> {
    Params::SECTIONS
        .iter()
        .find(|(s, _)| *s == section)
        .map(|(_, f)| *f)
}

fn known_sections() -> String {
    Params::SECTIONS
        .iter()
        .map(|(s, _)| *s)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Sets `section.field` to `value` with an error naming the field and its range.
pub fn set_field(p: &mut Params, section: &str, field: &str, value: f64) -> Result<(), String> {
    let Some(fields) = section_fields(section) else {
        return Err(format!(
            "unknown section `{section}` (sections: {}, and top-level `seed`)",
            known_sections()
        ));
    };
    let Some(info) = fields.iter().find(|f| f.name == field) else {
        let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
        return Err(format!(
            "unknown field `{section}.{field}` (fields of [{section}]: {})",
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        ));
    };
    info.check(value).map_err(|e| format!("{section}.{e}"))?;
    p.set(section, field, value)
        .map_err(|e| format!("{section}.{field}: {e}"))
}

fn describe_range(f: &FieldInfo) -> String {
    if f.integer && f.min == 0.0 && f.max == 1.0 {
        "0 or 1".into()
    } else if f.integer {
        format!("a whole number {}..={}", f.min, f.max)
    } else {
        format!("a number {}..={}", f.min, f.max)
    }
}

/// Applies one `section.field=value` (or `seed=N`).
pub fn apply_set(p: &mut Params, kv: &str) -> Result<(), String> {
    let Some((key, value)) = kv.split_once('=') else {
        return Err("expected KEY=VALUE, e.g. detect.gamma_detect=0.03".into());
    };
    let (key, value) = (key.trim(), value.trim());
    if key == "seed" {
        p.seed = value
            .parse()
            .map_err(|_| format!("seed `{value}` is not a whole number 0..=2^64-1"))?;
        return Ok(());
    }
    let Some((section, field)) = key.split_once('.') else {
        return Err(format!(
            "`{key}` is not section.field (sections: {})",
            known_sections()
        ));
    };
    let v = match value {
        "true" => 1.0,
        "false" => 0.0,
        _ => value
            .parse::<f64>()
            .map_err(|_| format!("`{value}` is not a number"))?,
    };
    set_field(p, section, field, v)
}

/// Applies a TOML document onto `p`; unknown sections and fields are errors.
pub fn apply_toml(p: &mut Params, text: &str) -> Result<(), String> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
    for (key, value) in &table {
        if key == "seed" {
            p.seed = value
                .as_integer()
                .and_then(|v| u64::try_from(v).ok())
                .ok_or_else(|| format!("seed = {value} must be a whole number >= 0"))?;
            continue;
        }
        let Some(t) = value.as_table() else {
            return Err(format!(
                "`{key}` must be a [section] (sections: {}) or `seed`",
                known_sections()
            ));
        };
        for (field, v) in t {
            let x = match v {
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Float(f) => *f,
                toml::Value::Boolean(b) => *b as u8 as f64,
                other => {
                    return Err(format!(
                        "{key}.{field} = {other} must be a number or a boolean"
                    ))
                }
            };
            set_field(p, key, field, x)?;
        }
    }
    Ok(())
}

/// How a value is written: integers plainly; other values with the shortest decimal
/// that reads back to the same `f32` (all core parameters are `f32` or integers), or
/// the full `f64` if a field ever needs more.
fn format_value(v: f64, integer: bool) -> String {
    if integer {
        return format!("{}", v as i64);
    }
    let short = format!("{:?}", v as f32);
    match short.parse::<f64>() {
        Ok(back) if back as f32 == v as f32 && (v as f32) as f64 == v => short,
        _ => format!("{v:?}"),
    }
}

/// The configuration as TOML, optionally with a comment per field.
pub fn to_toml(p: &Params, comments: bool) -> String {
    let mut s = String::new();
    if comments {
        s.push_str(
            "# snowline configuration. Every field is optional; missing ones keep their\n\
             # defaults. Use with `snowline run --config FILE`, override single fields with\n\
             # `--set section.field=value`.\n\n\
             # Seed of every random stream (the trackers' particles).\n",
        );
    }
    let _ = writeln!(s, "seed = {}", p.seed);
    for (section, fields) in Params::SECTIONS {
        let _ = writeln!(s, "\n[{section}]");
        if fields.is_empty() && comments {
            let _ = writeln!(s, "# (no tunable fields yet)");
        }
        for f in *fields {
            let v = p.get(section, f.name).unwrap_or(f.min);
            if comments {
                let _ = writeln!(s, "# {} ({})", f.doc, describe_range(f));
            }
            let _ = writeln!(s, "{} = {}", f.name, format_value(v, f.integer));
        }
    }
    s
}

/// The configuration as JSON (`{"seed": S, "section": {"field": value, ...}, ...}`),
/// exact: [`from_json`] gives back the same bits.
pub fn to_json(p: &Params) -> Value {
    let mut m = Map::new();
    m.insert("seed".into(), Value::from(p.seed));
    for (section, fields) in Params::SECTIONS {
        let mut sm = Map::new();
        for f in *fields {
            let v = p.get(section, f.name).unwrap_or(f.min);
            let text = format_value(v, f.integer);
            let num: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
            sm.insert(f.name.into(), num);
        }
        m.insert((*section).into(), Value::Object(sm));
    }
    Value::Object(m)
}

/// Reads a configuration written by [`to_json`] (fields missing keep their defaults).
pub fn from_json(v: &Value) -> Result<Params, String> {
    let mut p = Params::DEFAULT;
    let Some(m) = v.as_object() else {
        return Err("configuration is not a JSON object".into());
    };
    for (key, val) in m {
        if key == "seed" {
            p.seed = val.as_u64().ok_or("seed is not a whole number")?;
            continue;
        }
        let Some(sm) = val.as_object() else {
            return Err(format!("`{key}` is not a section object"));
        };
        for (field, x) in sm {
            let x = x
                .as_f64()
                .ok_or_else(|| format!("{key}.{field} is not a number"))?;
            set_field(&mut p, key, field, x)?;
        }
    }
    p.validate(Preset::T_MAX).map_err(|e| e.to_string())?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_toml_lists_every_field_of_every_section_and_reads_back() {
        let t = to_toml(&Params::DEFAULT, true);
        for (section, fields) in Params::SECTIONS {
            assert!(t.contains(&format!("[{section}]")), "{section}");
            for f in *fields {
                assert!(
                    t.contains(&format!("\n{} = ", f.name)),
                    "{section}.{}",
                    f.name
                );
                assert!(t.contains(f.doc), "{}", f.doc);
            }
        }
        let mut p = Params::DEFAULT;
        p.seed = 99;
        apply_toml(&mut p, &t).unwrap();
        assert_eq!(p, Params::DEFAULT);
    }

    #[test]
    fn set_rejects_out_of_range_with_field_name_and_range() {
        let mut p = Params::DEFAULT;
        let e = apply_set(&mut p, "detect.gamma_detect=5").unwrap_err();
        assert!(e.contains("gamma_detect") && e.contains("0..=1"), "{e}");
        assert_eq!(p, Params::DEFAULT);
        let e = apply_set(&mut p, "detect.nope=1").unwrap_err();
        assert!(e.contains("gamma_detect"), "lists the fields: {e}");
        let e = apply_set(&mut p, "nosuch.x=1").unwrap_err();
        assert!(e.contains("unknown section") && e.contains("detect"), "{e}");
        let e = apply_set(&mut p, "median.t=2.5").unwrap_err();
        assert!(e.contains("whole number"), "{e}");
        apply_set(&mut p, "track.gamma_track=0.5").unwrap();
        apply_set(&mut p, "seed=7").unwrap();
        assert_eq!((p.track.gamma_track, p.seed), (0.5, 7));
    }

    #[test]
    fn json_round_trip_is_bit_exact() {
        let mut p = Params::DEFAULT;
        apply_set(&mut p, "detect.gamma_detect=0.0123456789").unwrap();
        apply_set(&mut p, "seed=18446744073709551615").unwrap();
        let back = from_json(&to_json(&p)).unwrap();
        assert_eq!(back, p);
        assert_eq!(
            back.detect.gamma_detect.to_bits(),
            p.detect.gamma_detect.to_bits()
        );
    }

    #[test]
    fn toml_rejects_wrong_types_and_unknown_keys() {
        let mut p = Params::DEFAULT;
        assert!(apply_toml(&mut p, "[detect]\ngamma_detect = \"high\"\n").is_err());
        assert!(apply_toml(&mut p, "[detcet]\ngamma_detect = 0.1\n").is_err());
        assert!(apply_toml(&mut p, "gamma_detect = 0.1\n").is_err());
        assert!(apply_toml(&mut p, "seed = -1\n").is_err());
        apply_toml(&mut p, "[ingest]\ndeinterlace = true\n").unwrap();
        assert!(p.ingest.deinterlace);
    }
}
