//! Runtime-tunable parameters: one table of fields per stage, validated in one place.
//!
//! Every stage's `Params` struct implements [`Tunable`]: a static table of its fields
//! (name, meaning, allowed range) plus `get`/`set` by name. The host builds its TOML
//! configuration, `--set key=value` and `config --print-default` from these tables, so a
//! field added to a stage appears everywhere without a second list to keep in step.

/// A parameter value outside its allowed range, or an unknown parameter name.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ParamError {
    /// `field` was given `value`, outside `[min, max]`.
    OutOfRange {
        /// Field name (`section.field`).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// The value must be a whole number.
    NotInteger {
        /// Field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// Two fields disagree (e.g. a low threshold above the high one).
    Inconsistent {
        /// Field name.
        field: &'static str,
        /// What must hold.
        rule: &'static str,
    },
    /// No field of that name.
    Unknown,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ParamError::OutOfRange {
                field,
                value,
                min,
                max,
            } => write!(
                f,
                "{field} = {value} is outside the allowed range {min}..={max}"
            ),
            ParamError::NotInteger { field, value } => {
                write!(f, "{field} = {value} must be a whole number")
            }
            ParamError::Inconsistent { field, rule } => write!(f, "{field}: {rule}"),
            ParamError::Unknown => write!(f, "unknown parameter"),
        }
    }
}

impl core::error::Error for ParamError {}

/// One tunable field.
#[derive(Debug, Clone, Copy)]
pub struct FieldInfo {
    /// Name within its section (`gamma_detect`).
    pub name: &'static str,
    /// One line saying what it does and its unit.
    pub doc: &'static str,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Whether only whole numbers are allowed (booleans are 0/1 integers).
    pub integer: bool,
}

impl FieldInfo {
    /// Checks `value` against this field's range; `section` names it in the error.
    pub fn check(&self, value: f64) -> Result<(), ParamError> {
        if !(value >= self.min && value <= self.max) {
            return Err(ParamError::OutOfRange {
                field: self.name,
                value,
                min: self.min,
                max: self.max,
            });
        }
        if self.integer && value != libm::floor(value) {
            return Err(ParamError::NotInteger {
                field: self.name,
                value,
            });
        }
        Ok(())
    }
}

/// A stage's parameter block, tunable by field name.
pub trait Tunable {
    /// The section name in configuration files (`detect`, `track`, …).
    const SECTION: &'static str;
    /// The fields, in documentation order.
    const FIELDS: &'static [FieldInfo];
    /// The current value of a field, or `None` for an unknown name.
    fn get(&self, name: &str) -> Option<f64>;
    /// Sets a field after checking its range; nothing changes on error.
    fn set(&mut self, name: &str, value: f64) -> Result<(), ParamError> {
        let info = Self::FIELDS
            .iter()
            .find(|f| f.name == name)
            .ok_or(ParamError::Unknown)?;
        info.check(value)?;
        self.set_unchecked(name, value);
        Ok(())
    }
    /// Stores a value already checked against the field's range.
    fn set_unchecked(&mut self, name: &str, value: f64);
    /// Checks every field's range, then the rules between fields.
    fn validate(&self) -> Result<(), ParamError> {
        for f in Self::FIELDS {
            if let Some(v) = self.get(f.name) {
                f.check(v)?;
            }
        }
        self.validate_rules()
    }
    /// Rules between fields (default: none).
    fn validate_rules(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// Shorthand for building [`FieldInfo`] tables.
pub const fn field(
    name: &'static str,
    doc: &'static str,
    min: f64,
    max: f64,
    integer: bool,
) -> FieldInfo {
    FieldInfo {
        name,
        doc,
        min,
        max,
        integer,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct P {
        a: f32,
        n: u32,
    }
    impl Tunable for P {
        const SECTION: &'static str = "p";
        const FIELDS: &'static [FieldInfo] = &[
            field("a", "a value", 0.0, 1.0, false),
            field("n", "a count", 1.0, 9.0, true),
        ];
        fn get(&self, name: &str) -> Option<f64> {
            match name {
                "a" => Some(self.a as f64),
                "n" => Some(self.n as f64),
                _ => None,
            }
        }
        fn set_unchecked(&mut self, name: &str, value: f64) {
            match name {
                "a" => self.a = value as f32,
                "n" => self.n = value as u32,
                _ => {}
            }
        }
    }

    #[test]
    fn set_rejects_out_of_range_and_fractional_and_unknown() {
        let mut p = P { a: 0.5, n: 3 };
        assert!(matches!(
            p.set("a", 2.0),
            Err(ParamError::OutOfRange { field: "a", .. })
        ));
        assert!(matches!(
            p.set("n", 2.5),
            Err(ParamError::NotInteger { field: "n", .. })
        ));
        assert_eq!(p.set("zz", 1.0), Err(ParamError::Unknown));
        assert!(matches!(
            p.set("a", f64::NAN),
            Err(ParamError::OutOfRange { .. })
        ));
        p.set("n", 7.0).unwrap();
        assert_eq!(p.n, 7);
        assert!(p.validate().is_ok());
    }
}
