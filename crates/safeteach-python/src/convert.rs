//! Conversions between Python objects and the Rust types: numpy float64 arrays (lists accepted)
//! in and out, checked for shape and finiteness with errors that name the argument; plain Python
//! data (dicts, lists, numbers) to and from `serde_json::Value`, the bridge to every serde type
//! of the project (settings, obstacles, summaries).

use nalgebra::{Matrix3, SMatrix, SVector};
use numpy::ndarray::ArrayView2;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::Value;

/// A `ValueError` with the project's message.
pub fn value_error(message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(message.to_string())
}

/// `numpy.asarray`, looked up once.
static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `(3,)`, `(2, 3)`, `()`: a shape as numpy prints it.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a float64 array: itself when it is one, else `numpy.asarray(obj, dtype=float64)`.
fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let py = obj.py();
    let asarray = ASARRAY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("asarray")?.unbind())
    })?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let converted = asarray
        .bind(py)
        .call((obj,), Some(&kwargs))
        .map_err(|e| value_error(format!("{name}: not an array of numbers: {e}")))?;
    converted
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| value_error(format!("{name}: not an array of float64: {e}")))
}

/// The `R × C` matrix (a vector when `C = 1` and `vector`) in `obj`, every entry finite.
fn read<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    vector: bool,
) -> PyResult<SMatrix<f64, R, C>> {
    let a = float_array(obj, name)?;
    let shape = a.shape();
    let expected: &[usize] = if vector { &[R] } else { &[R, C] };
    if shape != expected {
        return Err(value_error(format!(
            "{name}: expected shape {}, got {}",
            shape_text(expected),
            shape_text(shape)
        )));
    }
    // A contiguous array is copied out directly (no borrow registration: the fast path of
    // `Controller.step`); any other through a read-only view, in logical (row-major) order.
    let values: Vec<f64> = match a.to_vec() {
        Ok(v) => v,
        Err(_) => a
            .try_readonly()
            .map_err(|e| value_error(format!("{name}: {e}")))?
            .as_array()
            .iter()
            .copied()
            .collect(),
    };
    let mut m = SMatrix::<f64, R, C>::zeros();
    for (k, x) in values.iter().enumerate() {
        let (i, j) = (k / C, k % C);
        if !x.is_finite() {
            let at = if vector {
                format!("[{i}]")
            } else {
                format!("[{i}, {j}]")
            };
            return Err(value_error(format!("{name}{at} = {x}: must be finite")));
        }
        m[(i, j)] = *x;
    }
    Ok(m)
}

/// A vector of `N` finite numbers.
pub fn vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<SVector<f64, N>> {
    read::<N, 1>(obj, name, true)
}

/// A 3 × 3 matrix of finite numbers.
pub fn matrix3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3<f64>> {
    read::<3, 3>(obj, name, false)
}

/// A finite number.
pub fn finite(x: f64, name: &str) -> PyResult<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(value_error(format!("{name} = {x}: must be finite")))
    }
}

/// A pair `(a, b)` (tuple or list of two).
pub fn pair<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    what: &str,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let bad = || value_error(format!("{name}: expected a pair {what}"));
    let items: Vec<Bound<'py, PyAny>> = if let Ok(t) = obj.cast::<PyTuple>() {
        t.iter().collect()
    } else if let Ok(l) = obj.cast::<PyList>() {
        l.iter().collect()
    } else {
        return Err(bad());
    };
    match <[Bound<'py, PyAny>; 2]>::try_from(items) {
        Ok([a, b]) => Ok((a, b)),
        Err(_) => Err(bad()),
    }
}

/// A vector as a new 1-D array.
pub fn vector_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// Largest matrix written through the stack buffer of [`matrix_out`] (7 × 7).
const MAX_MATRIX: usize = 64;

/// A matrix as a new C-ordered 2-D array.
pub fn matrix_out<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut buf = [0.0; MAX_MATRIX];
    let row_major = &mut buf[..R * C];
    for i in 0..R {
        for j in 0..C {
            row_major[i * C + j] = m[(i, j)];
        }
    }
    let view = ArrayView2::from_shape((R, C), &*row_major).map_err(value_error)?;
    Ok(PyArray2::from_array(py, &view))
}

/// Plain Python data as JSON: `None`, bools, ints, floats (finite), strings, dicts with string
/// keys, lists and tuples, and numpy arrays and scalars (through `tolist()`). `path` names the
/// value in errors (`settings.tank.lower_bound`).
pub fn to_json(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if let Ok(i) = obj.cast::<PyInt>() {
        if let Ok(v) = i.extract::<i64>() {
            return Ok(Value::from(v));
        }
        if let Ok(v) = i.extract::<u64>() {
            return Ok(Value::from(v));
        }
        return Err(value_error(format!("{path} = {i}: integer out of range")));
    }
    if let Ok(f) = obj.cast::<PyFloat>() {
        let x = f.value();
        return serde_json::Number::from_f64(x)
            .map(Value::Number)
            .ok_or_else(|| value_error(format!("{path} = {x}: must be finite")));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, v) in d.iter() {
            let Ok(key) = k.cast::<PyString>() else {
                return Err(value_error(format!(
                    "{path}: keys must be strings, got {}",
                    k.repr()?
                )));
            };
            let key = key.to_str()?.to_owned();
            let value = to_json(&v, &format!("{path}.{key}"))?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    let items: Option<Vec<Bound<'_, PyAny>>> = if let Ok(l) = obj.cast::<PyList>() {
        Some(l.iter().collect())
    } else if let Ok(t) = obj.cast::<PyTuple>() {
        Some(t.iter().collect())
    } else {
        None
    };
    if let Some(items) = items {
        return items
            .iter()
            .enumerate()
            .map(|(i, x)| to_json(x, &format!("{path}[{i}]")))
            .collect::<PyResult<Vec<_>>>()
            .map(Value::Array);
    }
    if obj.hasattr("tolist")? {
        // numpy arrays and scalars.
        return to_json(&obj.call_method0("tolist")?, path);
    }
    Err(value_error(format!(
        "{path}: unsupported value {} of type {}",
        obj.repr()?,
        obj.get_type().name()?
    )))
}

/// JSON as plain Python data (dicts, lists, floats, ints, strings, bools, `None`).
pub fn from_json<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(a) => PyList::new(
            py,
            a.iter()
                .map(|x| from_json(py, x))
                .collect::<PyResult<Vec<_>>>()?,
        )?
        .into_any(),
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, from_json(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A serde value as plain Python data.
pub fn serialize<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let json = serde_json::to_value(v).map_err(value_error)?;
    from_json(py, &json)
}
