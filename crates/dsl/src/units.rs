//! Units: a quantity's dimension as exponents of length, time and angle, and the unit words a
//! file may write (`m`, `km`, `s`, `ms`, `h`, `rad`, `deg`, combined with `/` and exponents).
//!
//! Every value is stored in SI (m, s, rad); a unit written in a file is turned into a scale
//! factor at compile time (`30 km/h` becomes 8.333 m/s). Angles are their own dimension so that
//! an angle cannot silently be added to a plain number; multiply by a rate in `1/rad` to get a
//! dimensionless value.

use std::f64::consts::PI;
use std::fmt;

impl std::ops::Mul for Unit {
    type Output = Unit;

    fn mul(self, other: Unit) -> Unit {
        Unit::new(
            self.length.saturating_add(other.length),
            self.time.saturating_add(other.time),
            self.angle.saturating_add(other.angle),
        )
    }
}

impl std::ops::Div for Unit {
    type Output = Unit;

    fn div(self, other: Unit) -> Unit {
        Unit::new(
            self.length.saturating_sub(other.length),
            self.time.saturating_sub(other.time),
            self.angle.saturating_sub(other.angle),
        )
    }
}

/// The dimension of a quantity, i.e. its coherent SI unit: m^length · s^time · rad^angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Unit {
    pub length: i16,
    pub time: i16,
    pub angle: i16,
}

impl Unit {
    pub const DIMENSIONLESS: Unit = Unit::new(0, 0, 0);
    pub const METRE: Unit = Unit::new(1, 0, 0);
    pub const SECOND: Unit = Unit::new(0, 1, 0);
    pub const RADIAN: Unit = Unit::new(0, 0, 1);
    pub const METRE_PER_SECOND: Unit = Unit::new(1, -1, 0);
    pub const METRE_PER_SECOND_SQUARED: Unit = Unit::new(1, -2, 0);

    pub const fn new(length: i16, time: i16, angle: i16) -> Self {
        Unit {
            length,
            time,
            angle,
        }
    }

    pub fn is_dimensionless(self) -> bool {
        self == Unit::DIMENSIONLESS
    }

    pub fn inverse(self) -> Unit {
        Unit::new(
            self.length.saturating_neg(),
            self.time.saturating_neg(),
            self.angle.saturating_neg(),
        )
    }

    pub fn pow(self, exp: i16) -> Unit {
        Unit::new(
            self.length.saturating_mul(exp),
            self.time.saturating_mul(exp),
            self.angle.saturating_mul(exp),
        )
    }

    /// The square root: half of every exponent, `None` when one is odd.
    pub fn sqrt(self) -> Option<Unit> {
        let half = |e: i16| (e % 2 == 0).then_some(e / 2);
        Some(Unit::new(
            half(self.length)?,
            half(self.time)?,
            half(self.angle)?,
        ))
    }

    /// What kind of quantity this is, in words, for the common ones ("distance", "speed").
    pub fn quantity_name(self) -> Option<&'static str> {
        Some(match (self.length, self.time, self.angle) {
            (0, 0, 0) => "plain number",
            (1, 0, 0) => "distance",
            (0, 1, 0) => "time",
            (0, 0, 1) => "angle",
            (1, -1, 0) => "speed",
            (1, -2, 0) => "acceleration",
            (0, -1, 1) => "angular rate",
            (-1, 0, 0) => "rate per metre",
            (0, -1, 0) => "rate per second",
            _ => return None,
        })
    }

    /// `m` (distance), `1/s` (rate per second), ...
    pub fn describe(self) -> String {
        match (self.quantity_name(), self.is_dimensionless()) {
            (_, true) => "a plain number (no unit)".to_string(),
            (Some(q), false) => format!("{q} in {self}"),
            (None, false) => format!("a quantity in {self}"),
        }
    }
}

fn push_factor(out: &mut String, sym: &str, exp: i16) {
    if exp == 0 {
        return;
    }
    if !out.is_empty() {
        out.push('·');
    }
    out.push_str(sym);
    match exp {
        1 => {}
        2 => out.push('²'),
        3 => out.push('³'),
        e => {
            out.push('^');
            out.push_str(&e.to_string());
        }
    }
}

impl fmt::Display for Unit {
    /// SI symbols: `m`, `m/s`, `m/s²`, `1/m`, `rad/s`; dimensionless prints as `1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut num = String::new();
        let mut den = String::new();
        for (sym, e) in [("m", self.length), ("s", self.time), ("rad", self.angle)] {
            if e > 0 {
                push_factor(&mut num, sym, e);
            } else if e < 0 {
                push_factor(&mut den, sym, e.saturating_neg());
            }
        }
        match (num.is_empty(), den.is_empty()) {
            (true, true) => write!(f, "1"),
            (false, true) => write!(f, "{num}"),
            (true, false) => write!(f, "1/{den}"),
            (false, false) => write!(f, "{num}/{den}"),
        }
    }
}

/// Is `word` a unit word (and so not usable as a name)?
pub(crate) fn is_unit_word(word: &str) -> bool {
    UNIT_WORDS.iter().any(|(w, _, _)| *w == word)
}

/// What to write instead of a common spelling that is not a unit word.
fn alias(word: &str) -> Option<&'static str> {
    let lower = word.to_ascii_lowercase();
    UNIT_ALIASES
        .iter()
        .find(|(spellings, _)| spellings.contains(&lower.as_str()))
        .map(|(_, unit)| *unit)
}

/// Why a unit text could not be read.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct UnitError {
    /// Byte range of the offending word within the unit text.
    pub start: usize,
    pub end: usize,
    pub message: String,
    pub hint: Option<String>,
}

/// A unit as written, resolved: `value_si = value_written * scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ParsedUnit {
    pub unit: Unit,
    pub scale: f64,
}

/// Reads `m`, `km/h`, `m/s^2`, `m/s²`, `1/m`, `/s`, `rad/s`, `m/s/s`.
pub(crate) fn parse_unit(text: &str) -> Result<ParsedUnit, UnitError> {
    let mut unit = Unit::DIMENSIONLESS;
    let mut scale = 1.0;
    let mut rest = text;
    let mut offset = 0;
    let mut divide = false;
    // A leading `1/` or `/` starts with the denominator.
    if let Some(r) = rest.strip_prefix("1/") {
        rest = r;
        offset += 2;
        divide = true;
    } else if let Some(r) = rest.strip_prefix('/') {
        rest = r;
        offset += 1;
        divide = true;
    }
    loop {
        let word_len = rest
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(rest.len());
        let word = &rest[..word_len];
        let (wunit, wscale) = match UNIT_WORDS.iter().find(|(w, _, _)| *w == word) {
            Some(&(_, u, s)) => (u, s),
            None => {
                let hint = Some(unknown_unit_hint(word));
                return Err(UnitError {
                    start: offset,
                    end: offset + word_len.max(1),
                    message: if word.is_empty() {
                        "a unit is missing here".to_string()
                    } else {
                        format!("unknown unit `{word}`")
                    },
                    hint,
                });
            }
        };
        rest = &rest[word_len..];
        offset += word_len;
        // Optional exponent.
        let mut exp: i32 = 1;
        if let Some(r) = rest.strip_prefix('²') {
            exp = 2;
            offset += '²'.len_utf8();
            rest = r;
        } else if let Some(r) = rest.strip_prefix('³') {
            exp = 3;
            offset += '³'.len_utf8();
            rest = r;
        } else if let Some(r) = rest.strip_prefix('^') {
            let digits_len = r
                .char_indices()
                .find(|&(i, c)| !(c.is_ascii_digit() || (i == 0 && c == '-')))
                .map_or(r.len(), |(i, _)| i);
            exp = r[..digits_len].parse().map_err(|_| UnitError {
                start: offset,
                end: offset + 1 + digits_len,
                message: "an exponent must be a whole number, e.g. `s^2`".to_string(),
                hint: None,
            })?;
            offset += 1 + digits_len;
            rest = &r[digits_len..];
        }
        let exp16 = i16::try_from(exp).unwrap_or(i16::MAX).clamp(-32, 32);
        let factor = wunit.pow(exp16);
        let fscale = wscale.powi(i32::from(exp16));
        if divide {
            unit = unit / factor;
            scale /= fscale;
        } else {
            unit = unit * factor;
            scale *= fscale;
        }
        if rest.is_empty() {
            break;
        }
        if let Some(r) = rest.strip_prefix('/') {
            rest = r;
            offset += 1;
            divide = true;
        } else {
            let len = rest.chars().next().map_or(1, char::len_utf8);
            return Err(UnitError {
                start: offset,
                end: offset + len,
                message: format!("unexpected `{}` in a unit", &rest[..len]),
                hint: Some("units are words joined by `/`, e.g. `m/s^2`".to_string()),
            });
        }
    }
    Ok(ParsedUnit { unit, scale })
}

/// What to write instead of an unknown unit word. A suggestion always has the dimension of
/// what was meant: an alias or a foreign unit is known with its dimension; a guess by spelling
/// is made only among those (long) spellings, since short unit words look alike across
/// dimensions (`cm`/`km`, `g`/`h`). Anything else gets the unit words grouped by dimension.
fn unknown_unit_hint(word: &str) -> String {
    if let Some(a) = alias(word) {
        return format!("write `{a}`; known units: {}", known_units_list());
    }
    if let Some(f) = foreign_unit(word) {
        return foreign_hint(word, f);
    }
    let lower = word.to_ascii_lowercase();
    if lower != word && is_unit_word(&lower) {
        return format!("write `{lower}`: unit words are lower case");
    }
    if word.chars().count() >= 4 {
        let spellings = UNIT_ALIASES
            .iter()
            .flat_map(|(s, _)| s.iter())
            .chain(FOREIGN_UNITS.iter().flat_map(|f| f.spellings.iter()))
            .copied()
            .filter(|s| s.chars().count() >= 4);
        if let Some(guess) = reasonable_base::text::did_you_mean(word, spellings)
            && let Some(close) = guess.split('`').nth(1)
        {
            let then = match (alias(close), foreign_unit(close)) {
                (Some(a), _) => format!("write `{a}`"),
                (None, Some(f)) => foreign_hint(close, f),
                (None, None) => String::new(),
            };
            return format!("{guess} If so, {then}; known units: {}", known_units_list());
        }
    }
    format!("known units: {}", known_units_list())
}

fn foreign_hint(word: &str, f: &ForeignUnit) -> String {
    // The factors are exact decimals: shown in full, in the foreign unit's usual symbol.
    let symbol = f.spellings.first().copied().unwrap_or(word);
    match f.write_as {
        Some((_, factor, "")) => format!("write it as a plain number (1 {symbol} = {factor})"),
        Some((_, factor, unit)) => format!("write it in {unit} (1 {symbol} = {factor} {unit})"),
        None => format!(
            "`{word}` is {}, which the language cannot express: its quantities are distances, \
             times, angles and their combinations (speeds, accelerations, rates)",
            f.quantity
        ),
    }
}

/// The unit words grouped by dimension, then how they combine.
pub(crate) fn known_units_list() -> String {
    let mut groups: Vec<(Unit, Vec<&str>)> = Vec::new();
    for &(word, unit, _) in UNIT_WORDS {
        match groups.iter_mut().find(|(u, _)| *u == unit) {
            Some((_, ws)) => ws.push(word),
            None => groups.push((unit, vec![word])),
        }
    }
    let listed: Vec<String> = groups
        .iter()
        .map(|(u, ws)| format!("{} {}", u.quantity_name().unwrap_or("other"), ws.join(", ")))
        .collect();
    format!(
        "{}; and combinations such as m/s, km/h, m/s^2, 1/m, /s",
        listed.join("; ")
    )
}

/// A number for people: about three significant digits, trailing zeros dropped, so that
/// 11.78 → "11.8", 12.0 → "12", 0.7047 → "0.705". `decimals` forces a fixed count.
pub fn format_number(value: f64, decimals: Option<usize>) -> String {
    if value.is_nan() {
        return "unknown".to_string();
    }
    if value.is_infinite() {
        return if value > 0.0 { "∞" } else { "-∞" }.to_string();
    }
    if let Some(d) = decimals {
        let s = format!("{value:.d$}");
        return if is_negative_zero_text(&s) {
            s[1..].to_string()
        } else {
            s
        };
    }
    let a = value.abs();
    let d = if a >= 100.0 {
        0
    } else if a >= 10.0 {
        1
    } else if a >= 1.0 {
        2
    } else if a == 0.0 {
        0
    } else {
        // Three significant digits below one, at most 9 decimals.
        ((2.0 - a.log10().floor()) as usize).min(9)
    };
    let mut s = format!("{value:.d$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if is_negative_zero_text(&s) {
        s.remove(0);
    }
    s
}

fn is_negative_zero_text(s: &str) -> bool {
    s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.')
}

/// A value with its unit for explanations: "12 m", "11.8 s", "0.2 1/s", "0.7".
pub fn format_quantity(value_si: f64, unit: Unit) -> String {
    if unit.is_dimensionless() {
        format_number(value_si, None)
    } else {
        format!("{} {unit}", format_number(value_si, None))
    }
}

/// The unit words a file may use, their dimension and their size in SI.
pub(crate) const UNIT_WORDS: &[(&str, Unit, f64)] = &[
    ("m", Unit::METRE, 1.0),
    ("km", Unit::METRE, 1000.0),
    ("s", Unit::SECOND, 1.0),
    ("ms", Unit::SECOND, 0.001),
    ("h", Unit::SECOND, 3600.0),
    ("rad", Unit::RADIAN, 1.0),
    ("deg", Unit::RADIAN, PI / 180.0),
    ("cm", Unit::METRE, 0.01),
    // 1 mile = 1609.344 m exactly, per hour.
    ("mph", Unit::METRE_PER_SECOND, 1609.344 / 3600.0),
    // Standard gravity (CGPM 1901), for accelerations written `0.3 g`.
    ("g", Unit::METRE_PER_SECOND_SQUARED, 9.80665),
];

/// A unit people write that the language does not have, and what to write instead.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ForeignUnit {
    pub(crate) spellings: &'static [&'static str],
    /// The kind of quantity, in words ("a distance").
    pub(crate) quantity: &'static str,
    /// `Some((dimension, factor, unit))`: 1 of it is `factor` `unit`, a unit of the language of
    /// that dimension ("" for a plain number). `None`: the language cannot express the quantity
    /// at all.
    pub(crate) write_as: Option<(Unit, f64, &'static str)>,
}

/// Foreign units (matched as written, then in lower case): a hint names a unit of the same
/// dimension, never a look-alike spelling of another quantity.
pub(crate) const FOREIGN_UNITS: &[ForeignUnit] = &[
    ForeignUnit {
        spellings: &["ft", "foot", "feet"],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 0.3048, "m")),
    },
    ForeignUnit {
        spellings: &["in", "inch", "inches"],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 2.54, "cm")),
    },
    ForeignUnit {
        spellings: &["yd", "yard", "yards"],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 0.9144, "m")),
    },
    ForeignUnit {
        spellings: &["mi", "mile", "miles"],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 1.609344, "km")),
    },
    ForeignUnit {
        spellings: &["nmi"],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 1.852, "km")),
    },
    ForeignUnit {
        spellings: &[
            "mm",
            "millimeter",
            "millimeters",
            "millimetre",
            "millimetres",
        ],
        quantity: "a distance",
        write_as: Some((Unit::METRE, 0.1, "cm")),
    },
    ForeignUnit {
        spellings: &["kn", "kt", "kts", "knot", "knots"],
        quantity: "a speed",
        write_as: Some((Unit::METRE_PER_SECOND, 1.852, "km/h")),
    },
    ForeignUnit {
        spellings: &["fps"],
        quantity: "a speed",
        write_as: Some((Unit::METRE_PER_SECOND, 0.3048, "m/s")),
    },
    ForeignUnit {
        spellings: &["min", "mins", "minute", "minutes"],
        quantity: "a time",
        write_as: Some((Unit::SECOND, 60.0, "s")),
    },
    ForeignUnit {
        spellings: &["day", "days"],
        quantity: "a time",
        write_as: Some((Unit::SECOND, 24.0, "h")),
    },
    ForeignUnit {
        spellings: &["us", "microsecond", "microseconds"],
        quantity: "a time",
        write_as: Some((Unit::SECOND, 0.001, "ms")),
    },
    ForeignUnit {
        spellings: &["Hz", "hz", "hertz"],
        quantity: "a rate per second",
        write_as: Some((Unit::new(0, -1, 0), 1.0, "/s")),
    },
    ForeignUnit {
        spellings: &["rpm"],
        quantity: "an angular rate",
        write_as: Some((Unit::new(0, -1, 1), 6.0, "deg/s")),
    },
    ForeignUnit {
        spellings: &["mrad"],
        quantity: "an angle",
        write_as: Some((Unit::RADIAN, 0.001, "rad")),
    },
    ForeignUnit {
        spellings: &["rev", "turn", "turns"],
        quantity: "an angle",
        write_as: Some((Unit::RADIAN, 360.0, "deg")),
    },
    ForeignUnit {
        spellings: &["percent", "pct"],
        quantity: "a fraction",
        write_as: Some((Unit::DIMENSIONLESS, 0.01, "")),
    },
    ForeignUnit {
        spellings: &[
            "kg",
            "gram",
            "grams",
            "gramme",
            "kilogram",
            "kilograms",
            "mg",
            "t",
            "tonne",
            "tonnes",
            "ton",
            "tons",
            "lb",
            "lbs",
            "pound",
            "pounds",
        ],
        quantity: "a mass",
        write_as: None,
    },
    ForeignUnit {
        spellings: &["N", "kN", "newton", "newtons"],
        quantity: "a force",
        write_as: None,
    },
    ForeignUnit {
        spellings: &["J", "kJ", "Wh", "kWh", "joule", "joules"],
        quantity: "an energy",
        write_as: None,
    },
    ForeignUnit {
        spellings: &["W", "kW", "hp", "watt", "watts"],
        quantity: "a power",
        write_as: None,
    },
    ForeignUnit {
        spellings: &[
            "K",
            "C",
            "F",
            "degC",
            "degF",
            "kelvin",
            "celsius",
            "fahrenheit",
        ],
        quantity: "a temperature",
        write_as: None,
    },
    ForeignUnit {
        spellings: &["Pa", "kPa", "bar", "psi"],
        quantity: "a pressure",
        write_as: None,
    },
];

/// The foreign unit spelled `word` (as written first, so `N` is a force, then lower case).
pub(crate) fn foreign_unit(word: &str) -> Option<&'static ForeignUnit> {
    let exact = FOREIGN_UNITS.iter().find(|f| f.spellings.contains(&word));
    exact.or_else(|| {
        let lower = word.to_ascii_lowercase();
        FOREIGN_UNITS
            .iter()
            .find(|f| f.spellings.iter().any(|s| s.to_ascii_lowercase() == lower))
    })
}

/// Common spellings that are not unit words (lower case), and what to write instead.
pub(crate) const UNIT_ALIASES: &[(&[&str], &str)] = &[
    (&["meter", "meters", "metre", "metres", "mtr"], "m"),
    (
        &["kilometer", "kilometers", "kilometre", "kilometres"],
        "km",
    ),
    (&["sec", "secs", "second", "seconds"], "s"),
    (&["msec", "millisecond", "milliseconds"], "ms"),
    (&["hr", "hrs", "hour", "hours"], "h"),
    (&["kph", "kmh", "kmph"], "km/h"),
    (&["mps"], "m/s"),
    (&["degree", "degrees", "degs", "°"], "deg"),
    (&["radian", "radians", "rads"], "rad"),
    (
        &["centimeter", "centimeters", "centimetre", "centimetres"],
        "cm",
    ),
    (&["mile_per_hour", "miles_per_hour"], "mph"),
    (&["gs", "gee", "gees", "gravity"], "g"),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> ParsedUnit {
        parse_unit(text).expect("valid unit")
    }

    #[test]
    fn parses_the_units_of_the_language() {
        assert_eq!(p("m").unit, Unit::METRE);
        assert_eq!(p("m/s").unit, Unit::METRE_PER_SECOND);
        assert_eq!(p("m/s^2").unit, Unit::METRE_PER_SECOND_SQUARED);
        assert_eq!(p("m/s²").unit, Unit::METRE_PER_SECOND_SQUARED);
        assert_eq!(p("m/s/s").unit, Unit::METRE_PER_SECOND_SQUARED);
        assert_eq!(p("1/m").unit, Unit::METRE.inverse());
        assert_eq!(p("/s").unit, Unit::SECOND.inverse());
        // km/h to m/s: 1 km/h = 1/3.6 m/s exactly (tolerance: one ulp-scale 1e-15).
        assert!((p("km/h").scale - 1.0 / 3.6).abs() < 1e-15);
        assert!((p("km/h").scale - reasonable_base::geom::kmh_to_mps(1.0)).abs() < 1e-15);
        assert!((p("deg").scale - PI / 180.0).abs() < 1e-15);
        assert!((p("ms").scale - 1e-3).abs() < 1e-18);
    }

    #[test]
    fn unknown_units_get_a_suggestion() {
        let e = parse_unit("meters").expect_err("unknown");
        assert_eq!((e.start, e.end), (0, 6));
        assert!(e.hint.as_deref().unwrap_or("").starts_with("write `m`"));
        let e = parse_unit("m/sec").expect_err("unknown");
        assert_eq!((e.start, e.end), (2, 5));
    }

    #[test]
    fn centimetres_miles_per_hour_and_gravity() {
        assert_eq!(p("cm").unit, Unit::METRE);
        assert!((p("cm").scale - 0.01).abs() < 1e-18);
        // 1 mph = 0.44704 m/s exactly (tolerance: rounding of 1609.344 / 3600).
        assert_eq!(p("mph").unit, Unit::METRE_PER_SECOND);
        assert!((p("mph").scale - 0.44704).abs() < 1e-15);
        assert_eq!(p("g").unit, Unit::METRE_PER_SECOND_SQUARED);
        assert_eq!(p("g").scale, 9.80665);
        // They combine like the others: cm/s², g/s (a jerk).
        assert_eq!(p("cm/s^2").unit, Unit::METRE_PER_SECOND_SQUARED);
        assert_eq!(p("g/s").unit, Unit::new(1, -3, 0));
    }

    fn hint(text: &str) -> String {
        parse_unit(text)
            .expect_err("unknown")
            .hint
            .unwrap_or_default()
    }

    #[test]
    fn foreign_units_are_told_in_the_same_dimension() {
        assert!(
            hint("ft").starts_with("write it in m (1 ft = 0.3048 m)"),
            "{}",
            hint("ft")
        );
        assert!(hint("min").starts_with("write it in s (1 min = 60 s)"));
        assert!(hint("knots").starts_with("write it in km/h (1 kn = 1.852 km/h)"));
        assert!(hint("kg").contains("is a mass, which the language cannot express"));
        assert!(hint("N").contains("a force"));
        assert!(hint("percent").starts_with("write it as a plain number (1 percent = 0.01)"));
        // Every suggested unit is a unit of the language with the foreign unit's dimension.
        for f in FOREIGN_UNITS {
            if let Some((dim, factor, unit)) = f.write_as {
                let written = if unit.is_empty() {
                    Unit::DIMENSIONLESS
                } else {
                    p(unit).unit
                };
                assert_eq!(written, dim, "{:?}", f.spellings);
                assert!(factor > 0.0);
            }
            for s in f.spellings {
                assert!(!is_unit_word(s), "{s} is a unit word");
            }
        }
    }

    #[test]
    fn no_look_alike_of_another_dimension_is_suggested() {
        // Short words get no spelling guess, only the grouped list.
        for word in ["q", "xs", "hm", "gg", "kmm"] {
            let h = hint(word);
            assert!(
                h.starts_with("known units: distance m, km, cm; time s, ms, h"),
                "{word}: {h}"
            );
        }
        // Long misspellings are guessed among spellings of a known dimension.
        assert!(hint("secnds").starts_with("did you mean `seconds`? If so, write `s`"));
        assert!(
            hint("kilogramm").contains("a mass"),
            "{}",
            hint("kilogramm")
        );
        assert!(hint("MPH").starts_with("write `mph`"));
    }

    #[test]
    fn displays_si_symbols() {
        assert_eq!(Unit::METRE_PER_SECOND_SQUARED.to_string(), "m/s²");
        assert_eq!(Unit::SECOND.inverse().to_string(), "1/s");
        assert_eq!(Unit::DIMENSIONLESS.to_string(), "1");
        assert_eq!(Unit::new(2, 0, 0).to_string(), "m²");
        assert_eq!(Unit::new(0, -1, 1).to_string(), "rad/s");
    }

    #[test]
    fn numbers_for_people() {
        assert_eq!(format_number(11.78, None), "11.8");
        assert_eq!(format_number(12.0, None), "12");
        assert_eq!(format_number(10.0, None), "10");
        assert_eq!(format_number(0.2, None), "0.2");
        assert_eq!(format_number(1.3889, None), "1.39");
        assert_eq!(format_number(0.0, None), "0");
        assert_eq!(format_number(-0.0001, Some(2)), "0.00");
        assert_eq!(format_number(123.6, None), "124");
        assert_eq!(format_number(f64::NAN, None), "unknown");
        assert_eq!(format_quantity(11.78, Unit::SECOND), "11.8 s");
    }
}
