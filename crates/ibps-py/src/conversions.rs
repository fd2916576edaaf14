//! Conversions between Python values and the core's: indices, policies, behaviours, arrays,
//! the learner settings (keyword arguments) and JSON.

use ibps::{
    AgentNoise, Behaviour, Noise, PartialSettings, Policy, Settings, Strategy, ValidSettings,
};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyInt, PyList, PyString};

use crate::errors::{Kind, core_error, error, type_error, value_error};

/// The longest demonstration horizon (and `horizon` of any call) accepted: a million steps. A
/// trajectory is held whole (8 bytes a step), and a learner samples several per candidate, so
/// a larger horizon would allocate gigabytes before doing anything useful.
pub(crate) const MAX_HORIZON: usize = 1_000_000;

/// Checks a `horizon` argument or setting against [`MAX_HORIZON`] (and against 0).
pub(crate) fn check_horizon(what: &str, horizon: usize) -> PyResult<()> {
    if horizon == 0 {
        return Err(error(
            Kind::Settings,
            format!("invalid setting `{what}`: must be at least 1, got 0"),
        ));
    }
    if horizon > MAX_HORIZON {
        return Err(error(
            Kind::Settings,
            format!(
                "invalid setting `{what}`: {horizon} is more than the {MAX_HORIZON} steps a \
                 demonstration may take"
            ),
        ));
    }
    Ok(())
}

/// A `horizon` argument given as a Python integer (negative ones included, for the message).
pub(crate) fn horizon_from(what: &str, horizon: i64) -> PyResult<usize> {
    let h = usize::try_from(horizon).map_err(|_| {
        error(
            Kind::Settings,
            format!("invalid setting `{what}`: must be at least 1, got {horizon}"),
        )
    })?;
    check_horizon(what, h)?;
    Ok(h)
}

/// A count or an index given as a Python integer: an `ibps.InvalidInputError` when negative.
pub(crate) fn count_from(what: &str, v: i64) -> PyResult<usize> {
    usize::try_from(v).map_err(|_| value_error(format!("{what} must not be negative, got {v}")))
}

/// A seed: a Python integer from 0 to 2**64 - 1 (numpy integers included), with a clear message
/// for anything else.
pub(crate) fn seed_from(what: &str, v: &Bound<'_, PyAny>) -> PyResult<u64> {
    if v.is_instance_of::<PyBool>() {
        return Err(type_error(format!("{what} must be an integer, got a bool")));
    }
    if let Ok(x) = v.extract::<u64>() {
        return Ok(x);
    }
    match v.call_method0("__index__") {
        Ok(i) if i.is_instance_of::<PyInt>() => Err(value_error(format!(
            "{what} must be an integer from 0 to 2**64 - 1, got {i}"
        ))),
        _ => Err(type_error(format!(
            "{what} must be an integer from 0 to 2**64 - 1, got {}",
            type_name(v)
        ))),
    }
}

/// The name of a value's type, for messages.
pub(crate) fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "another type".into())
}

/// A C-order multi-index as text: `[2]`, `[0, 3, 1]`.
fn index_text(mut flat: usize, shape: &[usize]) -> String {
    let mut idx = vec![0; shape.len()];
    for (k, &n) in shape.iter().enumerate().rev() {
        if n > 0 {
            idx[k] = flat % n;
            flat /= n;
        }
    }
    let parts: Vec<String> = idx.iter().map(usize::to_string).collect();
    format!("[{}]", parts.join(", "))
}

/// A value as a float array of `ndim` dimensions (anything `numpy.asarray` turns into numbers:
/// lists, tuples, arrays of any numeric dtype), in C order with its shape. The messages name
/// `what`, the shape wanted and, for NaN or an infinity, its index.
pub(crate) fn float_array(
    what: &str,
    v: &Bound<'_, PyAny>,
    ndim: usize,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = v.py();
    let np = py.import("numpy")?;
    let dims = match ndim {
        1 => "a 1-D array (one number per entry)".to_string(),
        n => format!("a {n}-D array"),
    };
    let array = np
        .getattr("asarray")?
        .call1((v, np.getattr("float64")?))
        .map_err(|e| {
            type_error(format!(
                "{what} must be {dims} of numbers, got {}: {e}",
                type_name(v)
            ))
        })?;
    let array = array
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| type_error(format!("{what} must be {dims} of numbers")))?;
    let shape = array.shape().to_vec();
    if shape.len() != ndim {
        return Err(value_error(format!(
            "{what} must be {dims}, got an array of shape {}",
            shape_text(&shape)
        )));
    }
    let data: Vec<f64> = array.readonly().as_array().iter().copied().collect();
    if let Some(i) = data.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{what}{}: {} is not finite",
            index_text(i, &shape),
            number_text(data[i])
        )));
    }
    Ok((data, shape))
}

/// A shape as Python prints it: `(3,)`, `(2, 25)`.
pub(crate) fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(usize::to_string).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// A float as Python writes it (`nan`, `inf`, `-inf` for the non-finite ones).
pub(crate) fn number_text(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        x.to_string()
    }
}

/// A float vector of length `len` (when given), finite.
pub(crate) fn float_vector(
    what: &str,
    v: &Bound<'_, PyAny>,
    len: Option<usize>,
) -> PyResult<Vec<f64>> {
    let (data, _) = float_array(what, v, 1)?;
    if let Some(n) = len
        && data.len() != n
    {
        return Err(value_error(format!(
            "{what} has length {}, expected {n} (the model's feature dimension)",
            data.len()
        )));
    }
    Ok(data)
}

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
    let d = Settings::default();
    let full = Settings {
        posterior: ibps::PosteriorConfig {
            competence_prior: Some(ibps::noise::DEFAULT_COMPETENCE_PRIOR),
            cant_tell: 0.5,
            lapse: 0.1,
            sampler: ibps::Sampler::Lanes,
            proposal: ibps::Proposal::Adaptive,
            rejuvenation: ibps::Rejuvenation::ResampleMove,
            moves: ibps::posterior::DEFAULT_MOVES + 1,
            ..d.posterior
        },
        select: ibps::SelectOptions {
            no_dead_ends: true,
            cant_tell_newer: true,
            feature_candidates: true,
            ..d.select
        },
        ..d
    };
    match serde_json::to_value(full).expect("settings serialise") {
        serde_json::Value::Object(m) => m,
        _ => unreachable!("Settings serialises as an object"),
    }
}

/// The learner settings named by keyword arguments, over the preset's (`preset=`, by default the
/// learner's defaults), validated.
///
/// The keywords are the fields of [`ibps::Settings`]: `agent_noise` (`"MODEL[:PARAM]"` or
/// `"MODEL:learn"`, as on the command line), `strategy` (its command-line name), the numbers,
/// `competence_prior` (`None` or `[lo, hi]`), and `rejuvenate` / `normalize` (the CLI's
/// `--no-rejuvenate` / `--no-normalize`).
/// The learner settings of the keywords over the preset's; a `cant_tell` not given is fitted to
/// the teacher ([`Settings::fit_default_cant_tell`]: `teacher_abstains` is false for the
/// simulated expert of `ibps.run`, which never says "can't tell").
pub(crate) fn settings_from(
    kwargs: Option<&Bound<'_, PyDict>>,
    teacher_abstains: bool,
) -> PyResult<ValidSettings> {
    // `preset="paper"` (or "default") picks the settings the other keywords override.
    let mut fields = serde_json::Map::new();
    if let Some(v) = kwargs.map(|k| k.get_item("preset")).transpose()?.flatten() {
        let name: String = v
            .extract()
            .map_err(|_| PyTypeError::new_err("preset is a string, \"paper\" or \"default\""))?;
        fields.insert("preset".into(), serde_json::Value::String(name));
    }
    let shapes = setting_shapes();
    if let Some(kwargs) = kwargs {
        for (k, v) in kwargs.iter() {
            let name: String = k.extract()?;
            if name == "preset" || (matches!(name.as_str(), "cant_tell" | "gamma") && v.is_none()) {
                // `cant_tell=None`, `gamma=None`: not given, fitted by `complete`.
                continue;
            }
            let Some(like) = shapes.get(&name) else {
                let known: Vec<&str> = shapes.keys().map(String::as_str).collect();
                return Err(PyTypeError::new_err(format!(
                    "unexpected keyword argument `{name}`; the learner settings are {}",
                    known.join(", ")
                )));
            };
            let value = match name.as_str() {
                "agent_noise" if v.is_instance_of::<PyDict>() => {
                    // The serde form (`{"model": ..., "param": ...}`), as in a results header.
                    let text: String = v
                        .py()
                        .import("json")?
                        .call_method1("dumps", (&v,))?
                        .extract()?;
                    let noise: Noise = serde_json::from_str(&text).map_err(|e| {
                        error(
                            Kind::Settings,
                            format!("invalid setting `agent_noise`: {e}"),
                        )
                    })?;
                    serde_json::to_value(noise).expect("noise serialises")
                }
                "agent_noise" => {
                    let s: String = v.extract().map_err(|_| {
                        PyTypeError::new_err("agent_noise is a string MODEL, MODEL:PARAM or MODEL:learn, as in \"ridge-integrated:0.25\"")
                    })?;
                    // Checked here for the error's class; `PartialSettings` reads the string.
                    s.parse::<AgentNoise>().map_err(core_error)?;
                    serde_json::Value::String(s)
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
    let given: PartialSettings = serde_json::from_value(serde_json::Value::Object(fields))
        .map_err(|e| value_error(format!("invalid settings: {e}")))?;
    // As on the command line: the preset's values for what is not given, then fitted
    // (`cant_tell` to the teacher, `gamma` to the horizon) and validated.
    let settings = given.complete(teacher_abstains).map_err(core_error)?;
    if let (Some(text), Some(kwargs)) = (given.discount_warning(&settings), kwargs) {
        // A `UserWarning`, as the command line warns on its standard error.
        let py = kwargs.py();
        let message = std::ffi::CString::new(text).map_err(|e| value_error(e.to_string()))?;
        let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
        PyErr::warn(py, category.as_any(), &message, 1)?;
    }
    check_horizon("horizon", settings.select.horizon)?;
    Ok(settings)
}

/// Every setting in the form the keywords take (`Learner(mdp, **settings_to_py(s))` builds the
/// same learner): `agent_noise` as `"MODEL[:PARAM]"`, the strategy, sampler, proposal and rejuvenation by
/// name, `competence_prior` as None or `[lo, hi]`, the numbers and flags as they are.
pub(crate) fn settings_to_py<'py>(py: Python<'py>, s: &Settings) -> PyResult<Bound<'py, PyAny>> {
    let serde_json::Value::Object(mut m) = serde_json::to_value(s).expect("settings serialise")
    else {
        unreachable!("Settings serialises as an object")
    };
    m.insert("agent_noise".into(), s.agent_noise.to_string().into());
    m.insert(
        "competence_prior".into(),
        serde_json::to_value(s.posterior.competence_prior).expect("a pair serialises"),
    );
    m.insert("cant_tell".into(), s.posterior.cant_tell.into());
    m.insert("lapse".into(), s.posterior.lapse.into());
    m.insert("no_dead_ends".into(), s.select.no_dead_ends.into());
    m.insert("cant_tell_newer".into(), s.select.cant_tell_newer.into());
    m.insert(
        "feature_candidates".into(),
        s.select.feature_candidates.into(),
    );
    m.insert(
        "sampler".into(),
        serde_json::to_value(s.posterior.sampler).expect("sampler serialises"),
    );
    m.insert(
        "proposal".into(),
        serde_json::to_value(s.posterior.proposal).expect("proposal serialises"),
    );
    m.insert(
        "rejuvenation".into(),
        serde_json::to_value(s.posterior.rejuvenation).expect("rejuvenation serialises"),
    );
    m.insert("moves".into(), s.posterior.moves.into());
    m.insert(
        "ellipses".into(),
        serde_json::to_value(s.posterior.ellipses).expect("ellipses serialise"),
    );
    json_load(py, &serde_json::Value::Object(m).to_string())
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
