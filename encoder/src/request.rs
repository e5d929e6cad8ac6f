//! [`EncodeRequest`]: every encode option a user can set, by name, with its default — the one
//! definition that the command line's flags, the service's query string and the Python
//! keywords are parsed into, checked by, and resolved from to [`EncodeOptions`].
//!
//! Each front end hands over `(name, text)` pairs ([`EncodeRequest::from_pairs`]): clap's
//! values, the query string's, or the Python keywords' values written as text. So a bad value
//! gets the same message everywhere, the option named as that front end spells it
//! ([`Spelling`]). The front ends list the options from [`EncodeRequest::OPTIONS`], so a new
//! option is a field, a line of [`EncodeRequest::OPTIONS`] and a line of
//! [`EncodeRequest::options`], here only.
//!
//! ```
//! use crb_encoder::request::EncodeRequest;
//! let request = EncodeRequest::from_pairs([("eps_rel", "0.001"), ("block_frames", "8")]).unwrap();
//! request.validate().unwrap();
//! let err = EncodeRequest::from_pairs([("eps", "0.01"), ("profile", "fast")]).unwrap_err();
//! assert_eq!(err.to_string(), "profile must be 'default' or 'paper', not \"fast\"");
//! ```

use serde::{Deserialize, Serialize};

use crate::context::MAX_EPS;
use crate::error::EncodeError;
use crate::{BackendChoice, EncodeOptions, Profile, Scene};

/// What a user asks of an encode. Fields left `None` take [`EncodeOptions::default`]'s value;
/// exactly one of `eps` and `eps_rel` must be given. Serialised (the service's job records) with
/// the names and values a user writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EncodeRequest {
    /// Largest distance of any decoded node from the input at any frame, scene units.
    pub eps: Option<f64>,
    /// The bound as a fraction of the scene's bounding-box diagonal (over all frames).
    pub eps_rel: Option<f64>,
    /// Encoding profile.
    #[serde(with = "named")]
    pub profile: Profile,
    /// Hardware for the heavy stages.
    #[serde(with = "named")]
    pub backend: BackendChoice,
    /// Low-memory mode: on, off, or `None` for by the scene's size.
    #[serde(with = "named")]
    pub low_memory: Option<bool>,
    /// KD-tree leaf size k.
    pub leaf_size: Option<usize>,
    /// Cells per axis of the SRB-combination grid.
    pub grid: Option<usize>,
    /// Frames of the longest streamed block.
    pub block_frames: Option<u32>,
    /// Frames of the first streamed block.
    pub first_block_frames: Option<u32>,
    /// Name of the scene unit stored in the file.
    pub units: Option<String>,
}

impl Default for EncodeRequest {
    fn default() -> EncodeRequest {
        let d = EncodeOptions::default();
        EncodeRequest {
            eps: None,
            eps_rel: None,
            profile: d.profile,
            backend: d.backend,
            low_memory: d.low_memory,
            leaf_size: None,
            grid: None,
            block_frames: None,
            first_block_frames: None,
            units: None,
        }
    }
}

/// What an option's value is: for usage text and the service's OpenAPI document.
#[derive(Clone, Copy, Debug)]
#[non_exhaustive]
pub enum ValueKind {
    /// A real number.
    Number,
    /// A whole number, at least 1.
    Count,
    /// One of a fixed set of names, as [`RequestOption::choices`] lists them.
    Choice,
    /// Any text.
    Text,
}

/// One option of an [`EncodeRequest`], as the front ends list it.
pub struct RequestOption {
    /// The name in [`Spelling::Keyword`]; the command line's flag is its [`Spelling::Flag`].
    pub name: &'static str,
    /// Placeholder of the value in usage text.
    pub value_name: &'static str,
    /// What the value is.
    pub kind: ValueKind,
    /// What the option does, in a sentence or two that suit every front end.
    pub help: &'static str,
    choices: fn() -> Vec<&'static str>,
    default: fn(&EncodeOptions) -> Option<String>,
    set: fn(&mut EncodeRequest, &str) -> Result<(), RequestError>,
}

impl RequestOption {
    /// The names a [`ValueKind::Choice`] takes (empty for the other kinds).
    pub fn choices(&self) -> Vec<&'static str> {
        (self.choices)()
    }

    /// The default as the option's text, or `None` for an option without one (`eps`, `eps_rel`).
    pub fn default_value(&self) -> Option<String> {
        (self.default)(&EncodeOptions::default())
    }

    /// The option's name as a front end writes it.
    pub fn spelled(&self, spelling: Spelling) -> String {
        spelling.name(self.name)
    }
}

fn no_choices() -> Vec<&'static str> {
    Vec::new()
}

impl EncodeRequest {
    /// Every option, in the order usage text lists them.
    pub const OPTIONS: &'static [RequestOption] = &[
        RequestOption {
            name: "eps",
            value_name: "E",
            kind: ValueKind::Number,
            help: "Maximum distance of any decoded node from the input at any frame, in scene units. This or eps_rel is required.",
            choices: no_choices,
            default: |_| None,
            set: |r, v| {
                r.eps = Some(number("eps", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "eps_rel",
            value_name: "R",
            kind: ValueKind::Number,
            help: "The error bound as a fraction of the bounding-box diagonal (over all frames), instead of eps.",
            choices: no_choices,
            default: |_| None,
            set: |r, v| {
                r.eps_rel = Some(number("eps_rel", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "profile",
            value_name: "PROFILE",
            kind: ValueKind::Choice,
            help: "Encoding profile: default (quantised, predicted, entropy coded) or paper (what Ma et al. 2014 store: raw floats, for comparison).",
            choices: names::<Profile>,
            default: |d| Some(name_of(d.profile).into()),
            set: |r, v| {
                r.profile = choice("profile", v)?;
                Ok(())
            },
        },
        RequestOption {
            name: "backend",
            value_name: "BACKEND",
            kind: ValueKind::Choice,
            help: "Hardware for the heavy stages: cpu, gpu (fails without an adapter), or auto (a hardware GPU when one is found and the scene is large enough to pay for the transfers).",
            choices: names::<BackendChoice>,
            default: |d| Some(name_of(d.backend).into()),
            set: |r, v| {
                r.backend = choice("backend", v)?;
                Ok(())
            },
        },
        RequestOption {
            name: "low_memory",
            value_name: "MODE",
            kind: ValueKind::Choice,
            help: "Trade some encode time for memory; the file is the same. auto: on for scenes of 256 MiB of positions and more.",
            choices: names::<Option<bool>>,
            default: |d| Some(name_of(d.low_memory).into()),
            set: |r, v| {
                r.low_memory = choice("low_memory", v)?;
                Ok(())
            },
        },
        RequestOption {
            name: "leaf_size",
            value_name: "K",
            kind: ValueKind::Count,
            help: "KD-tree leaf size k.",
            choices: no_choices,
            default: |d| Some(d.leaf_size.to_string()),
            set: |r, v| {
                r.leaf_size = Some(count("leaf_size", "a whole number", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "grid",
            value_name: "N",
            kind: ValueKind::Count,
            help: "Cells per axis of the SRB-combination grid.",
            choices: no_choices,
            default: |d| Some(d.grid.to_string()),
            set: |r, v| {
                r.grid = Some(count("grid", "a whole number", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "block_frames",
            value_name: "N",
            kind: ValueKind::Count,
            help: "Frames of the longest streamed block.",
            choices: no_choices,
            default: |d| Some(d.block_frames.to_string()),
            set: |r, v| {
                r.block_frames = Some(count("block_frames", "a frame count", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "first_block_frames",
            value_name: "N",
            kind: ValueKind::Count,
            help: "Frames of the first streamed block, at most block_frames; the blocks after it double up to block_frames (a short first block shows sooner; set it to block_frames for equal blocks).",
            choices: no_choices,
            default: |d| Some(d.first_block_frames.to_string()),
            set: |r, v| {
                r.first_block_frames = Some(count("first_block_frames", "a frame count", v)?);
                Ok(())
            },
        },
        RequestOption {
            name: "units",
            value_name: "NAME",
            kind: ValueKind::Text,
            help: "Unit name stored in the file (UTF-8, at most 32 bytes).",
            choices: no_choices,
            default: |d| Some(d.units.clone()),
            set: |r, v| {
                r.units = Some(v.to_string());
                Ok(())
            },
        },
    ];

    /// The request of these `(name, text)` pairs, each parsed as [`set`](Self::set) does, the
    /// later of two with one name winning. Checks only each value's form: see
    /// [`validate`](Self::validate).
    pub fn from_pairs<K: AsRef<str>, V: AsRef<str>>(pairs: impl IntoIterator<Item = (K, V)>) -> Result<EncodeRequest, RequestError> {
        let mut request = EncodeRequest::default();
        for (name, value) in pairs {
            request.set(name.as_ref(), value.as_ref())?;
        }
        Ok(request)
    }

    /// Sets option `name` ([`Spelling::Keyword`]) from its text.
    pub fn set(&mut self, name: &str, value: &str) -> Result<(), RequestError> {
        let option = EncodeRequest::OPTIONS.iter().find(|o| o.name == name).ok_or_else(|| RequestError::UnknownOption(name.to_string()))?;
        (option.set)(self, value)
    }

    /// Checks everything that needs no scene: one of `eps` and `eps_rel`, each value in range
    /// and the options together (the first block no longer than the longest). What passes here
    /// fails [`options`](Self::options) only where `eps_rel` times the scene's diagonal does.
    pub fn validate(&self) -> Result<(), RequestError> {
        // A relative bound becomes an ε once the scene is known; any valid one stands in here.
        let eps = match self.bound()? {
            Bound::Absolute(eps) => eps,
            Bound::Relative(_) => 1.0,
        };
        self.checked(eps).map(drop)
    }

    /// The encoder's options for `scene`: `eps`, or `eps_rel` times the scene's bounding-box
    /// diagonal, and the rest as given or by default; checked as the encoder checks them.
    pub fn options(&self, scene: &Scene) -> Result<EncodeOptions, RequestError> {
        let eps = match self.bound()? {
            Bound::Absolute(eps) => eps,
            Bound::Relative(rel) => rel * scene.diagonal(),
        };
        self.checked(eps)
    }

    fn bound(&self) -> Result<Bound, RequestError> {
        match (self.eps, self.eps_rel) {
            (Some(eps), None) => Ok(Bound::Absolute(eps)),
            (None, Some(rel)) if rel > 0.0 && rel.is_finite() => Ok(Bound::Relative(rel)),
            (None, Some(rel)) => Err(RequestError::Invalid { option: "eps_rel", expected: "a positive number".into(), value: rel.to_string() }),
            _ => Err(RequestError::ErrorBound),
        }
    }

    fn checked(&self, eps: f64) -> Result<EncodeOptions, RequestError> {
        let d = EncodeOptions::default();
        let opts = EncodeOptions {
            eps,
            profile: self.profile,
            backend: self.backend,
            low_memory: self.low_memory,
            leaf_size: self.leaf_size.unwrap_or(d.leaf_size),
            grid: self.grid.unwrap_or(d.grid),
            block_frames: self.block_frames.unwrap_or(d.block_frames),
            first_block_frames: self.first_block_frames.unwrap_or(d.first_block_frames),
            units: self.units.clone().unwrap_or(d.units),
            ..EncodeOptions::default()
        };
        opts.check().map_err(RequestError::Options)?;
        // `Context::new` refuses it too, after the scene is read: the service says so before
        // it takes the upload.
        if eps > MAX_EPS {
            return Err(RequestError::Options(EncodeError::EpsilonTooLarge { eps, max_eps: MAX_EPS }));
        }
        Ok(opts)
    }
}

/// How the error bound is given.
enum Bound {
    Absolute(f64),
    Relative(f64),
}

/// How a front end writes an option's name in its messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spelling {
    /// `eps_rel`, `eps_rel=R`: the service's query string and the Python keywords.
    Keyword,
    /// `--eps-rel`, `--eps-rel R`: the command line.
    Flag,
}

impl Spelling {
    /// Option `name` (a [`RequestOption::name`]) as this front end writes it.
    pub fn name(self, name: &str) -> String {
        match self {
            Spelling::Keyword => name.to_string(),
            Spelling::Flag => format!("--{}", name.replace('_', "-")),
        }
    }

    /// Option `name` with a value placeholder: `eps=E` or `--eps E`.
    fn with_value(self, name: &str, value: &str) -> String {
        match self {
            Spelling::Keyword => format!("{name}={value}"),
            Spelling::Flag => format!("{} {value}", self.name(name)),
        }
    }
}

/// Why a request was refused: always the caller's fault. [`Display`](std::fmt::Display) names
/// options in [`Spelling::Keyword`]; [`message`](Self::message) in either spelling.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RequestError {
    /// No option has this name.
    #[error("{}", self.message(Spelling::Keyword))]
    UnknownOption(String),
    /// A value of the wrong form or out of range.
    #[error("{}", self.message(Spelling::Keyword))]
    Invalid {
        /// The option's [`RequestOption::name`].
        option: &'static str,
        /// What it takes, in words.
        expected: String,
        /// What was given.
        value: String,
    },
    /// Neither or both of `eps` and `eps_rel`.
    #[error("{}", self.message(Spelling::Keyword))]
    ErrorBound,
    /// What the encoder refuses of the options together ([`EncodeError::InvalidOptions`], or
    /// [`EncodeError::EpsilonTooLarge`]); its messages name no option.
    #[error(transparent)]
    Options(EncodeError),
}

impl RequestError {
    /// The message, naming options as `spelling` writes them.
    pub fn message(&self, spelling: Spelling) -> String {
        match self {
            RequestError::UnknownOption(name) => {
                let known: Vec<String> = EncodeRequest::OPTIONS.iter().map(|o| o.spelled(spelling)).collect();
                format!("unknown option {name:?}; the options are {}", known.join(", "))
            }
            RequestError::Invalid { option, expected, value } => {
                // Numbers as given; other text quoted, so that an empty or odd value shows.
                let shown = if value.trim().parse::<f64>().is_ok() { value.clone() } else { format!("{value:?}") };
                format!("{} must be {expected}, not {shown}", spelling.name(option))
            }
            RequestError::ErrorBound => format!(
                "give exactly one of {} (scene units) and {} (a fraction of the bounding-box diagonal)",
                spelling.with_value("eps", "E"),
                spelling.with_value("eps_rel", "R")
            ),
            RequestError::Options(e) => e.to_string(),
        }
    }
}

fn number(option: &'static str, text: &str) -> Result<f64, RequestError> {
    text.trim().parse().map_err(|_| RequestError::Invalid { option, expected: "a number".into(), value: text.into() })
}

/// A whole number that fits `T`. Zero parses: the encoder's checks say why it is refused.
fn count<T: Count>(option: &'static str, noun: &str, text: &str) -> Result<T, RequestError> {
    let invalid = || RequestError::Invalid { option, expected: format!("{noun} from 1 to {}", T::MAX), value: text.into() };
    let n: u128 = text.trim().parse().map_err(|_| invalid())?;
    T::try_from(n).map_err(|_| invalid())
}

/// A type of counts, with its largest value for messages.
trait Count: TryFrom<u128> {
    const MAX: u128;
}

impl Count for u32 {
    const MAX: u128 = u32::MAX as u128;
}

impl Count for usize {
    const MAX: u128 = usize::MAX as u128;
}

/// A value named from a fixed set, with the names every front end uses.
trait Named: Copy + PartialEq + Sized + 'static {
    /// Every value and its name.
    const ALL: &'static [(&'static str, Self)];
}

impl Named for Profile {
    const ALL: &'static [(&'static str, Profile)] = &[("default", Profile::Default), ("paper", Profile::Paper)];
}

impl Named for BackendChoice {
    const ALL: &'static [(&'static str, BackendChoice)] = &[("cpu", BackendChoice::Cpu), ("gpu", BackendChoice::Gpu), ("auto", BackendChoice::Auto)];
}

/// Low-memory mode.
impl Named for Option<bool> {
    const ALL: &'static [(&'static str, Option<bool>)] = &[("on", Some(true)), ("off", Some(false)), ("auto", None)];
}

fn names<T: Named>() -> Vec<&'static str> {
    T::ALL.iter().map(|(name, _)| *name).collect()
}

fn name_of<T: Named>(value: T) -> &'static str {
    T::ALL.iter().find(|(_, v)| *v == value).map(|(name, _)| *name).expect("every value is named")
}

fn choice<T: Named>(option: &'static str, text: &str) -> Result<T, RequestError> {
    T::ALL.iter().find(|(name, _)| *name == text).map(|(_, v)| *v).ok_or_else(|| {
        let quoted: Vec<String> = names::<T>().iter().map(|n| format!("'{n}'")).collect();
        let (last, rest) = quoted.split_last().expect("choices are never empty");
        RequestError::Invalid { option, expected: format!("{} or {last}", rest.join(", ")), value: text.into() }
    })
}

/// Serde of a [`Named`] value by its name.
mod named {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: super::Named, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(super::name_of(*value))
    }

    pub fn deserialize<'de, T: super::Named, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        let text = String::deserialize(d)?;
        super::choice("value", &text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(pairs: &[(&str, &str)]) -> String {
        match EncodeRequest::from_pairs(pairs.iter().copied()).and_then(|r| r.validate()) {
            Err(e) => e.to_string(),
            Ok(()) => panic!("{pairs:?} was accepted"),
        }
    }

    #[test]
    fn the_defaults_are_the_encoders_whether_left_out_or_written_out() {
        let scene = crate::procedural::demo_scene();
        let written: Vec<(&str, String)> = EncodeRequest::OPTIONS.iter().filter_map(|o| Some((o.name, o.default_value()?))).collect();
        let d = EncodeOptions::default();
        for request in [EncodeRequest::default(), EncodeRequest::from_pairs(written).unwrap()] {
            let o = EncodeRequest { eps: Some(0.01), ..request }.options(&scene).unwrap();
            assert_eq!(
                (o.profile, o.backend, o.low_memory, o.leaf_size, o.grid, o.block_frames, o.first_block_frames, &o.units),
                (d.profile, d.backend, d.low_memory, d.leaf_size, d.grid, d.block_frames, d.first_block_frames, &d.units)
            );
        }
    }

    #[test]
    fn eps_rel_is_a_fraction_of_the_bounding_box_diagonal() {
        let scene = crate::procedural::demo_scene();
        let opts = EncodeRequest::from_pairs([("eps_rel", "0.001")]).unwrap().options(&scene).unwrap();
        assert_eq!(opts.eps, 0.001 * scene.diagonal());
    }

    #[test]
    fn bad_values_name_their_option_in_the_front_ends_spelling() {
        assert_eq!(refused(&[("eps", "0.01"), ("block_frames", "-1")]), "block_frames must be a frame count from 1 to 4294967295, not -1");
        assert_eq!(refused(&[("eps", "abc")]), "eps must be a number, not \"abc\"");
        assert_eq!(refused(&[("eps", "0.01"), ("backend", "tpu")]), "backend must be 'cpu', 'gpu' or 'auto', not \"tpu\"");
        assert_eq!(refused(&[("eps_rel", "-1")]), "eps_rel must be a positive number, not -1");
        assert_eq!(refused(&[("eps", "-0.5")]), "the error bound must be a positive number, not -0.5");
        assert_eq!(refused(&[("eps", "1e39")]), "error bound 1e39 is too large: coordinates are float32, so the largest bound allowed is 3.402823e38");
        assert!(refused(&[("eps", "0.01"), ("eps_rel", "0.01")]).starts_with("give exactly one of eps=E (scene units) and eps_rel=R"));
        let e = EncodeRequest::from_pairs([("first_block_frames", "x")]).unwrap_err();
        assert_eq!(e.message(Spelling::Flag), "--first-block-frames must be a frame count from 1 to 4294967295, not \"x\"");
        assert!(RequestError::ErrorBound.message(Spelling::Flag).contains("--eps E (scene units) and --eps-rel R"));
        assert!(refused(&[("blok_frames", "4")]).starts_with("unknown option \"blok_frames\"; the options are eps, eps_rel, profile"));
    }

    #[test]
    fn a_request_round_trips_through_json_and_old_records_read() {
        let r = EncodeRequest::from_pairs([("eps", "0.01"), ("profile", "paper"), ("low_memory", "on"), ("block_frames", "4")]).unwrap();
        assert_eq!(serde_json::from_str::<EncodeRequest>(&serde_json::to_string(&r).unwrap()).unwrap(), r);
        let old = r#"{"eps": null, "eps_rel": 0.002, "profile": "default", "block_frames": null, "backend": "cpu"}"#;
        let old: EncodeRequest = serde_json::from_str(old).unwrap();
        assert_eq!(old, EncodeRequest { eps_rel: Some(0.002), backend: BackendChoice::Cpu, ..EncodeRequest::default() });
    }
}
