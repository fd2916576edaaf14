//! Conversions between Python values and the core's: indices, policies, behaviours, arrays,
//! the learner settings (keyword arguments) and JSON.

use ibps::{AgentNoise, Behaviour, Policy, Settings, Strategy};
use numpy::PyArray1;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::errors::{core_error, value_error};

/// The behaviour `ask()` returns for the first demonstration: act uniformly at random.
pub(crate) const UNIFORM_RANDOM: &str = "random";

/// A Python integer sequence (list, tuple, numpy integer array) as indices.
pub(crate) fn indices(what: &str, values: Vec<i64>) -> PyResult<Vec<usize>> {
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            usize::try_from(v).map_err(|_| value_error(format!("{what}[{i}]: {v} is negative")))
        })
        .collect()
}

/// A policy given from Python, checked against the model.
pub(crate) fn policy_from(mdp: &ibps::Mdp, actions: Vec<i64>) -> PyResult<Policy> {
    let p = Policy(indices("policy", actions)?);
    p.check(mdp).map_err(core_error)?;
    Ok(p)
}

/// A behaviour given from Python: `None` or `"random"` for the uniformly random one, otherwise a
/// policy (one action per state).
pub(crate) fn behaviour_from(mdp: &ibps::Mdp, b: Option<&Bound<'_, PyAny>>) -> PyResult<Behaviour> {
    let Some(b) = b else {
        return Ok(Behaviour::UniformRandom);
    };
    if let Ok(s) = b.cast::<PyString>() {
        let s = s.to_cow()?;
        return if s == UNIFORM_RANDOM {
            Ok(Behaviour::UniformRandom)
        } else {
            Err(value_error(format!(
                "unknown behaviour `{s}`; expected \"{UNIFORM_RANDOM}\", None or a policy (one action per state)"
            )))
        };
    }
    let actions: Vec<i64> = b.extract().map_err(|_| {
        PyTypeError::new_err(
            "a behaviour is \"random\", None or a policy: a sequence of integer actions, one per state",
        )
    })?;
    Ok(Behaviour::Policy(policy_from(mdp, actions)?))
}

pub(crate) fn behaviour_to_py<'py>(py: Python<'py>, b: Behaviour) -> PyResult<Bound<'py, PyAny>> {
    Ok(match b {
        Behaviour::UniformRandom => PyString::new(py, UNIFORM_RANDOM).into_any(),
        Behaviour::Policy(p) => policy_to_py(py, &p).into_any(),
    })
}

pub(crate) fn policy_to_py<'py>(py: Python<'py>, p: &Policy) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_vec(py, p.0.iter().map(|&a| a as i64).collect())
}

pub(crate) fn floats_to_py<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

/// A Python scalar as JSON, for a setting whose default has the JSON type `like`.
pub(crate) fn json_setting(
    name: &str,
    v: &Bound<'_, PyAny>,
    like: &serde_json::Value,
) -> PyResult<serde_json::Value> {
    use serde_json::Value;
    let wrong = |want: &str| {
        PyTypeError::new_err(format!(
            "setting `{name}` must be {want}, got {}",
            v.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "another type".into())
        ))
    };
    if v.is_none() && matches!(like, Value::Array(_)) {
        return Ok(Value::Null);
    }
    Ok(match like {
        Value::Array(_) => {
            let xs: Vec<f64> = v
                .extract()
                .map_err(|_| wrong("None or a sequence of numbers"))?;
            if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                return Err(value_error(format!(
                    "invalid setting `{name}`: {x} is not finite"
                )));
            }
            Value::from(xs)
        }
        Value::Bool(_) => Value::Bool(v.extract::<bool>().map_err(|_| wrong("a bool"))?),
        Value::Number(n) if n.is_u64() => {
            if v.extract::<bool>().is_ok() && v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(wrong("an integer"));
            }
            let x: i64 = v.extract().map_err(|_| wrong("an integer"))?;
            let x = u64::try_from(x)
                .map_err(|_| value_error(format!("invalid setting `{name}`: {x} is negative")))?;
            Value::from(x)
        }
        Value::Number(_) => {
            let x: f64 = v.extract().map_err(|_| wrong("a number"))?;
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| {
                    value_error(format!("invalid setting `{name}`: {x} is not finite"))
                })?
        }
        _ => Value::String(v.extract::<String>().map_err(|_| wrong("a string"))?),
    })
}

/// Every setting's serde form, optional ones included (they are left out of a default
/// serialisation): the names the keywords may take, and the JSON type each expects.
pub(crate) fn setting_shapes() -> serde_json::Map<String, serde_json::Value> {
    let full = Settings {
        competence_prior: Some(ibps::noise::DEFAULT_COMPETENCE_PRIOR),
        cant_tell: 0.5,
        sampler: ibps::Sampler::Lanes,
        proposal: ibps::Proposal::Adaptive,
        ..Settings::default()
    };
    match serde_json::to_value(full).expect("settings serialise") {
        serde_json::Value::Object(m) => m,
        _ => unreachable!("Settings serialises as an object"),
    }
}

/// The learner settings named by keyword arguments, over the paper's defaults, validated.
///
/// The keywords are the fields of [`ibps::Settings`]: `agent_noise` (`"MODEL[:PARAM]"` or
/// `"MODEL:learn"`, as on the command line), `strategy` (its command-line name), the numbers,
/// `competence_prior` (`None` or `[lo, hi]`), and `rejuvenate` / `normalize` (the CLI's
/// `--no-rejuvenate` / `--no-normalize`).
pub(crate) fn settings_from(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Settings> {
    let defaults = serde_json::to_value(Settings::default()).expect("settings serialise");
    let serde_json::Value::Object(mut fields) = defaults else {
        unreachable!("Settings serialises as an object")
    };
    let shapes = setting_shapes();
    let mut agent_noise: Option<AgentNoise> = None;
    if let Some(kwargs) = kwargs {
        for (k, v) in kwargs.iter() {
            let name: String = k.extract()?;
            let Some(like) = shapes.get(&name) else {
                let known: Vec<&str> = shapes.keys().map(String::as_str).collect();
                return Err(PyTypeError::new_err(format!(
                    "unexpected keyword argument `{name}`; the learner settings are {}",
                    known.join(", ")
                )));
            };
            let value = match name.as_str() {
                "agent_noise" => {
                    let s: String = v.extract().map_err(|_| {
                        PyTypeError::new_err("agent_noise is a string MODEL, MODEL:PARAM or MODEL:learn, as in \"ridge-integrated:0.25\"")
                    })?;
                    let spec: AgentNoise = s.parse().map_err(core_error)?;
                    agent_noise = Some(spec);
                    serde_json::to_value(spec.noise).expect("noise serialises")
                }
                "strategy" => {
                    let s: String = v.extract().map_err(|_| {
                        PyTypeError::new_err("strategy is a string, as in \"eus\" or \"thompson\"")
                    })?;
                    let strategy: Strategy = s.parse().map_err(core_error)?;
                    serde_json::to_value(strategy).expect("strategy serialises")
                }
                _ => json_setting(&name, &v, like)?,
            };
            fields.insert(name, value);
        }
    }
    let mut settings: Settings = serde_json::from_value(serde_json::Value::Object(fields))
        .map_err(|e| value_error(format!("invalid settings: {e}")))?;
    if let Some(spec) = agent_noise
        && spec.learn
    {
        // As on the command line: `MODEL:learn` learns the parameter (an explicit prior range kept).
        settings.set_agent_noise(spec);
    }
    settings.validate().map_err(core_error)?;
    Ok(settings)
}

/// `json.loads` of each text.
pub(crate) fn json_loads<'py>(py: Python<'py>, texts: &[String]) -> PyResult<Bound<'py, PyList>> {
    let loads = py.import("json")?.getattr("loads")?;
    let items = texts
        .iter()
        .map(|t| loads.call1((t.as_str(),)))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

pub(crate) fn json_load<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.getattr("loads")?.call1((text,))
}
